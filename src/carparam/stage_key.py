"""A stage's cache key: the vehicle values it reads, the view of the car that holds only them, the fingerprint.

The vehicle XML and its mapping are not keyed by their sha256: a stage's key holds the SI values
(after the mapping, its units and the car's ``[vehicle_overrides]``) of exactly the canonical
parameters it reads, :func:`vehicle_reads`: those it declares in :attr:`~carparam.stage.Stage.vehicle_values`, the
``vehicle:`` sources of the ``[parameters]`` (FMU start values) of every experiment mapping it
reads, and the canonical XML of the ``[groups]`` elements it declares in :attr:`~carparam.stage.Stage.vehicle_groups`.
So an edit of ``front.brake_pad_friction`` reruns ``braking`` (and what reads its result), an
edit of a field no stage reads reruns nothing, and a value-identical edit (whitespace, a comment,
``0.50`` for ``0.5``, ``500 mm`` for ``0.5 m``) reruns nothing. The stage runs on a
:class:`~carparam.io.vehicle.VehicleView` holding only those values: reading any other one is a
:class:`~carparam.errors.StageError` naming it, never a result published under a key that does not
cover what it was computed from.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from carparam.inputs import CarInputs
from carparam.stage import VEHICLE_RECORDS, Stage


def _mapping_vehicle_sources(path: Path) -> set[str]:
    """Canonical parameters named by ``vehicle:`` sources in an experiment mapping's ``[parameters]``."""
    from carparam.io.tomlfile import read_toml

    if "parameters" not in read_toml(path):  # CSV column mappings, mappings without start values
        return set()
    from carparam.fmu.mapping import read_experiment_mapping

    return {p.key for p in read_experiment_mapping(path).parameters.values() if p.kind == "vehicle"}


def vehicle_reads(stage: Stage, car: CarInputs) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The vehicle parameters and groups ``stage`` reads: ``(parameters, groups)``, each sorted.

    Parameters: the stage's :attr:`~carparam.stage.Stage.vehicle_values` plus every ``vehicle:`` source of the
    ``[parameters]`` table (FMU start values) of each experiment mapping among its input files.
    Groups: its :attr:`~carparam.stage.Stage.vehicle_groups`. A stage that reads neither reads nothing of the
    vehicle XML, whatever its ``files`` say.
    """
    names = set(stage.vehicle_values)
    for rec_name, rec in stage.input_records(car).items():
        if rec_name.endswith("_mapping") and rec_name not in VEHICLE_RECORDS:
            names |= _mapping_vehicle_sources(rec.path)
    return tuple(sorted(names)), tuple(sorted(stage.vehicle_groups))


def _key_value(value):
    """A vehicle value as exact JSON data (arrays as nested lists of floats, absent as None)."""
    if value is None or isinstance(value, str):
        return value
    import numpy as np

    arr = np.asarray(value, dtype=float)
    return float(arr) if arr.ndim == 0 else arr.tolist()


def vehicle_key_values(stage: Stage, car: CarInputs) -> dict:
    """The vehicle part of ``stage``'s cache key: the values it reads (:func:`vehicle_reads`).

    Returns
    -------
    dict
        ``{"parameters": {name: SI value (None: absent)}, "groups": {name: canonical XML (None:
        absent)}}``; empty when the stage reads nothing of the vehicle.
    """
    from carparam.io.vehicle import group_text

    names, groups = vehicle_reads(stage, car)
    if not (names or groups):
        return {}
    return {
        "parameters": {n: _key_value(car.vehicle.get(n)) for n in names},
        "groups": {g: group_text(car.vehicle, g) for g in groups},
    }


def stage_car(stage: Stage, car: CarInputs) -> CarInputs:
    """``car`` as ``stage`` may read it: only what its key covers.

    Its vehicle holds only the values and groups of :func:`vehicle_reads`; its :meth:`~carparam.inputs.
    CarInputs.record` (and so :meth:`StageInputs.file`) hands out only the records of the stage's
    ``files``; any other read is a :class:`~carparam.errors.StageError` naming the stage.
    """
    from dataclasses import replace

    names, groups = vehicle_reads(stage, car)
    view = car.vehicle.view(
        names,
        groups,
        reader=f"stage {stage.name}",
        declare=f"{type(stage).__name__}.vehicle_values / vehicle_groups",
    )
    readable = tuple(f.rstrip("?") for f in stage.files)
    return replace(car, vehicle=view, readable=readable, reader=f"stage {stage.name}")


def stage_fingerprint(
    stage: Stage,
    car: CarInputs,
    upstream: dict | None = None,
    *,
    options: dict | None = None,
    results: dict | None = None,
) -> dict:
    """Everything that decides a stage's result, as JSON-able data (paths left out).

    Parameters
    ----------
    stage : Stage
        The stage.
    car : CarInputs
        The car.
    upstream : dict, optional
        Upstream stage -> its content key (published table, code version, table and file contents).
    options : dict, optional
        The options table (default: the car's ``[options.<stage>]``).
    results : dict, optional
        The values read from other stages' results through mapping sources (:func:`~carparam.stage_sources.result_values`).

    Returns
    -------
    dict
        ``stage``, ``code`` (import-closure hash), ``files`` (name -> sha256, the vehicle XML and
        its mapping left out), ``vehicle`` (:func:`vehicle_key_values`: the values read from them),
        ``options``, ``values`` (:meth:`~carparam.stage.Stage.key_values`), ``upstream`` and, where the stage's
        mappings read stage results, ``result_values``.
    """
    fp = {
        "stage": stage.name,
        "code": stage.code_version(),
        "files": {k: r.sha256 for k, r in stage.input_records(car).items() if k not in VEHICLE_RECORDS},
        "vehicle": vehicle_key_values(stage, car),
        "options": car.stage_options(stage.name) if options is None else dict(options),
        "values": stage.key_values(car),
        "upstream": dict(sorted((upstream or {}).items())),
    }
    if results:  # only for stages whose mappings read stage results: the other keys keep their shape
        fp["result_values"] = dict(sorted(results.items()))
    return fp


def fingerprint_key(fingerprint: dict) -> str:
    """sha256 hex of a :func:`stage_fingerprint` (the cache key)."""
    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True, default=str).encode()).hexdigest()
