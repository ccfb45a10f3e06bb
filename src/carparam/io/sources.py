"""Resolve the ``source = "kind:key"`` entries of experiment mappings to SI values."""

from __future__ import annotations

import numpy as np

from carparam.errors import InputFileError

__all__ = ["make_resolver", "mapping_resolver", "published_value", "tir_axles"]


def published_value(stage: str, result, key: str, mapping_path=None):
    """Parameter ``key`` of a stage result, in SI: a float or a 1-D float array.

    Parameters
    ----------
    stage : str
        The stage's name (for the message).
    result : carparam.results.StageResult
        Its result (its published table, :meth:`~carparam.results.StageResult.parameter_table`).
    key : str
        The published parameter.
    mapping_path : path, optional
        The mapping naming it (for the message).

    Raises
    ------
    InputFileError
        No such published parameter (the message lists the stage's published keys), or a value
        that is not a number or list of numbers, or a unit :mod:`carparam.units` does not know.
    """
    from carparam.units import UnitError, to_si

    table = result.parameter_table()  # what the workbook shows: scalars, curves, curve axes, fits
    if key not in table:
        from carparam.io.car import closest

        raise InputFileError(
            f"source {stage}:{key}: the {stage} stage publishes no {key!r}{closest(key, table)}; "
            f"it publishes {', '.join(table) or 'nothing'}",
            mapping_path,
        )
    value, unit = table[key].get("value"), table[key].get("unit", "1")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim > 1:
        raise InputFileError(
            f"source {stage}:{key} = {value!r}; expected a number or a list of numbers", mapping_path
        ) from None
    try:
        return to_si(arr, unit) if arr.ndim else float(to_si(float(arr), unit))
    except UnitError as exc:
        raise InputFileError(f"source {stage}:{key}: published unit {unit!r}: {exc}", mapping_path) from None


def make_resolver(
    vehicle=None,
    tyres: dict | None = None,
    options: dict | None = None,
    mapping_path=None,
    stages: dict | None = None,
):
    """Return ``resolve(kind, key)`` over a vehicle, its tyres, stage options and stage results.

    ``kind`` is ``vehicle`` (a canonical vehicle parameter), ``tir.front``/``tir.rear`` (a .tir key,
    in SI), ``option`` (a stage option) or the name of a stage in ``stages`` (one of its published
    parameters, converted from its published unit to SI: ``static:total_mass``). ``resolve``
    returns a float [SI], or for a list (``vehicle:drivetrain.gear_ratios``, a list option, a
    published list) a 1-D float array [SI] that a mapping entry indexes (``[1]``) or spreads over
    an FMU array (:meth:`carparam.fmu.mapping.ParameterSource.pick`).

    Parameters
    ----------
    stages : dict, optional
        Stage name -> its :class:`~carparam.results.StageResult` (or anything with a ``result``
        attribute holding one, e.g. :class:`carparam.stage.UpstreamResult`).
    """
    tyres = tyres or {}
    options = options or {}
    stages = stages or {}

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
        elif kind == "value":  # pragma: no cover - start_values reads value: entries itself
            value = float(key)
        else:  # a stage result
            if kind not in stages:
                raise InputFileError(
                    f"source {kind}:{key}: the result of stage {kind} is not available here; a stage-result "
                    f"source is resolved in the full-car flow, where stage {kind} runs first"
                    + (f" (available: {', '.join(stages)})" if stages else ""),
                    mapping_path,
                )
            up = stages[kind]
            return published_value(kind, getattr(up, "result", up), key, mapping_path)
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


def mapping_resolver(mapping, vehicle, tyre_files: dict, options: dict | None = None, stages: dict | None = None):
    """:func:`make_resolver` for the sources of one experiment mapping, with the ``.tir`` files it reads.

    Parameters
    ----------
    mapping : carparam.fmu.mapping.ExperimentMapping
        The mapping; each axle a ``tir.front:`` / ``tir.rear:`` source names has its file read.
    vehicle : carparam.io.vehicle.Vehicle
        The car's vehicle values (``vehicle:`` sources).
    tyre_files : dict
        ``{"front": path, "rear": path}``: the car's ``.tir`` files (the files the stage declares);
        an axle missing here that a source names gives the resolver's "no ... tyre file" error.
    options, stages : dict, optional
        As for :func:`make_resolver`.
    """
    from carparam.tyre.tir import read_tir

    tyres = {a: read_tir(tyre_files[a]) for a in tir_axles(mapping) if tyre_files.get(a) is not None}
    return make_resolver(vehicle, tyres, options, mapping.path, stages)


def tir_axles(mapping) -> list[str]:
    """The axles (``front``, ``rear``) whose ``.tir`` file a ``tir.<axle>:`` source of ``mapping`` reads."""
    return sorted({p.kind.split(".", 1)[1] for p in mapping.parameters.values() if p.kind.startswith("tir.")})
