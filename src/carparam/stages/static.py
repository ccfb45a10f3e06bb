"""Static stage: mass, inertia and geometry of the car at static equilibrium.

Input is the last sample of a static-equilibrium experiment (the car resting on its wheels until it
settles), as semantic signals in SI (see the static mapping file). Coordinate system: x rearward,
y to the right, z up, ground at z = 0 (``docs/vehicle-xml.md``). The stage derives the geometric
quantities the FMU does not output directly (wheelbase, tracks, CoG behind the front axle, ...).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from carparam.errors import StageError
from carparam.io.car import ExperimentSpec
from carparam.results import ParameterValue, StageResult, Table
from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions

__all__ = ["STATIC_SIGNALS", "DEFAULTS", "compute_static_parameters", "plot_settling", "StaticStage", "STAGE"]

CORNERS = ("fl", "fr", "rl", "rr")

#: semantic signals the static stage reads from the experiment (names of the mapping's [signals])
STATIC_SIGNALS = (
    "total_mass",
    "sprung_mass",
    "unsprung_mass_front",
    "unsprung_mass_rear",
    "roll_inertia",
    "pitch_inertia",
    "yaw_inertia",
    "cog_x",
    "cog_y",
    "cog_z",
    "ride_height_front",
    "ride_height_rear",
    "settle_residual",
    *[f"wheel_centre_{c}_{a}" for c in CORNERS for a in "xyz"],
    *[f"wheel_load_{c}" for c in CORNERS],
    *[f"rolling_radius_{c}" for c in CORNERS],
)

#: the parameters the static stage publishes (what ``source = "static:<key>"`` may name)
STATIC_PUBLISHES = (
    "total_mass",
    "sprung_mass",
    "unsprung_mass_front",
    "unsprung_mass_rear",
    "roll_inertia",
    "pitch_inertia",
    "yaw_inertia",
    "wheelbase",
    "track_front",
    "track_rear",
    "cog_x",
    "cog_y",
    "cog_height",
    "ride_height_front",
    "ride_height_rear",
    "rolling_radius_front",
    "rolling_radius_rear",
    "loaded_radius_front",
    "loaded_radius_rear",
    "wheel_load_front",
    "wheel_load_rear",
    "weight_distribution_front",
    "wheel_spin_inertia_front",
    "wheel_spin_inertia_rear",
    "ride_height_x_front",
    "ride_height_x_rear",
)

DEFAULTS: dict[str, Any] = {
    "settle_tolerance_m_per_s": 1e-3,  # largest DOF speed accepted as settled [m/s or rad/s]
    "gravity_m_per_s2": 9.80665,
}


def compute_static_parameters(
    signals: dict[str, float], *, settle_tolerance_m_per_s: float | None = None, source: str = "static experiment"
) -> StageResult:
    """Derive the static parameters from the settled state of the static experiment.

    Parameters
    ----------
    signals : dict
        Semantic signal name -> final value [SI] (``STATIC_SIGNALS``).
    settle_tolerance_m_per_s : float, optional
        Largest DOF speed accepted as settled [m/s]; default ``DEFAULTS``.
    source : str
        Provenance note written with every parameter.

    Returns
    -------
    StageResult
        ``total_mass, sprung_mass, unsprung_mass_front, unsprung_mass_rear, roll_inertia,
        pitch_inertia, yaw_inertia, wheelbase, track_front, track_rear, cog_x`` (behind the front
        axle), ``cog_y, cog_height, ride_height_front, ride_height_rear, rolling_radius_front,
        rolling_radius_rear, loaded_radius_front, loaded_radius_rear`` and the wheel loads.

    Raises
    ------
    StageError
        A signal missing or non-finite, the run not settled, or masses that do not add up.
    """
    s = _checked_signals(signals, settle_tolerance_m_per_s)
    w = {c: np.array([s[f"wheel_centre_{c}_{a}"] for a in "xyz"]) for c in CORNERS}
    front_x = 0.5 * (w["fl"][0] + w["fr"][0])
    rear_x = 0.5 * (w["rl"][0] + w["rr"][0])
    wheelbase = rear_x - front_x
    if wheelbase <= 0:
        raise StageError(
            f"static experiment: wheelbase {wheelbase:g} m from wheel centres; expected > 0 "
            "(is x rearward in the mapping?)"
        )
    total_load = sum(s[f"wheel_load_{c}"] for c in CORNERS)
    params = _static_parameter_values(s, w, front_x, wheelbase, source)
    g = DEFAULTS["gravity_m_per_s2"]
    metrics = {"load_balance_error": total_load / (s["total_mass"] * g) - 1.0, "settle_residual": s["settle_residual"]}
    return StageResult("static", params, metrics=metrics)


def _checked_signals(signals: dict[str, float], settle_tolerance_m_per_s: float | None) -> dict[str, float]:
    """The static signals as floats, checked: all present and finite, settled, masses that add up.

    Raises StageError for a missing or non-finite signal, a largest DOF speed at the end above the
    tolerance [m/s], or sprung + unsprung masses not the total.
    """
    missing = [s for s in STATIC_SIGNALS if s not in signals]
    if missing:
        raise StageError(f"static experiment: signals missing: {', '.join(missing)}")
    s = {k: float(signals[k]) for k in STATIC_SIGNALS}
    bad = [k for k, v in s.items() if not np.isfinite(v)]
    if bad:
        raise StageError(f"static experiment: non-finite values for {', '.join(bad)}")
    tol = DEFAULTS["settle_tolerance_m_per_s"] if settle_tolerance_m_per_s is None else settle_tolerance_m_per_s
    if s["settle_residual"] > tol:
        raise StageError(
            f"static experiment did not settle: largest DOF speed {s['settle_residual']:.3g} at the "
            f"end; expected <= {tol:g} (lengthen stop_time in the static mapping)"
        )
    unsprung = 2.0 * (s["unsprung_mass_front"] + s["unsprung_mass_rear"])
    if abs(s["sprung_mass"] + unsprung - s["total_mass"]) > 1e-6 * s["total_mass"]:
        raise StageError(
            f"static experiment: sprung {s['sprung_mass']:g} kg + unsprung {unsprung:g} kg "
            f"!= total {s['total_mass']:g} kg"
        )
    return s


def _static_parameter_values(s: dict, w: dict, front_x: float, wheelbase: float, src: str) -> dict:
    """The static stage's parameters from the settled signals ``s`` and wheel centres ``w`` [m] (SI)."""
    loads = {c: s[f"wheel_load_{c}"] for c in CORNERS}
    total_load = sum(loads.values())
    P = ParameterValue
    return {
        "total_mass": P(s["total_mass"], "kg", "total vehicle mass incl. driver and ballast", src),
        "sprung_mass": P(s["sprung_mass"], "kg", "sprung mass incl. driver and ballast", src),
        "unsprung_mass_front": P(s["unsprung_mass_front"], "kg", "unsprung mass per front corner", src),
        "unsprung_mass_rear": P(s["unsprung_mass_rear"], "kg", "unsprung mass per rear corner", src),
        "roll_inertia": P(s["roll_inertia"], "kg.m2", "sprung-mass roll inertia about the sprung CoG", src),
        "pitch_inertia": P(s["pitch_inertia"], "kg.m2", "sprung-mass pitch inertia about the sprung CoG", src),
        "yaw_inertia": P(s["yaw_inertia"], "kg.m2", "whole-vehicle yaw inertia about the vehicle CoG", src),
        "wheelbase": P(wheelbase, "m", "mean rear minus mean front wheel-centre x at equilibrium", src),
        "track_front": P(w["fr"][1] - w["fl"][1], "m", "front wheel-centre track at equilibrium", src),
        "track_rear": P(w["rr"][1] - w["rl"][1], "m", "rear wheel-centre track at equilibrium", src),
        "cog_x": P(s["cog_x"] - front_x, "m", "vehicle CoG behind the front axle", src),
        "cog_y": P(s["cog_y"], "m", "vehicle CoG lateral offset (right +)", src),
        "cog_height": P(s["cog_z"], "m", "vehicle CoG height above ground", src),
        "ride_height_front": P(s["ride_height_front"], "m", "front ride height at the reference point", src),
        "ride_height_rear": P(s["ride_height_rear"], "m", "rear ride height at the reference point", src),
        "rolling_radius_front": P(
            0.5 * (s["rolling_radius_fl"] + s["rolling_radius_fr"]),
            "m",
            "front effective rolling radius at static load",
            src,
        ),
        "rolling_radius_rear": P(
            0.5 * (s["rolling_radius_rl"] + s["rolling_radius_rr"]),
            "m",
            "rear effective rolling radius at static load",
            src,
        ),
        "loaded_radius_front": P(
            0.5 * (w["fl"][2] + w["fr"][2]), "m", "front loaded radius (wheel-centre height)", src
        ),
        "loaded_radius_rear": P(0.5 * (w["rl"][2] + w["rr"][2]), "m", "rear loaded radius (wheel-centre height)", src),
        "wheel_load_front": P(0.5 * (loads["fl"] + loads["fr"]), "N", "static vertical load per front tyre", src),
        "wheel_load_rear": P(0.5 * (loads["rl"] + loads["rr"]), "N", "static vertical load per rear tyre", src),
        "weight_distribution_front": P(
            (loads["fl"] + loads["fr"]) / total_load, "1", "front share of the static tyre loads", src
        ),
    }


