"""The aero stages: training data, training, validation (and the sensitivity study of its own flow).

Each is cached on its own inputs only, so that changing only the training options retrains
without regenerating the data, and changing only the validation options revalidates without
retraining::

    aero_training_data(map FMU, its mapping, vehicle XML + mapping (map domain), options)
        -> training table (CSV)
    aero_training(training table, options)           -> aero_nn.json, training curve (CSV, PNG)
    aero_validation(aero_nn.json, vehicle XML + mapping (the map), logged lap, options)
        -> published as "aero": network path + error metrics, lap traces and off-grid figures
    aero_sensitivity(training table, the map, options) -> one network per node count and per
        training-set size, each one's off-grid error against the map (table, figure)
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from typing import Any, Literal, cast

from pydantic import Field, create_model, model_validator

from carparam.aero.defaults import DEFAULTS, INPUT_NAMES, INPUT_UNITS, LAP_OUTPUT_NAMES, OUTPUT_UNITS
from carparam.errors import StageError
from carparam.results import OutputFile, ParameterValue, StageResult, Table
from carparam.runs.artefacts import artefact_path
from carparam.stage import ExperimentSpec, Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions

__all__ = [
    "AeroTrainingDataOptions",
    "AeroTrainingOptions",
    "AeroValidationOptions",
    "AeroSensitivityOptions",
    "AeroTrainingDataStage",
    "AeroTrainingStage",
    "AeroValidationStage",
    "AeroSensitivityStage",
    "TRAINING_DATA",
    "TRAINING",
    "VALIDATION",
    "SENSITIVITY",
    "validation_parameters",
]


#: ``[experiments.aero_map]``: the map FMU, its mapping and optionally the logged lap of the validation
AERO_MAP = ExperimentSpec("aero_map", optional=("logged_lap",))


def _read_aero_map(car):
    """The car's aero map: the vehicle mapping's ``[groups] aero`` element of the vehicle XML."""
    from carparam.aero.maps import parse_aero_element

    return parse_aero_element(car.vehicle.group("aero"), path=car.vehicle_xml.path)


# ----------------------------------------------------------------------------- training data

_RANGE = tuple[float, float] | tuple[float, float, float] | None
_RANGE_KEYS = {n: [n, f"{n}_{'mm' if INPUT_UNITS[n] == 'm' else 'deg'}"] for n in INPUT_NAMES}
_RANGE_FIELDS = {k for keys in _RANGE_KEYS.values() for k in keys}


def box_key(prefix: str, name: str, end: str) -> str:
    """Published key of one end of a box: ``<prefix>_<input>_<min/max>``, the axle last."""
    for axle in ("front", "rear"):
        if name.startswith(axle + "_"):
            return f"{prefix}_{name[len(axle) + 1 :]}_{end}_{axle}"
    return f"{prefix}_{name}_{end}"


def box_parameters(prefix: str, box: dict, where: str, source: str) -> dict:
    """``<prefix>_<input>_{min,max}`` parameters of a box ``{input: (min, max)}`` [m, rad]."""
    return {
        box_key(prefix, n, end): ParameterValue(float(v), INPUT_UNITS[n], f"{where}: {end} {n}", source)
        for n, (lo, hi) in box.items()
        for end, v in (("min", lo), ("max", hi))
    }


class _TrainingDataBase(StageOptions):
    map_nodes: bool = Field(DEFAULTS["map_nodes"], description="every node of the map inside the box")
    n_interior_points: int = Field(
        DEFAULTS["n_interior_points"], ge=0, description="space-filling points inside the box"
    )
    interior_sampling: Literal["sobol", "lhs"] = Field(
        DEFAULTS["interior_sampling"], description="scrambled Sobol sequence or Latin hypercube"
    )
    sampling_seed: int = Field(DEFAULTS["sampling_seed"], description="seed of the interior points")
    chunk_size: int = Field(DEFAULTS["chunk_size"], ge=1, description="points per FMU run")

    @model_validator(mode="after")
    def _check_ranges(self):
        try:
            self.training_data_options()
        except StageError as exc:
            raise ValueError(str(exc)) from None
        return self

    def ranges(self) -> dict:
        """``name -> (min, max[, step])`` [SI] (:func:`carparam.aero.ranges_from_options`)."""
        from carparam.aero.training_data import ranges_from_options

        return ranges_from_options(
            {k: list(v) for k, v in self.model_dump().items() if k in _RANGE_FIELDS and v is not None}
        )

    def training_data_options(self):
        """As :class:`carparam.aero.TrainingDataOptions`."""
        from carparam.aero.training_data import TrainingDataOptions

        return TrainingDataOptions(
            ranges=self.ranges(),
            map_nodes=self.map_nodes,
            n_interior_points=self.n_interior_points,
            interior_sampling=self.interior_sampling,
            sampling_seed=self.sampling_seed,
            chunk_size=self.chunk_size,
        )


#: ``[options.aero_training_data]``: the box as ``<input> = [min, max]`` in SI, or with the unit
#: suffix ``_mm`` (lengths) / ``_deg`` (angles) (a third number, the step, adds a regular grid);
#: inputs not given keep ``DEFAULTS["training_box"]``; and the fields of
#: :class:`carparam.aero.TrainingDataOptions`.
AeroTrainingDataOptions = create_model(
    "AeroTrainingDataOptions",
    __base__=_TrainingDataBase,
    **cast("dict[str, Any]", {k: (_RANGE, None) for keys in _RANGE_KEYS.values() for k in keys}),
)


class AeroTrainingDataStage(Stage):
    """Training table: every map node inside the box plus space-filling points, through the map FMU."""

    name = "aero_training_data"
    option_examples = OptionExamples(("chunk_size", 1.5), ("chunk_size", 0, "greater than or equal to 1"))
    description = "aero-map FMU at the map's nodes and Sobol points -> training table"
    files = ("aero_map_fmu", "aero_map_mapping", "vehicle_xml", "vehicle_mapping")
    experiments = ("aero_map",)
    experiment_specs = (AERO_MAP,)
    vehicle_groups = ("aero",)  # the aero map
    Options = AeroTrainingDataOptions

    def run(self, inputs: StageInputs, options) -> StageResult:
        import time

        from carparam.aero.training_data import MAP_NODE_COLUMN, build_training_points, generate_training_data
        from carparam.fmu.mapping import read_experiment_mapping

        settings = inputs.settings
        opt = options.training_data_options()
        aero_map = _read_aero_map(inputs.car)
        fmu = inputs.file("aero_map_fmu")
        mapping = read_experiment_mapping(inputs.file("aero_map_mapping"))
        n_points = len(build_training_points(opt, aero_map.axes))
        t0 = time.perf_counter()
        with settings.progress(n_points, "points") as progress:
            table = generate_training_data(
                fmu,
                mapping,
                opt,
                n_jobs=settings.n_jobs,
                dask_address=settings.dask_address,
                progress=progress,
                domain=aero_map.axes,
                chunk_cache=settings.chunk_cache,
            )
        elapsed = time.perf_counter() - t0
        units = {
            **{n: INPUT_UNITS[n] for n in INPUT_NAMES},
            MAP_NODE_COLUMN: "1",
            **{n: OUTPUT_UNITS[n] for n in OUTPUT_UNITS},
        }
        n_nodes = int((table[MAP_NODE_COLUMN] == 1.0).sum())
        src = f"aero-map FMU ({fmu.name}): map nodes in the box + {opt.interior_sampling} points"
        P = ParameterValue
        params = {
            "training_points": P(int(len(table)), "1", "points of the training table", src),
            "training_map_nodes": P(n_nodes, "1", "of them: nodes of the aero map inside the training box", src),
            "training_interior_points": P(
                int(len(table)) - n_nodes,
                "1",
                f"of them: other points ({opt.interior_sampling}, seed {opt.sampling_seed}"
                f"{', plus a regular grid' if opt.grid_steps else ''})",
                src,
            ),
            "fmu_runs": P(
                int(-(-len(table) // opt.chunk_size)),
                "1",
                f"FMU runs (chunks of up to {opt.chunk_size} points as a time series)",
                src,
            ),
            **box_parameters("training_box", opt.box, "training box", "car.toml [options.aero_training_data]"),
        }
        return StageResult(
            self.name,
            params,
            tables={"table": Table(table, units=units, meta={"options_si": opt.to_dict()})},
            metrics={
                "n_points": int(len(table)),
                "n_map_nodes": n_nodes,
                "chunk_size": opt.chunk_size,
                "generation_time_s": round(elapsed, 3),
                "options_si": opt.to_dict(),
                "training_box": {n: list(b) for n, b in opt.box.items()},
                "output_min": {n: float(table[n].min()) for n in OUTPUT_UNITS},
                "output_max": {n: float(table[n].max()) for n in OUTPUT_UNITS},
            },
        )


# ----------------------------------------------------------------------------- training


def _training_fields() -> dict:
    from carparam.aero.training import TrainingOptions

    out = {}
    for name, f in TrainingOptions.__dataclass_fields__.items():
        default = f.default
        annotation = {
            "hidden_layers": tuple[int, ...],
            "input_names": tuple[str, ...],
            "output_names": tuple[str, ...],
            "knot_steepness": tuple[float, ...],
        }.get(name, type(default))
        if name in (
            "max_iterations",
            "check_every",
            "patience",
            "lbfgs_patience",
            "lbfgs_history",
            "adam_batch_size",
            "n_threads",
        ):
            out[name] = (annotation, Field(default, ge=1))
        elif name == "lbfgs_iterations":
            out[name] = (annotation, Field(default, ge=0))
        elif name == "knot_share":
            out[name] = (annotation, Field(default, ge=0.0, le=1.0))
        elif name in ("time_limit_s", "adam_learning_rate", "min_improvement"):
            out[name] = (annotation, Field(default, gt=0.0) if name != "min_improvement" else Field(default, ge=0.0))
        else:
            out[name] = (annotation, default)
    return out


class _TrainingBase(StageOptions):
    @model_validator(mode="after")
    def _check_training(self):
        try:
            self.training_options()
        except StageError as exc:
            raise ValueError(str(exc)) from None
        return self

    def training_options(self):
        """As :class:`carparam.aero.TrainingOptions`."""
        from carparam.aero.training import TrainingOptions

        return TrainingOptions(
            **{k: v for k, v in self.model_dump().items() if k in TrainingOptions.__dataclass_fields__}
        )


#: ``[options.aero_training]``: the fields of :class:`carparam.aero.TrainingOptions`.
AeroTrainingOptions = create_model("AeroTrainingOptions", __base__=_TrainingBase, **_training_fields())


class AeroTrainingStage(Stage):
    """Train the aero network on the training table; export ``aero_nn.json``."""

    name = "aero_training"
    option_examples = OptionExamples(("hidden_layers", "wide"), ("max_iterations", 0, "greater than or equal to 1"))
    description = "training table -> 2 x 100 tanh network (aero_nn.json): Adam, then an L-BFGS polish"
    upstream = ("aero_training_data",)
    experiments = ("aero_map",)
    experiment_specs = (AERO_MAP,)
    Options = AeroTrainingOptions

    def run(self, inputs: StageInputs, options) -> StageResult:
        from carparam.aero.training import train_network, write_training_outputs

        table = inputs.upstream["aero_training_data"].read_table("table")
        opt = options.training_options()
        # a run killed mid-training resumes from its checkpoint, to the same network
        result = train_network(table, opt, checkpoint_dir=inputs.settings.chunk_cache)
        if result.resumed_at_step is not None:
            logging.getLogger("carparam").info(
                "aero_training resumed from its checkpoint at step %d", result.resumed_at_step
            )
        with tempfile.TemporaryDirectory() as tmp:
            written = write_training_outputs(result, tmp)
            network = Path(written["aero_nn.json"]).read_bytes()
            curve = Path(written["training_curve.csv"]).read_bytes()
        src = (
            f"torch training ({'-'.join(str(n) for n in result.network.layer_sizes)} {opt.activation}, {opt.optimizer})"
        )
        P = ParameterValue
        return StageResult(
            self.name,
            {
                "network": P(
                    artefact_path(self.name, "aero_nn", "json", network),
                    "",
                    "aero_nn.json (carparam-aero-nn v1), relative to the output folder",
                    src,
                ),
                "epochs": P(
                    int(result.iterations[-1]), "1", "optimiser steps run: Adam epochs plus L-BFGS iterations", src
                ),
                "validation_accuracy": P(
                    result.validation_accuracy_pct,
                    "%",
                    "100 - mean abs error on the held-out split, % of range, averaged over outputs",
                    src,
                ),
                "validation_p99_error": P(
                    float(max(result.validation_p99_pct.values())),
                    "%",
                    "largest p99 abs error over the outputs on the held-out (off-grid) points, % of range",
                    src,
                ),
                "validation_max_error": P(
                    float(max(result.validation_max_pct.values())),
                    "%",
                    "largest max abs error over the outputs on the held-out (off-grid) points, % of range",
                    src,
                ),
            },
            files={
                "aero_nn": OutputFile("json", network, meta={"format": "carparam-aero-nn v1"}),
                "training_curve": OutputFile("csv", curve, units={"train_loss": "1", "validation_loss": "1"}),
            },
            # the wall time is a number about the run (a metric), not a parameter: it differs run to run
            metrics={
                "training_time_s": result.training_time_s,
                "stop_reason": result.stop_reason,
                "iterations": int(result.iterations[-1]),
                "best_iteration": result.best_iteration,
                "n_train": result.n_train,
                "n_validation": result.n_validation,
                "layer_sizes": list(result.network.layer_sizes),
                "validation_rms_pct": result.validation_rms_pct,
                "validation_mean_abs_pct": result.validation_mean_abs_pct,
                "validation_accuracy_pct": result.validation_accuracy_pct,
                "validation_p99_pct": result.validation_p99_pct,
                "validation_max_pct": result.validation_max_pct,
                "n_knot_neurons": result.n_knot_neurons,
            },
            detail=result,
        )

    def figures(self, result: StageResult, folder) -> list:
        from carparam.aero.plots import plot_training_curve

        return [plot_training_curve(result.detail, Path(folder))]


# ----------------------------------------------------------------------------- validation

_STATS = (("mean_pct", "mean"), ("p99_pct", "p99"), ("max_pct", "max"))
_COMPARISONS = {
    "network_vs_interpolation": "|network - multilinear interpolation|",
    "network_vs_logged": "|network - logged|",
    "interpolation_vs_logged": "|multilinear interpolation - logged|",
}


def validation_parameters(
    metrics: dict, network_path: str, layer_sizes, src_offgrid: str, src_lap: str, training: dict | None = None
) -> dict:
    """The published parameters of the validation: network path, layer sizes, error statistics.

    Parameters
    ----------
    metrics : dict
        :attr:`carparam.aero.ValidationResult.metrics`.
    network_path : str
        Path of ``aero_nn.json`` relative to the output folder.
    layer_sizes : sequence of int
        Nodes per layer, inputs first.
    src_offgrid, src_lap : str
        Provenance notes.
    training : dict, optional
        The network's training metadata (``AeroNetwork.metadata``): points, map nodes, held-out
        points, kept step, stop reasons.

    Returns
    -------
    dict of str -> ParameterValue
        ``network``, ``network_layer_sizes``, ``training_*`` (from ``training``),
        ``offgrid_<coef>_<stat>_error`` (training box), ``offgrid_lap_box_<coef>_<stat>_error``
        (the logged lap's bounding box), ``lap_<coef>_<comparison>_<stat>_error`` [%] (stat: mean,
        p99, max), and both boxes, ``training_box_*`` and ``lap_box_*`` [m, rad].
    """
    P = ParameterValue
    params = {
        "network": P(
            network_path,
            "",
            "aero_nn.json (carparam-aero-nn v1), path relative to the output folder",
            "aero_training stage",
        ),
        "network_layer_sizes": P(
            [int(n) for n in layer_sizes], "1", "nodes per layer, inputs first", "aero_training stage"
        ),
    }
    params.update(_training_parameters(training))
    n = metrics["n_offgrid_points"]
    for box, where in (("offgrid", "training box"), ("offgrid_lap_box", "logged lap's bounding box")):
        for coef, stats in metrics.get(box, {}).items():
            for key, label in _STATS:
                params[f"{box}_{coef}_{label}_error"] = P(
                    stats[key],
                    "%",
                    f"{label} |network - multilinear interpolation| of {coef} at {n} random "
                    f"off-grid points in the {where}, % of its range over the training data",
                    src_offgrid,
                )
    params.update(
        box_parameters(
            "training_box",
            metrics.get("training_box", {}),
            "training box (the network's training domain)",
            "aero_training stage",
        )
    )
    params.update(box_parameters("lap_box", metrics.get("lap_box", {}), "logged lap's bounding box", src_lap))
    for comp, what in _COMPARISONS.items():
        for coef, stats in metrics.get("lap", {}).get(comp, {}).items():
            for key, label in _STATS:
                params[f"lap_{coef}_{comp}_{label}_error"] = P(
                    stats[key], "%", f"{label} {what} of {coef} over the logged lap, % of its range", src_lap
                )
    return params


#: the published name of each training-metadata key of ``AeroNetwork.metadata``
_TRAINING_NAMES = {
    "n_points": "training_points",
    "n_map_nodes": "training_map_nodes",
    "n_validation": "training_held_out_points",
    "best_iteration": "training_best_step",
    "stop_reason": "training_stop_reason",
}


def _training_parameters(training: dict | None) -> dict:
    """The ``training_*`` parameters from a network's training metadata (those it has; none without it)."""
    params: dict = {}
    for key, unit, what in (
        ("n_points", "1", "training points (map nodes + interior points)"),
        ("n_map_nodes", "1", "of them: nodes of the aero map inside the training box"),
        ("n_validation", "1", "of them: held out for early stopping"),
        ("best_iteration", "1", "optimiser step of the kept weights (Adam epochs + L-BFGS iterations)"),
        ("stop_reason", "", "why each training phase stopped"),
    ):
        if training is not None and key in training:
            params[_TRAINING_NAMES[key]] = ParameterValue(training[key], unit, what, "aero_nn.json training metadata")
    return params


