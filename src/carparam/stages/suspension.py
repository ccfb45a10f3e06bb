"""The suspension stage: sweep FMUs (or the user's CSV files) -> MR tables -> polynomial fits, and
the elastic-element rates of the vehicle XML.

One stage for both axles::

    suspension(front FMU + mapping | front CSV + column mapping,
               rear FMU + mapping | rear CSV + column mapping, [options.suspension],
               the element rates and nominal motion ratios of the vehicle XML)
        -> fits corner_damper_front ... arb_rear (polynomial coefficients, basis, r2, range),
           the rates spring_rate_front ... heave_damper_rate_rear, one sweep table per axle (CSV),
           one figure per fit

Elastic-element rates (vehicle XML, SI) and the motion ratio each pairs with:

========================== ========= ==================== ==========================================
parameter                  unit      element              motion ratio
========================== ========= ==================== ==========================================
``spring_rate_<axle>``     N/m       corner spring        ``spring_motion_ratio_<axle>`` (XML, dz_w/ds)
``heave_spring_rate_<a>``  N/m       heave spring         fit ``heave_spring_<axle>`` (2 dz_avg/ds)
``arb_rate_<axle>``        N.m/rad   anti-roll bar        fit ``arb_<axle>`` [m/rad]
``damper_rate_<axle>``     N.s/m     corner damper        fit ``corner_damper_<axle>`` (dz_w/ds)
``heave_damper_rate_<a>``  N.s/m     heave damper         fit ``heave_damper_<axle>``
========================== ========= ==================== ==========================================

The XML's nominal ``heave_motion_ratio`` and ``arb_motion_ratio`` are published too
(``heave_motion_ratio_<axle>``, ``arb_motion_ratio_<axle>``): the fits replace them where a sweep
exists. The rates enter the cache key by value (:attr:`SuspensionStage.vehicle_values`), so an
edit elsewhere in the XML does not rerun the sweeps.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, model_validator

from carparam.errors import InputFileError, StageError
from carparam.results import Fit, ParameterValue, StageResult, Table
from carparam.stage import ExperimentSpec, Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions
from carparam.suspension.elements import DEFAULTS
from carparam.suspension.sweeps import SweepSpec
from carparam.suspension.tables import SEMANTIC_COLUMNS

if TYPE_CHECKING:  # modules run() imports anyway
    import pandas as pd

    from carparam.fmu.mapping import ExperimentMapping
    from carparam.inputs import ExperimentInputs
    from carparam.suspension.sweeps import SweepCase

__all__ = ["SuspensionOptions", "SuspensionStage", "STAGE", "ELEMENT_RATES"]

AXLES = ("front", "rear")

#: published rate -> (vehicle parameter suffix, unit, element, what it pairs with)
ELEMENT_RATES = {
    "spring_rate": ("spring_rate", "N/m", "corner spring", "spring_motion_ratio_{axle} (XML, nominal dz_w/ds)"),
    "heave_spring_rate": ("heave_spring_rate", "N/m", "heave spring", "fit heave_spring_{axle}"),
    "arb_rate": ("arb_rate", "N.m/rad", "anti-roll bar (torsional)", "fit arb_{axle} [m/rad]"),
    "damper_rate": ("damper_rate", "N.s/m", "corner damper", "fit corner_damper_{axle}"),
    "heave_damper_rate": ("heave_damper_rate", "N.s/m", "heave damper", "fit heave_damper_{axle}"),
}
#: published nominal motion ratio -> (vehicle parameter suffix, unit, meaning)
NOMINAL_RATIOS = {
    "spring_motion_ratio": ("spring_motion_ratio", "1", "corner spring motion ratio dz_wheel/ds_spring (nominal)"),
    "heave_motion_ratio": ("heave_motion_ratio", "1", "heave motion ratio 2 dz_avg/ds_heave (nominal)"),
    "arb_motion_ratio": ("arb_motion_ratio", "m", "ARB motion ratio t dtheta_car/dtheta_arb (nominal)"),
}
_ELEMENT_TEXT = {
    "corner_damper": "corner damper",
    "torsion_bar": "torsion bar",
    "heave_spring": "heave spring",
    "heave_damper": "heave damper",
    "arb": "anti-roll bar",
}


class SuspensionOptions(StageOptions):
    """``[options.suspension]``: per-axle sweep ranges, shared sweep keys and the fit options."""

    front: dict | None = Field(None, description="front sweep ranges (carparam.suspension.SweepSpec.from_options)")
    rear: dict | None = Field(None, description="rear sweep ranges")
    ramp_time_s: float | None = Field(None, gt=0.0, description="ramp duration of every sweep run [s]")
    experiments: tuple[str, ...] | None = None
    opposite_wheel_m: float = DEFAULTS["opposite_wheel_m"]
    position_tol_m: float = Field(DEFAULTS["position_tol_m"], gt=0.0)
    parallel_tol_m: float = Field(DEFAULTS["parallel_tol_m"], gt=0.0)
    steer_zero_tol: float = Field(DEFAULTS["steer_zero_tol"], gt=0.0)
    corner_degree: int = Field(DEFAULTS["corner_degree"], ge=1, le=6)
    heave_degree: int = Field(DEFAULTS["heave_degree"], ge=1, le=6)
    arb_degree: int = Field(DEFAULTS["arb_degree"], ge=1, le=6)
    arb_min_dz_m: float = Field(DEFAULTS["arb_min_dz_m"], ge=0.0)
    steer_unit: Literal["m", "rad"] | None = None

    @model_validator(mode="after")
    def _check_sweeps(self):
        for axle in AXLES:
            if getattr(self, axle) is not None:
                self.sweep_spec(axle)
        return self

    def sweep_spec(self, axle: str) -> SweepSpec:
        """The axle's :class:`SweepSpec` (shared ``ramp_time_s`` / ``experiments`` below the axle's own)."""
        table = getattr(self, axle)
        if table is None:
            raise InputFileError(
                f"[options.suspension] {axle} missing; expected the {axle} sweep ranges "
                "({ wheel_travel_min_mm = ..., wheel_travel_max_mm = ..., ... }) for the sweep FMU"
            )
        shared = {
            k: v for k, v in (("ramp_time_s", self.ramp_time_s), ("experiments", self.experiments)) if v is not None
        }
        return SweepSpec.from_options({**shared, **table}, where=f"[options.suspension] {axle}")

    def fit_options(self) -> dict:
        """Options of :func:`carparam.suspension.compute_suspension_parameters`."""
        out = {k: getattr(self, k) for k in DEFAULTS}
        if self.steer_unit is not None:
            out["steer_unit"] = self.steer_unit
        return out


def _column_units(table, mapping) -> dict:
    """SI unit of each column of a sweep table (sidecar metadata)."""
    from carparam.units import si_unit

    units = {"time": "s", "held_m": "m"}
    for col in table.columns:
        if col in SEMANTIC_COLUMNS:
            u = SEMANTIC_COLUMNS[col][1]
            units[col] = table.attrs.get("steer_unit", u) if col == "steer" else u
        elif mapping is not None and col in mapping.signals:
            units[col] = si_unit(mapping.signals[col].unit)
    if "steer_held" in table.columns:
        units["steer_held"] = table.attrs.get("steer_unit", "m")
    return units


class SuspensionStage(Stage[SuspensionOptions]):
    """Sweep both axles (or read their CSVs), fit every element's MR polynomial, publish the rates."""

    name = "suspension"
    option_examples = OptionExamples(("corner_degree", "three"), ("heave_degree", 0, "greater than or equal to 1"))
    description = "kinematic sweep FMUs (or CSV) -> motion-ratio polynomials; XML element rates"
    files = tuple(f"suspension_{a}_{k}" for a in AXLES for k in ("fmu?", "csv?", "mapping"))
    experiments = ("suspension_front", "suspension_rear")
    experiment_specs = tuple(ExperimentSpec(e, one_of=("fmu", "csv")) for e in experiments)
    vehicle_values = tuple(f"{a}.{p[0]}" for a in AXLES for p in [*ELEMENT_RATES.values(), *NOMINAL_RATIOS.values()])
    Options = SuspensionOptions

    def _start_values(self, car, axle):
        from carparam.suspension.sweeps import sweep_start_values

        exp = car.experiments.get(f"suspension_{axle}")
        if exp is None or exp.fmu is None or exp.csv is not None:
            return None
        return sweep_start_values(exp.mapping.path, vehicle=car.vehicle, options=car.stage_options(self.name))

    def run(self, inputs: StageInputs, options: SuspensionOptions) -> StageResult:
        from carparam.suspension.elements import compute_suspension_parameters

        car = inputs.car
        plans, total = _sweep_plans(car, options)
        t0 = time.perf_counter()
        frames, tables, metrics = self._sweep_tables(car, inputs.settings, plans, total)
        metrics["sweep_wall_s"] = round(time.perf_counter() - t0, 3)
        fit_options = options.fit_options()
        steer_unit = frames["front"].attrs.get("steer_unit")
        if steer_unit and "steer_unit" not in fit_options:
            fit_options["steer_unit"] = steer_unit
        result = compute_suspension_parameters(frames["front"], frames["rear"], options=fit_options)
        fits = _published_fits(result, plans)
        metrics["min_r2"] = min((f.statistics["r2"] for f in fits.values()), default=float("nan"))
        return StageResult(
            self.name,
            _rate_parameters(car.vehicle),
            fits=fits,
            tables=tables,
            metrics=metrics,
            detail=(result, {k: v for k, v in fit_options.items() if k != "steer_unit"}),
        )

    def _sweep_tables(self, car, settings, plans: dict, total: int):
        """Each axle's sweep table, read from its CSV or run through its FMU: ``(frames, tables, metrics)``."""
        from carparam.fmu.mapping import read_experiment_mapping
        from carparam.suspension.sweeps import run_sweep
        from carparam.suspension.tables import read_suspension_csv

        frames: dict[str, pd.DataFrame] = {}
        tables: dict[str, Table] = {}
        metrics: dict[str, Any] = {}
        mappings: dict[str, ExperimentMapping | None] = {}
        with settings.progress(max(total, 1), "runs") as progress:
            done = 0
            for axle, (route, exp, cases) in plans.items():
                # the plan and load_car made these present (every experiment has a mapping)
                assert exp.mapping is not None
                if route == "csv":
                    assert exp.csv is not None
                    frame = read_suspension_csv(
                        exp.csv.path,
                        exp.mapping.path,
                        required=("z_left", "z_right") + (("steer",) if axle == "front" else ()),
                    )
                    mappings[axle] = None
                    metrics[f"{axle}_source"] = "csv"
                else:
                    assert exp.fmu is not None and cases is not None
                    mapping = read_experiment_mapping(exp.mapping.path)
                    mappings[axle] = mapping

                    def _progress(n_done, _n, offset=done):
                        progress(offset + n_done, total)

                    frame = run_sweep(
                        exp.fmu.path,
                        cases,
                        mapping,
                        start_values=self._start_values(car, axle),
                        n_jobs=settings.n_jobs,
                        dask_address=settings.dask_address,
                        chunk_cache=settings.chunk_cache,
                        progress=_progress,
                    )
                    done += len(cases)
                    metrics[f"{axle}_source"] = "fmu"
                    metrics[f"{axle}_runs"] = len(cases)
                metrics[f"{axle}_rows"] = int(len(frame))
                frames[axle] = frame
                tables[f"sweep_{axle}"] = Table(
                    frame, units=_column_units(frame, mappings[axle]), description=f"{axle} axle sweep table (SI)"
                )
        return frames, tables, metrics

    def figures(self, result: StageResult, folder) -> list:
        from carparam.suspension.plots import plot_suspension_fits

        fits, fit_options = result.detail
        return plot_suspension_fits(fits, Path(folder), options=fit_options)