def plot_settling(signals: dict, path) -> Path:
    """Ride heights and tyre loads against time of the static experiment (did it settle?).

    Parameters
    ----------
    signals : dict
        Semantic signal -> time series [SI], with ``time``.
    path : path
        PNG to write.
    """
    from carparam.io.figures import new_figure, save_figure

    t = signals["time"]
    fig = new_figure(figsize=(8, 6))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.plot(t, 1e3 * signals["ride_height_front"], label="front")
    a1.plot(t, 1e3 * signals["ride_height_rear"], label="rear")
    a1.set_ylabel("ride height [mm]")
    a1.legend()
    a1.grid(True, alpha=0.3)
    for c in CORNERS:
        a2.plot(t, signals[f"wheel_load_{c}"], label=c.upper())
    a2.set_ylabel("tyre vertical load [N]")
    a2.set_xlabel("time [s]")
    a2.legend(ncol=4)
    a2.grid(True, alpha=0.3)
    fig.suptitle("static experiment: settling under gravity")
    return save_figure(fig, path)


# ----------------------------------------------------------------------------- stage


class StaticOptions(StageOptions):
    """``[options.static]``."""

    #: largest DOF speed accepted as settled [m/s or rad/s]
    settle_tolerance_m_per_s: float = Field(DEFAULTS["settle_tolerance_m_per_s"], gt=0.0)


