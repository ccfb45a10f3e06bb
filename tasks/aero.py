"""Prefect tasks of the aero module: training data, training, validation (and the sensitivity study).

Three stages of the full-car flow, each cached on its own inputs only, so that changing only the
training options retrains without regenerating the data, and changing only the validation options
revalidates without retraining::

    aero_training_data(map FMU, its mapping, vehicle XML + mapping (map domain), options)
        -> training table (CSV)
    aero_training(training table, options)           -> aero_nn.json, training curve (CSV, PNG)
    aero_validation(aero_nn.json, vehicle XML + mapping (the map), logged lap, options)
        -> stage "aero": network path + error metrics, lap traces and off-grid figures

``aero_sensitivity(training table, nodes, options, sizes, vehicle XML + mapping)`` (flow
``flows.aero_sensitivity``) trains one network per node count and one per training-set size, and
measures each one's off-grid error against the map. Every task returns ``{"stage", "parameters", "metrics", "artefacts"}``.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

from prefect import task

from tasks.common import (STAGE_MODULES, STAGE_TASK_OPTIONS, input_hashes, publish_figures, publish_table,
                          stage_code_version, store_figures)
from tasks.progress import task_progress

__all__ = ["aero_training_data", "aero_training", "aero_validation", "aero_sensitivity", "AERO_STAGE"]

#: Stage name of the validation result in parameters.json / the workbook (``stages.aero``).
AERO_STAGE = "aero"

_COMMON = ["aero/defaults.py", "artefacts.py", "errors.py"]
STAGE_MODULES["aero_training_data"] = _COMMON + ["aero/training_data.py", "aero/maps.py", "fmu", "vehicle.py",
                                                 "xmlsafe.py", "units.py"]
STAGE_MODULES["aero_training"] = _COMMON + ["aero/training.py", "aero/network.py", "aero/plots.py"]
STAGE_MODULES["aero_validation"] = _COMMON + ["aero/validation.py", "aero/network.py", "aero/maps.py",
                                              "aero/plots.py", "vehicle.py", "xmlsafe.py", "units.py"]
STAGE_MODULES["aero_sensitivity"] = _COMMON + ["aero/sensitivity.py", "aero/training.py", "aero/network.py",
                                               "aero/plots.py", "aero/validation.py", "aero/maps.py", "vehicle.py",
                                               "xmlsafe.py", "units.py"]


def _read_aero_map(vehicle_xml: dict, vehicle_mapping: dict):
    """The car's aero map: the vehicle mapping's ``[groups] aero`` element of the vehicle XML."""
    from carparam.aero.maps import parse_aero_element
    from carparam.vehicle import read_vehicle

    vehicle = read_vehicle(vehicle_xml["path"], vehicle_mapping["path"])
    return parse_aero_element(vehicle.group("aero"), path=vehicle_xml["path"])


def _read_artefact_table(store, record: dict, what: str):
    import pandas as pd

    from carparam.errors import StageError

    if not store.verify(record):
        raise StageError(f"{what} artefact {record['path']} is missing or changed since it was written; "
                         "delete the output folder's .cache to regenerate it")
    return pd.read_csv(store.path(record))


def _training_options(options: dict | None):
    """``TrainingOptions`` from a car.toml options table (lists become tuples; unknown keys raise)."""
    from carparam.aero import TrainingOptions
    from carparam.errors import StageError

    options = dict(options or {})
    known = {f.name for f in dataclasses.fields(TrainingOptions)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise StageError(f"aero training options {unknown} unknown; expected some of {sorted(known)}")
    return TrainingOptions(**{k: tuple(v) if isinstance(v, list) else v for k, v in options.items()})


# ----------------------------------------------------------------------------- training data

@task(name="aero_training_data", **STAGE_TASK_OPTIONS)
def aero_training_data(car_id: str, fmu: dict, fmu_mapping: dict, vehicle_xml: dict, vehicle_mapping: dict,
                       options: dict, out_dir: str, n_jobs: int = 1, dask_address: str | None = None) -> dict:
    """Training table: every combination of the configured ranges, evaluated through the map FMU.

    Parameters
    ----------
    car_id : str
        Car id (artifact keys, progress bar).
    fmu, fmu_mapping : dict
        File records of the aero-map FMU and its experiment mapping (``mappings/aero_map.toml``).
    vehicle_xml, vehicle_mapping : dict
        File records of the vehicle XML and its mapping: the map's axes (``[groups] aero``) are the
        domain the ranges are checked against before any FMU run.
    options : dict
        ``[options.aero_training_data]``: the box as ``<input>_<unit> = [min, max]`` (see
        :func:`carparam.aero.ranges_from_options`; inputs not given keep the defaults) and the
        fields of :class:`carparam.aero.TrainingDataOptions` (``map_nodes``,
        ``n_interior_points``, ``interior_sampling``, ``sampling_seed``, ``chunk_size``).
    out_dir : str
        Output folder of the car's run; finished FMU runs are kept in ``<out_dir>/.chunks``.
    n_jobs : int
        Local worker processes (not part of the cache key).
    dask_address : str, optional
        Dask scheduler for the chunks (not part of the cache key).

    Returns
    -------
    dict
        Stage result; ``artefacts["table"]`` is the table (CSV, inputs then outputs, SI).
    """
    from carparam.aero import (INPUT_NAMES, INPUT_UNITS, OUTPUT_UNITS, TrainingDataOptions, build_training_points,
                               generate_training_data)
    from carparam.aero.training_data import MAP_NODE_COLUMN
    from carparam.artefacts import ArtefactStore
    from carparam.fmu import read_experiment_mapping

    stage = "aero_training_data"
    code = stage_code_version(stage)
    inputs = input_hashes(fmu=fmu, fmu_mapping=fmu_mapping, vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping)
    opt = TrainingDataOptions.from_options(options, where=f"[options.{stage}]")
    aero_map = _read_aero_map(vehicle_xml, vehicle_mapping)
    mapping = read_experiment_mapping(fmu_mapping["path"])
    n_points = len(build_training_points(opt, aero_map.axes))
    t0 = time.perf_counter()
    with task_progress(car_id, stage, n_points, what="points") as progress:
        table = generate_training_data(fmu["path"], mapping, opt, n_jobs=n_jobs, dask_address=dask_address,
                                       progress=progress, domain=aero_map.axes,
                                       chunk_cache=str(Path(out_dir) / ".chunks"))
    elapsed = time.perf_counter() - t0
    units = {**{n: INPUT_UNITS[n] for n in INPUT_NAMES}, MAP_NODE_COLUMN: "1",
             **{n: OUTPUT_UNITS[n] for n in OUTPUT_UNITS}}
    store = ArtefactStore(out_dir)
    artefacts = {"table": store.write_table(stage, "table", table, inputs=inputs, units=units, code=code,
                                            meta={"options_si": opt.to_dict()})}
    n_nodes = int((table[MAP_NODE_COLUMN] == 1.0).sum())
    src = f"aero-map FMU ({Path(fmu['path']).name}): map nodes in the box + {opt.interior_sampling} points"
    params = {
        "training_points": {"value": int(len(table)), "unit": "1", "source": src,
                            "description": "points of the training table"},
        "training_map_nodes": {"value": n_nodes, "unit": "1", "source": src,
                               "description": "of them: nodes of the aero map inside the training box"},
        "training_interior_points": {"value": int(len(table)) - n_nodes, "unit": "1", "source": src,
                                     "description": f"of them: other points ({opt.interior_sampling}, seed "
                                                    f"{opt.sampling_seed}{', plus a regular grid' if opt.grid_steps else ''})"},
        "fmu_runs": {"value": int(-(-len(table) // max(1, opt.chunk_size))), "unit": "1", "source": src,
                     "description": f"FMU runs (chunks of up to {opt.chunk_size} points as a time series)"},
    }
    for n, (lo, hi) in opt.box.items():
        for end, v in (("min", lo), ("max", hi)):
            params[f"training_box_{n}_{end}"] = {"value": float(v), "unit": INPUT_UNITS[n], "source": "car.toml",
                                                 "description": f"training box: {end} {n}"}
    metrics = {"n_points": int(len(table)), "n_map_nodes": n_nodes, "chunk_size": int(opt.chunk_size),
               "generation_time_s": round(elapsed, 3), "options_si": opt.to_dict(),
               "training_box": {n: list(b) for n, b in opt.box.items()},
               "output_min": {n: float(table[n].min()) for n in OUTPUT_UNITS},
               "output_max": {n: float(table[n].max()) for n in OUTPUT_UNITS}}
    publish_table(car_id, stage, params)
    return {"stage": stage, "parameters": params, "metrics": metrics, "artefacts": artefacts}


# ----------------------------------------------------------------------------- training

@task(name="aero_training", **STAGE_TASK_OPTIONS)
def aero_training(car_id: str, training_data: dict, options: dict, out_dir: str) -> dict:
    """Train the aero network on the training table; export ``aero_nn.json``.

    Parameters
    ----------
    car_id : str
        Car id (artifact keys).
    training_data : dict
        Artefact record of the training table (``aero_training_data``'s ``artefacts["table"]``).
    options : dict
        ``[options.aero_training]``: fields of :class:`carparam.aero.TrainingOptions`
        (``hidden_layers``, ``max_iterations`` (Adam epochs), ``lbfgs_iterations``, ...).
    out_dir : str
        Output folder of the car's run.

    Returns
    -------
    dict
        Stage result; ``artefacts["network"]`` is ``aero_nn.json``, ``parameters["network"]`` its
        path relative to ``out_dir``.
    """
    import matplotlib

    matplotlib.use("Agg")
    from carparam.aero import train_network, write_training_outputs
    from carparam.artefacts import ArtefactStore

    stage = "aero_training"
    code = stage_code_version(stage)
    inputs = input_hashes(training_data=training_data)
    store = ArtefactStore(out_dir)
    table = _read_artefact_table(store, training_data, "training table")
    opt = _training_options(options)
    result = train_network(table, opt)
    with tempfile.TemporaryDirectory() as tmp:
        files = write_training_outputs(result, tmp)
        artefacts = {
            "network": store.write_bytes(stage, "aero_nn", "json", Path(files["aero_nn.json"]).read_bytes(),
                                         inputs=inputs, code=code, meta={"format": "carparam-aero-nn v1"}),
            "training_curve": store.write_bytes(stage, "training_curve", "csv",
                                                Path(files["training_curve.csv"]).read_bytes(), inputs=inputs,
                                                code=code, units={"train_loss": "1", "validation_loss": "1"}),
        }
        artefacts.update(store_figures(store, stage, Path(tmp), inputs, code))
    src = f"torch training ({'-'.join(str(n) for n in result.network.layer_sizes)} {opt.activation}, {opt.optimizer})"
    params = {
        "network": {"value": artefacts["network"]["path"], "unit": "", "source": src,
                    "description": "aero_nn.json (carparam-aero-nn v1), relative to the output folder"},
        "training_time": {"value": round(result.training_time_s, 3), "unit": "s", "source": src,
                          "description": f"wall time of the training (stopped by: {result.stop_reason})"},
        "epochs": {"value": int(result.iterations[-1]), "unit": "1", "source": src,
                   "description": "optimiser steps run: Adam epochs plus L-BFGS iterations"},
        "validation_accuracy": {"value": result.validation_accuracy_pct, "unit": "%", "source": src,
                                "description": "100 - mean abs error on the held-out split, % of range, "
                                               "averaged over outputs"},
    }
    metrics = {"training_time_s": result.training_time_s, "stop_reason": result.stop_reason,
               "iterations": int(result.iterations[-1]), "best_iteration": result.best_iteration,
               "n_train": result.n_train, "n_validation": result.n_validation,
               "layer_sizes": list(result.network.layer_sizes),
               "validation_rms_pct": result.validation_rms_pct,
               "validation_mean_abs_pct": result.validation_mean_abs_pct,
               "validation_accuracy_pct": result.validation_accuracy_pct,
               "validation_p99_pct": result.validation_p99_pct, "validation_max_pct": result.validation_max_pct,
               "n_knot_neurons": result.n_knot_neurons}
    publish_table(car_id, stage, params)
    publish_figures(car_id, stage, store, artefacts, "aero network training curve")
    return {"stage": stage, "parameters": params, "metrics": metrics, "artefacts": artefacts}


# ----------------------------------------------------------------------------- validation

_STATS = (("mean_pct", "mean"), ("p99_pct", "p99"), ("max_pct", "max"))
_INPUT_UNITS = {"front_ride_height": "m", "rear_ride_height": "m", "yaw_angle": "rad", "roll_angle": "rad",
                "steer_angle": "rad"}
_COMPARISONS = {"network_vs_interpolation": "|network - multilinear interpolation|",
                "network_vs_logged": "|network - logged|",
                "interpolation_vs_logged": "|multilinear interpolation - logged|"}


def _validation_parameters(metrics: dict, network_record: dict, network, src_offgrid: str, src_lap: str) -> dict:
    params = {
        "network": {"value": network_record["path"], "unit": "", "source": "aero_training stage",
                    "description": "aero_nn.json (carparam-aero-nn v1), path relative to the output folder"},
        "network_layer_sizes": {"value": [int(n) for n in network.layer_sizes], "unit": "1",
                                "source": "aero_training stage", "description": "nodes per layer, inputs first"},
    }
    meta = network.metadata or {}
    for key, unit, what in (("n_points", "1", "training points (map nodes + interior points)"),
                            ("n_map_nodes", "1", "of them: nodes of the aero map inside the training box"),
                            ("n_validation", "1", "of them: held out for early stopping"),
                            ("best_iteration", "1", "optimiser step of the kept weights (Adam epochs + L-BFGS "
                                                    "iterations)"),
                            ("stop_reason", "", "why each training phase stopped")):
        if key in meta:
            params[f"training_{key}"] = {"value": meta[key], "unit": unit, "source": "aero_nn.json training metadata",
                                         "description": what}
    n = metrics["n_offgrid_points"]
    boxes = (("offgrid", "training box"), ("offgrid_lap_box", "logged lap's bounding box"))
    for key_box, where in boxes:
        for coef, stats in metrics.get(key_box, {}).items():
            for key, label in _STATS:
                params[f"{key_box}_{coef}_{label}_error"] = {
                    "value": stats[key], "unit": "%", "source": src_offgrid,
                    "description": f"{label} |network - multilinear interpolation| of {coef} at {n} random off-grid "
                                   f"points in the {where}, % of its range over the training data"}
    for key_box, where in (("training_box", "training box"), ("lap_box", "logged lap's bounding box")):
        for name, (lo, hi) in metrics.get(key_box, {}).items():
            for end, v in (("min", lo), ("max", hi)):
                params[f"{key_box}_{name}_{end}"] = {
                    "value": float(v), "unit": _INPUT_UNITS[name], "source": src_lap if key_box == "lap_box"
                    else "aero_training stage", "description": f"{where}: {end} {name}"}
    for comp, what in _COMPARISONS.items():
        for coef, stats in metrics.get("lap", {}).get(comp, {}).items():
            for key, label in _STATS:
                params[f"lap_{coef}_{comp}_{label}_error"] = {
                    "value": stats[key], "unit": "%", "source": src_lap,
                    "description": f"{label} {what} of {coef} over the logged lap, % of its range"}
    return params


@task(name="aero_validation", **STAGE_TASK_OPTIONS)
def aero_validation(car_id: str, network: dict, vehicle_xml: dict, vehicle_mapping: dict, logged_lap: dict | None,
                    options: dict, out_dir: str) -> dict:
    """Validate the network against the map (off the grid) and a logged lap; the ``aero`` stage result.

    Parameters
    ----------
    car_id : str
        Car id (artifact keys).
    network : dict
        Artefact record of ``aero_nn.json`` (``aero_training``'s ``artefacts["network"]``).
    vehicle_xml, vehicle_mapping : dict
        File records: the map (``[groups] aero``) is the interpolation reference.
    logged_lap : dict or None
        File record of the logged lap CSV (``time``, the five inputs, ``Cx, Czf, Czr``; SI); None
        skips the lap comparison.
    options : dict
        ``[options.aero_validation]``: ``n_offgrid_points``, ``seed``.
    out_dir : str
        Output folder of the car's run.

    Returns
    -------
    dict
        ``stage = "aero"``: ``parameters["network"]`` (path of aero_nn.json relative to
        ``out_dir``) and the errors (mean/p99/max, % of each coefficient's range) off the grid
        and on the lap; artefacts: metrics JSON, lap traces CSV, off-grid points CSV, figures.
    """
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    from carparam.aero import (INPUT_NAMES, AeroNetwork, ValidationOptions, plot_lap_comparison,
                               plot_offgrid_errors, read_logged_lap, validate_network)
    from carparam.artefacts import ArtefactStore
    from carparam.errors import StageError

    stage = "aero_validation"
    code = stage_code_version(stage)
    inputs = input_hashes(network=network, vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping,
                          logged_lap=logged_lap)
    store = ArtefactStore(out_dir)
    if not store.verify(network):
        raise StageError(f"aero network artefact {network['path']} is missing or changed since it was written; "
                         "delete the output folder's .cache to retrain")
    net = AeroNetwork.load(store.path(network))
    options = dict(options or {})
    known = {f.name for f in dataclasses.fields(ValidationOptions)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise StageError(f"[options.aero_validation] {unknown} unknown; expected some of {sorted(known)}")
    opt = ValidationOptions(**{k: tuple(v) if isinstance(v, list) else v for k, v in options.items()})
    aero_map = _read_aero_map(vehicle_xml, vehicle_mapping)
    lap = read_logged_lap(logged_lap["path"]) if logged_lap is not None else None
    result = validate_network(net, aero_map.axes, aero_map.tables, lap, opt)
    metrics = result.metrics

    offgrid = pd.DataFrame(result.offgrid_points, columns=list(INPUT_NAMES))
    for j, c in enumerate(result.output_names):
        offgrid[f"{c}_interpolation"] = result.offgrid_interpolation[:, j]
        offgrid[f"{c}_network"] = result.offgrid_network[:, j]
    artefacts = {
        "network": network,
        "metrics": store.write_json(stage, "metrics", metrics, inputs=inputs, code=code, units={"*_pct": "%"}),
        "offgrid": store.write_table(stage, "offgrid", offgrid, inputs=inputs, code=code),
    }
    if result.lap is not None:
        artefacts["lap_traces"] = store.write_table(stage, "lap_traces", result.lap, inputs=inputs, code=code)
    with tempfile.TemporaryDirectory() as tmp:
        plot_offgrid_errors(result, tmp)
        plot_lap_comparison(result, tmp)
        artefacts.update(store_figures(store, stage, Path(tmp), inputs, code))
    src_offgrid = f"validation vs multilinear interpolation of the map ({Path(vehicle_xml['path']).name} <aero>)"
    src_lap = ("validation on the logged lap" + (f" ({Path(logged_lap['path']).name})" if logged_lap else ""))
    params = _validation_parameters(metrics, network, net, src_offgrid, src_lap)
    publish_table(car_id, AERO_STAGE, params)
    publish_figures(car_id, AERO_STAGE, store, artefacts, "aero network vs interpolation vs logged")
    return {"stage": AERO_STAGE, "parameters": params, "metrics": metrics, "artefacts": artefacts}


# ----------------------------------------------------------------------------- sensitivity study

@task(name="aero_sensitivity", **STAGE_TASK_OPTIONS)
def aero_sensitivity(car_id: str, training_data: dict, nodes: list, options: dict, out_dir: str,
                     sizes: list | None = None, vehicle_xml: dict | None = None,
                     vehicle_mapping: dict | None = None) -> dict:
    """Network size and training-set size vs error and training time (thesis figure 30).

    Parameters
    ----------
    car_id : str
        Car id (artifact keys, progress bar).
    training_data : dict
        Artefact record of the training table.
    nodes : list of int
        Nodes of each hidden layer, one network per entry (two hidden layers each).
    options : dict
        Training options (fields of :class:`carparam.aero.TrainingOptions`; ``hidden_layers``
        is set per network of the neuron sweep).
    out_dir : str
        Output folder of the car's run.
    sizes : list of int, optional
        Interior training points of the training-size sweep (none when omitted).
    vehicle_xml, vehicle_mapping : dict, optional
        File records of the vehicle XML and its mapping: with them, each network's off-grid error
        against the map is measured.

    Returns
    -------
    dict
        ``artefacts["table"]`` (CSV: study, nodes, n_interior_points, training_time_s,
        offgrid_p99_pct, ...) and ``artefacts["figure:sensitivity"]`` (PNG).
    """
    import matplotlib

    matplotlib.use("Agg")
    from carparam.aero import plot_sensitivity, run_sensitivity_study
    from carparam.artefacts import ArtefactStore

    stage = "aero_sensitivity"
    code = stage_code_version(stage)
    inputs = input_hashes(training_data=training_data, vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping)
    store = ArtefactStore(out_dir)
    table = _read_artefact_table(store, training_data, "training table")
    opt = _training_options({k: v for k, v in (options or {}).items() if k != "hidden_layers"})
    nodes = [int(n) for n in nodes]
    sizes = [int(n) for n in (sizes or [])]
    aero_map = _read_aero_map(vehicle_xml, vehicle_mapping) if vehicle_xml and vehicle_mapping else None
    with task_progress(car_id, stage, len(nodes) + len(sizes), what="networks") as progress:
        study = run_sensitivity_study(table, nodes, opt, sizes=sizes, progress=progress,
                                      map_axes=None if aero_map is None else aero_map.axes,
                                      map_tables=None if aero_map is None else aero_map.tables)
    t = study.table
    units = {c: "%" for c in t.columns if c.endswith("_pct")} | {"training_time_s": "s"}
    artefacts = {"table": store.write_table(stage, "table", t, inputs=inputs, code=code, units=units)}
    with tempfile.TemporaryDirectory() as tmp:
        plot_sensitivity(study, tmp)
        artefacts.update(store_figures(store, stage, Path(tmp), inputs, code))
    src = "one training per row, same data, split rule and seed"
    offgrid = "offgrid_p99_pct" in t.columns
    err_what = "off-grid over the training box" if offgrid else "held-out points"
    params = {}
    for sweep, prefix, col, what in (("neurons", "", "nodes", "nodes per hidden layer (two layers)"),
                                     ("training_size", "training_size_", "n_interior_points",
                                      "interior training points (plus the map nodes)")):
        r = t[t["study"] == sweep]
        if r.empty:
            continue
        params[f"{prefix}{col}"] = {"value": r[col].astype(int).tolist(), "unit": "1", "source": src,
                                    "description": what}
        params[f"{prefix}training_time"] = {"value": r["training_time_s"].astype(float).tolist(), "unit": "s",
                                            "source": src, "description": "wall time of each training"}
        params[f"{prefix}validation_accuracy"] = {
            "value": r["validation_accuracy_pct"].astype(float).tolist(), "unit": "%", "source": src,
            "description": "100 - mean abs held-out error, % of range"}
        params[f"{prefix}validation_p99_error"] = {
            "value": r["validation_p99_pct"].astype(float).tolist(), "unit": "%", "source": src,
            "description": "largest p99 abs held-out error over the coefficients, % of range"}
        if offgrid:
            for key, label in (("offgrid_p99_pct", "p99"), ("offgrid_max_pct", "max")):
                params[f"{prefix}offgrid_{label}_error"] = {
                    "value": r[key].astype(float).tolist(), "unit": "%", "source": src,
                    "description": f"largest {label} abs error over the coefficients ({err_what}), % of range"}
    metrics = {"rows": t.to_dict(orient="records")}
    publish_table(car_id, stage, params)
    publish_figures(car_id, stage, store, artefacts, "network size and training-set size vs error and time")
    return {"stage": stage, "parameters": params, "metrics": metrics, "artefacts": artefacts}