def _sweep_plans(car, options: SuspensionOptions) -> tuple[dict, int]:
    """Each axle's route: ``{axle: ("csv" | "fmu", experiment, sweep cases or None)}``, and the FMU runs in all."""
    from carparam.suspension.sweeps import sweep_cases

    plans: dict[str, tuple[str, ExperimentInputs, list[SweepCase] | None]] = {}
    total = 0
    for axle in AXLES:
        exp = car.experiment(f"suspension_{axle}")
        if exp.csv is not None:
            plans[axle] = ("csv", exp, None)
        elif exp.fmu is not None:
            axle_cases = sweep_cases(options.sweep_spec(axle))
            plans[axle] = ("fmu", exp, axle_cases)
            total += len(axle_cases)
        else:  # pragma: no cover - load_car requires fmu or csv
            raise StageError(
                f"suspension {axle}: neither a sweep FMU nor a CSV; expected "
                f'[experiments.suspension_{axle}] fmu = "..." or csv = "..." in car.toml'
            )
    return plans, total


def _published_fits(result, plans: dict) -> dict[str, Fit]:
    """The motion-ratio polynomials as workbook fits, each naming the sweep it was fitted to."""
    fits: dict[str, Fit] = {}
    for name, fit in result.fits.items():
        elem, axle = name.rsplit("_", 1)
        route, exp, _ = plans[axle]
        record = exp.fmu if route == "fmu" else exp.csv
        assert record is not None  # the plan's route names the record it read
        src = (
            f"suspension sweep FMU ({record.path.name})"
            if route == "fmu"
            else f"suspension sweep CSV ({record.path.name})"
        )
        p = fit.as_parameter()
        fits[name] = Fit(
            "polynomial",
            p["value"],
            p["basis"],
            p["variables"],
            p["range"],
            p["unit"],
            f"{axle} {_ELEMENT_TEXT[elem]} motion ratio: polynomial in ({', '.join(fit.variables)}), "
            "coefficients in basis order",
            f"{src}, least-squares polynomial",
            statistics={k: p[k] for k in ("r2", "rms", "max_residual", "n_rows")},
        )
    return fits


def _rate_parameters(v) -> dict[str, ParameterValue]:
    """The element rates and nominal ratios the workbook takes from the vehicle XML, per axle."""
    params: dict[str, ParameterValue] = {}
    for axle in AXLES:
        for name, (key, unit, element, pairs) in ELEMENT_RATES.items():
            params[f"{name}_{axle}"] = ParameterValue(
                float(v[f"{axle}.{key}"]),
                unit,
                f"{axle} {element} rate; pairs with {pairs.format(axle=axle)}",
                f"vehicle XML ({axle}.{key})",
            )
        for name, (key, unit, text) in NOMINAL_RATIOS.items():
            params[f"{name}_{axle}"] = ParameterValue(
                float(v[f"{axle}.{key}"]), unit, f"{axle} {text}", f"vehicle XML ({axle}.{key})"
            )
    return params


STAGE = SuspensionStage()