class StaticStage(Stage[StaticOptions]):
    """Mass, inertia and geometry from the static-equilibrium FMU."""

    name = "static"
    option_examples = OptionExamples(
        ("settle_tolerance_m_per_s", "small"), ("settle_tolerance_m_per_s", -1.0, "greater than 0")
    )
    description = "static-equilibrium FMU -> masses, inertias, geometry, wheel loads"
    files = ("static_fmu", "static_mapping", "vehicle_xml", "vehicle_mapping", "tyre_front", "tyre_rear")
    experiments = ("static",)
    # FMU parameters whose built-in start values the car keeps on purpose (no warning)
    experiment_specs = (ExperimentSpec("static", optional=("keep_builtin",)),)
    publishes = STATIC_PUBLISHES
    reads_stage_results = True
    #: besides the ``vehicle:`` start values of the static mapping (keyed through it)
    vehicle_values = (
        "front.wheel_spin_inertia",
        "rear.wheel_spin_inertia",
        "chassis.ride_height_front_x",
        "chassis.ride_height_rear_x",
    )
    Options = StaticOptions

    def run(self, inputs: StageInputs, options: StaticOptions) -> StageResult:
        """Simulate the static experiment and derive the parameters from its last sample."""
        import pandas as pd

        from carparam.fmu.experiment import run_fmu_experiment

        car = inputs.car
        run = run_fmu_experiment(inputs, "static", STATIC_SIGNALS, options.model_dump())
        fmu, signals = run.fmu, run.signals
        final = {k: float(v[-1]) for k, v in signals.items()}
        result = compute_static_parameters(
            final, settle_tolerance_m_per_s=options.settle_tolerance_m_per_s, source=f"static experiment ({fmu.name})"
        )
        params = dict(result.parameters)
        for axle in ("front", "rear"):  # per wheel, the lap-time model's rotating inertia
            params[f"wheel_spin_inertia_{axle}"] = ParameterValue(
                float(car.vehicle[f"{axle}.wheel_spin_inertia"]),
                "kg.m2",
                f"spin inertia of one {axle} wheel (tyre, rim, disc, hub) about its axle",
                "vehicle XML",
            )
        # where the ride heights are measured (the aero map's inputs), from the front axle: the
        # lap-time model moves them with the body's heave and pitch between the axles
        front_x = 0.5 * (final["wheel_centre_fl_x"] + final["wheel_centre_fr_x"])
        for axle in ("front", "rear"):
            params[f"ride_height_x_{axle}"] = ParameterValue(
                float(car.vehicle[f"chassis.ride_height_{axle}_x"]) - front_x,
                "m",
                f"{axle} ride-height reference point behind the front axle",
                "vehicle XML, static experiment (front wheel-centre x)",
            )
        if set(params) != set(self.publishes):  # the declared list that other mappings are checked against
            raise StageError(
                f"static stage: published {sorted(set(params) ^ set(self.publishes))} differ from StaticStage.publishes"
            )
        return replace(
            result,
            parameters=params,
            tables={"settling": Table(pd.DataFrame(signals), description="signals vs time")},
            detail=signals,
        )

    def figures(self, result: StageResult, folder: Path) -> list:
        return [plot_settling(result.detail, Path(folder) / "settling.png")]


STAGE = StaticStage()