class AeroValidationOptions(StageOptions):
    """``[options.aero_validation]``: fields of :class:`carparam.aero.ValidationOptions`."""

    n_offgrid_points: int = Field(DEFAULTS["n_offgrid_points"], ge=1)
    seed: int = DEFAULTS["validation_seed"]
    lap_outputs: tuple[str, ...] = LAP_OUTPUT_NAMES


class AeroValidationStage(Stage[AeroValidationOptions]):
    """Validate the network against the map (off the grid) and a logged lap; published as ``aero``."""

    name = "aero_validation"
    option_examples = OptionExamples(("n_offgrid_points", [1]), ("n_offgrid_points", 0, "greater than or equal to 1"))
    description = "network vs multilinear interpolation of the map and vs the logged lap"
    publish_as = "aero"
    check = True
    files = ("vehicle_xml", "vehicle_mapping", "aero_map_logged_lap?")
    upstream = ("aero_training",)
    experiments = ("aero_map",)
    experiment_specs = (AERO_MAP,)
    vehicle_groups = ("aero",)  # the aero map
    Options = AeroValidationOptions

    def run(self, inputs: StageInputs, options: AeroValidationOptions) -> StageResult:
        import pandas as pd

        from carparam.aero.network import AeroNetwork
        from carparam.aero.validation import ValidationOptions, read_logged_lap, validate_network

        training = inputs.upstream["aero_training"]
        net = AeroNetwork.load(training.path("aero_nn"))
        aero_map = _read_aero_map(inputs.car)
        lap_rec = inputs.car.experiment("aero_map").logged_lap
        lap = read_logged_lap(lap_rec.path) if lap_rec is not None else None
        result = validate_network(net, aero_map.axes, aero_map.tables, lap, ValidationOptions(**options.model_dump()))
        offgrid = pd.DataFrame(result.offgrid_points, columns=list(INPUT_NAMES))
        for j, c in enumerate(result.output_names):
            offgrid[f"{c}_interpolation"] = result.offgrid_interpolation[:, j]
            offgrid[f"{c}_network"] = result.offgrid_network[:, j]
        tables = {"offgrid": Table(offgrid, description="random off-grid points: interpolation and network")}
        if result.lap is not None:
            tables["lap_traces"] = Table(result.lap, description="logged lap: logged, interpolation, network")
        import json

        files = {
            "metrics": OutputFile(
                "json",
                json.dumps(result.metrics, indent=2, sort_keys=True, default=float).encode(),
                units={"*_pct": "%"},
            )
        }
        src_offgrid = f"validation vs multilinear interpolation of the map ({inputs.car.vehicle_xml.path.name} <aero>)"
        src_lap = "validation on the logged lap" + (f" ({lap_rec.path.name})" if lap_rec is not None else "")
        params = validation_parameters(
            result.metrics,
            training.result.value("network"),
            net.layer_sizes,
            src_offgrid,
            src_lap,
            training=net.metadata,
        )
        return StageResult(
            self.name,
            params,
            tables=tables,
            files=files,
            metrics=result.metrics,
            exports={"aero_nn.json": training.result.value("network")},  # the validated network, ready to load
            detail=result,
        )

    def figures(self, result: StageResult, folder) -> list:
        from carparam.aero.plots import plot_lap_comparison, plot_offgrid_errors

        return [plot_offgrid_errors(result.detail, Path(folder)), *plot_lap_comparison(result.detail, Path(folder))]


