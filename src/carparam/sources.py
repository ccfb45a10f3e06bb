"""Resolve the ``source = "kind:key"`` entries of experiment mappings to SI values."""

from __future__ import annotations

import numpy as np

from carparam.errors import InputFileError

__all__ = ["make_resolver"]


def make_resolver(vehicle=None, tyres: dict | None = None, options: dict | None = None, mapping_path=None):
    """Return ``resolve(kind, key)`` over a vehicle, its tyres and stage options.

    ``kind`` is ``vehicle`` (a canonical vehicle parameter), ``tir.front``/``tir.rear`` (a .tir key,
    in SI) or ``option`` (a stage option). ``resolve`` returns a float [SI], or for a list
    (``vehicle:drivetrain.gear_ratios``, a list option) a 1-D float array [SI] that a mapping entry
    indexes (``[1]``) or spreads over an FMU array (:meth:`carparam.fmu.mapping.ParameterSource.pick`).
    """
    tyres = tyres or {}
    options = options or {}

    def resolve(kind: str, key: str) -> float | np.ndarray:
        if kind == "vehicle":
            if vehicle is None:
                raise InputFileError(f"source vehicle:{key} needs the vehicle XML", mapping_path)
            value = vehicle[key]
        elif kind.startswith("tir."):
            axle = kind.split(".", 1)[1]
            tyre = tyres.get(axle)
            if tyre is None:
                raise InputFileError(f"source {kind}:{key}: no {axle} tyre file given", mapping_path)
            if key not in tyre.params:
                raise InputFileError(f"source {kind}:{key}: key {key} not in the tyre file", tyre.source)
            value = tyre.params[key]
        elif kind == "option":
            if key not in options:
                raise InputFileError(
                    f"source option:{key}: no such stage option (have: {', '.join(options)})", mapping_path
                )
            value = options[key]
        else:  # pragma: no cover - the mapping reader checks kinds
            raise InputFileError(f"unknown source kind {kind!r}", mapping_path)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InputFileError(f"source {kind}:{key} = {value!r} is not a number", mapping_path) from None
        if arr.ndim == 0:
            return float(arr)
        if arr.ndim > 1:
            raise InputFileError(
                f"source {kind}:{key} is a {arr.ndim}-D table; expected a number or a list", mapping_path
            )
        return arr

    return resolve