# ----------------------------------------------------------------------------- sensitivity study

#: ``[options.aero_sensitivity]``: the training options plus ``nodes`` (one network per entry, the
#: whole table) and ``sizes`` (one default network per entry: the map nodes plus the first
#: ``size`` interior points).
AeroSensitivityOptions = create_model(
    "AeroSensitivityOptions",
    __base__=_TrainingBase,
    **_training_fields(),
    nodes=(tuple[int, ...], Field(DEFAULTS["sensitivity_nodes"], min_length=1)),
    sizes=(tuple[int, ...], Field(DEFAULTS["sensitivity_sizes"])),
)


class AeroSensitivityStage(Stage):
    """Network size and training-set size vs off-grid error and training time (thesis figure 30)."""

    name = "aero_sensitivity"
    description = "one training per node count and per training-set size -> error vs training time"
    files = ("vehicle_xml", "vehicle_mapping")
    upstream = ("aero_training_data",)
    experiments = ("aero_map",)
    experiment_specs = (AERO_MAP,)
    vehicle_groups = ("aero",)  # the aero map
    Options = AeroSensitivityOptions

    def run(self, inputs: StageInputs, options) -> StageResult:
        from carparam.aero.sensitivity import run_sensitivity_study

        if any(n < 1 for n in (*options.nodes, *options.sizes)):
            raise StageError(
                f"aero_sensitivity nodes {list(options.nodes)}, sizes {list(options.sizes)}; expected positive integers"
            )
        table = inputs.upstream["aero_training_data"].read_table("table")
        aero_map = _read_aero_map(inputs.car)
        with inputs.settings.progress(len(options.nodes) + len(options.sizes), "networks") as progress:
            study = run_sensitivity_study(
                table,
                list(options.nodes),
                options.training_options(),
                sizes=list(options.sizes),
                map_axes=aero_map.axes,
                map_tables=aero_map.tables,
                progress=progress,
            )
        t = study.table
        src = "one training per row, same data, split rule and seed"
        P = ParameterValue
        params = {}
        for sweep, prefix, col, what in (
            ("neurons", "", "nodes", "nodes per hidden layer (two layers)"),
            ("training_size", "training_size_", "n_interior_points", "interior training points (plus the map nodes)"),
        ):
            r = t[t["study"] == sweep]
            if r.empty:
                continue
            key = "nodes" if sweep == "neurons" else "training_size_interior_points"
            params[key] = P(r[col].astype(int).tolist(), "1", what, src)
            params[f"{prefix}training_time"] = P(
                r["training_time_s"].astype(float).tolist(), "s", "wall time of each training", src
            )
            params[f"{prefix}validation_accuracy"] = P(
                r["validation_accuracy_pct"].astype(float).tolist(),
                "%",
                "100 - mean abs held-out error, % of range",
                src,
            )
            params[f"{prefix}validation_p99_error"] = P(
                r["validation_p99_pct"].astype(float).tolist(), "%", "largest p99 abs held-out error over outputs", src
            )
            for stat in ("p99", "max"):
                params[f"{prefix}offgrid_{stat}_error"] = P(
                    r[f"offgrid_{stat}_pct"].astype(float).tolist(),
                    "%",
                    f"largest {stat} abs error over the coefficients, off-grid over the training box, % of range",
                    src,
                )
        units = {c: "%" for c in t.columns if c.endswith("_pct")} | {"training_time_s": "s"}
        return StageResult(
            self.name,
            params,
            tables={"table": Table(t, units=units)},
            metrics={"rows": t.to_dict(orient="records")},
            detail=study,
        )

    def figures(self, result: StageResult, folder) -> list:
        from carparam.aero.plots import plot_sensitivity

        out = plot_sensitivity(result.detail, Path(folder))
        return out if isinstance(out, list) else [out]


TRAINING_DATA = AeroTrainingDataStage()
TRAINING = AeroTrainingStage()
VALIDATION = AeroValidationStage()
SENSITIVITY = AeroSensitivityStage()
