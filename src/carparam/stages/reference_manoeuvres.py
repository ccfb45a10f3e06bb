"""Reference manoeuvres: the truth curves the simplified double-track model must reproduce.

Each manoeuvre is a set of start values of a full-vehicle FMU (the reference car's
``refcar/fmus/vehicle``, or a user's own vehicle model with the same semantic inputs, mapped in
the experiment's mapping file ``[inputs]``/``[signals]``), run through :mod:`carparam.fmu` and
post-processed here (docs/vehicle-model.md):

acceleration
    Standstill launch with the clutch (launch control, traction control on the driven wheels),
    full speed demand, upshifts, until the acceleration falls below
    ``top_speed_tolerance_m_per_s2`` (top speed).
braking
    Straight line from ``min(braking_start_speed, top speed)`` with the driveline open, one constant
    line pressure with the car's brake bias. The pressure is the highest that locks no wheel
    (``|slip ratio| <= lock_slip_ratio`` on every wheel down to the end speed): a fan-out over
    ``braking_pressure_steps`` pressures, then bisection between the last clean and the first
    locking pressure.
cornering
    Steady-state cornering by a slow steering-wheel ramp at constant speed (PI speed control with
    an ideal torque at the differential, so that the engine's power does not limit the speed that
    can be held; the driven tyres still carry the drive force). Steer at constant speed rather than
    speed on a constant radius: the only closed loop is the speed, so the lateral response near
    the limit is the car's own and not a path controller's. A point counts as steady when the yaw
    acceleration and the speed error are below their options. The limit is the largest steady
    lateral acceleration, and it must be a maximum (ay falling again, or the car leaving steady
    state after it), not the end of the run.

Errors: a manoeuvre that does not reach its limit within its stop time, or a controller that
cannot hold its target before the limit, raises :class:`~carparam.errors.StageError` naming the
manoeuvre, the speed and what was reached; nothing is published for it. A cornering speed without
a steady limit is the exception: that speed is skipped, published with its reason
(``cornering_skipped_speed`` / ``cornering_skipped_reason``), and the other speeds stand; only a
run in which no speed reaches a steady limit is an error.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import Field, model_validator

from carparam.errors import InputFileError, StageError
from carparam.fmu.mapping import ExperimentMapping
from carparam.results import Curve, ParameterValue, StageResult, Table
from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions
from carparam.units import from_si

__all__ = [
    "ManoeuvreOptions",
    "AccelerationRun",
    "BrakingRun",
    "CorneringPoint",
    "ReferenceManoeuvres",
    "acceleration_case",
    "braking_case",
    "cornering_case",
    "steer_ramp_rate",
    "analyse_acceleration",
    "analyse_braking_run",
    "analyse_cornering",
    "compute_reference_manoeuvres",
    "plot_acceleration",
    "plot_braking",
    "plot_cornering",
    "plot_gg",
    "gg_case",
    "analyse_gg_run",
    "GGPoint",
    "ManoeuvreInputs",
    "manoeuvre_inputs",
    "ReferenceManoeuvresStage",
    "STAGE",
    "SIGNALS",
    "CURVE_AY_STEP_M_S2",
]

G = 9.80665
#: Band around the lateral target that counts as held in a g-g run, as a fraction of the limit [1].
GG_AY_TOLERANCE = 0.03
#: Smallest mean deceleration a braking run is given time for [g]; the pressure sweep starts at the
#: pressure fraction BRAKING_PRESSURE_FIRST of the maximum, which reaches it on the reference car.
BRAKING_DECELERATION_MIN_G = 0.5
BRAKING_PRESSURE_FIRST = 0.2
#: Start of the steering-wheel ramp of the cornering runs [s] (the car settles before it).
RAMP_START_S = 2.0
#: Bin width of the published steer / body-slip vs lateral-acceleration curves [m/s2].
CURVE_AY_STEP_M_S2 = 0.25
#: Output resolution of the published time curves [s].
CURVE_TIME_STEP_S = 0.05
#: Semantic signals every manoeuvre records.
SIGNALS = (
    "vx",
    "vy",
    "speed",
    "ax",
    "ay",
    "yaw_rate",
    "yaw_acceleration",
    "body_slip",
    "distance",
    "steer_fl",
    "steer_fr",
    "steering_wheel_angle",
    "kappa_fl",
    "kappa_fr",
    "kappa_rl",
    "kappa_rr",
    "speed_command_saturated",
    "steer_saturated",
    "gear",
    "brake_pressure",
)
#: Semantic inputs (mapping ``[inputs]``) the manoeuvres set.
INPUTS = (
    "initial_speed",
    "driveline_mode",
    "speed_control",
    "speed_target",
    "speed_control_until",
    "steer_mode",
    "steer_ramp_start",
    "steer_ramp_rate",
    "ay_ramp_rate",
    "ay_target_max",
    "throttle",
    "brake_pressure",
    "brake_bias_front",
    "steering_wheel_angle",
    "rack_ratio",
    "tc_slip_target",
)
_DRIVELINE = {"open": 0.0, "engine": 1.0, "ideal": 2.0}


class ManoeuvreOptions(StageOptions):
    """Settings of the reference manoeuvres (car.toml ``[options.reference_manoeuvres]``), SI.

    Fields are described in ``docs/vehicle-model.md``; ``kinematics_*`` are read when the reference
    vehicle FMU is built (``refcar.vehicle``), not by the manoeuvres.
    """

    rack_ratio_m_per_rad: float = Field(gt=0, description="rack travel per steering-wheel angle [m/rad]")
    acceleration_stop_time_s: float = Field(gt=0, description="stop time of the standing-start run [s]")
    top_speed_tolerance_m_per_s2: float = Field(
        gt=0, description="top speed when the acceleration falls below this [m/s2]"
    )
    braking_start_speed_kmh: float = Field(
        gt=0, description="braking from this speed (or the top speed if lower) [km/h]"
    )
    braking_end_speed_kmh: float = Field(gt=0, description="braking down to this speed [km/h]")
    braking_pressure_max_bar: float = Field(gt=0, description="highest line pressure tried [bar]")
    braking_pressure_steps: int = Field(
        ge=2, description="pressures tried from BRAKING_PRESSURE_FIRST to 100 % of the maximum"
    )
    lock_slip_ratio: float = Field(gt=0, description="a wheel locks when its |slip ratio| exceeds this [1]")
    cornering_speeds_kmh: tuple[float, ...] = Field(min_length=1, description="steady-cornering speeds [km/h]")
    cornering_steer_rate_rad_per_s: float = Field(gt=0, description="steering-wheel ramp rate [rad/s]")
    cornering_stop_time_s: float = Field(gt=0, description="stop time of each cornering run [s]")
    steady_body_slip_rate_max_rad_per_s: float = Field(
        gt=0, description="largest |ay - vx r| / vx of a steady point [rad/s]"
    )
    steady_speed_error_max_m_per_s: float = Field(gt=0, description="largest |v - target| of a steady point [m/s]")
    gg_speeds_kmh: tuple[float, ...] = Field((), description="speeds of the g-g sweep [km/h] (empty: none)")
    gg_lateral_fractions: tuple[float, ...] = Field(
        (), description="lateral targets of the g-g sweep, fractions of the limit [1]"
    )
    gg_ramp_time_s: float = Field(1.0, gt=0, description="brake-pressure ramp time of a g-g run [s]")
    traction_control_slip_target: float = Field(
        0.08,
        gt=0,
        lt=1,
        description="traction control of the engine-driveline runs (standing start, g-g drive): largest "
        "driven-wheel slip ratio [1]",
    )
    kinematics_travel_range_mm: tuple[float, float] | None = Field(
        None, description="wheel-travel range of the FMU's kinematics tables [mm] (build)"
    )
    kinematics_travel_step_mm: float | None = Field(
        None, gt=0, description="wheel-travel step of the kinematics tables [mm] (build)"
    )
    kinematics_rack_step_mm: float | None = Field(
        None, gt=0, description="rack-travel step of the kinematics tables [mm] (build)"
    )

    @model_validator(mode="after")
    def _consistent(self):
        stage = "[options.reference_manoeuvres]"
        if self.braking_end_speed_kmh >= self.braking_start_speed_kmh:
            raise ValueError(
                f"{stage} braking_end_speed_kmh = {self.braking_end_speed_kmh:g} km/h; expected below "
                f"braking_start_speed_kmh = {self.braking_start_speed_kmh:g} km/h"
            )
        if any(v <= 0 for v in self.cornering_speeds_kmh):
            raise ValueError(f"{stage} cornering_speeds_kmh = {list(self.cornering_speeds_kmh)}; expected speeds > 0")
        if any(not 0 <= f < 1 for f in self.gg_lateral_fractions):
            raise ValueError(
                f"{stage} gg_lateral_fractions = {list(self.gg_lateral_fractions)}; expected fractions in [0, 1)"
            )
        if self.gg_speeds_kmh and not self.gg_lateral_fractions:
            raise ValueError(f"{stage} gg_lateral_fractions missing; the g-g sweep (gg_speeds_kmh) needs it")
        lo, hi = min(self.cornering_speeds_kmh), max(self.cornering_speeds_kmh)
        for sp in self.gg_speeds_kmh:
            if not lo <= sp <= hi:
                raise ValueError(
                    f"{stage} gg_speeds_kmh {sp:g} km/h; expected inside the cornering speeds "
                    f"[{lo:g}, {hi:g}] km/h (the g-g targets come from their limits)"
                )
        return self

    @classmethod
    def from_dict(cls, options: dict, path=None) -> ManoeuvreOptions:
        """:meth:`from_table` for ``[options.reference_manoeuvres]``."""
        return cls.from_table(options, stage="reference_manoeuvres", path=path)


# ------------------------------------------------------------------------------------- cases
def _start(mapping: ExperimentMapping, **semantic) -> dict:
    """FMU start values from semantic inputs (SI) through the mapping's ``[inputs]``."""
    table = mapping.extra.get("inputs", {})
    out = {}
    for name, value in semantic.items():
        entry = table.get(name)
        if not isinstance(entry, dict) or "variable" not in entry:
            raise InputFileError(
                f"[inputs] {name} missing; the reference manoeuvres set it "
                f'(expected {{ variable = "...", unit = "..." }})',
                mapping.path,
            )
        out[entry["variable"]] = float(from_si(float(value), entry.get("unit", "1")))
    return out


def mapping_parameters(mapping: ExperimentMapping, vehicle) -> dict[str, float]:
    """FMU start values of the mapping's ``[parameters]``: the car's own values, set on every run.

    ``vehicle:`` sources (SI, converted to the entry's unit) and constants, as a user's FMU takes
    them (:meth:`carparam.fmu.mapping.ExperimentMapping.start_values`); the reference FMU bakes in
    only what it derives from several values (docs/vehicle-model.md). Empty without ``[parameters]``.
    """
    from carparam.io.sources import make_resolver

    return mapping.start_values(make_resolver(vehicle, mapping_path=mapping.path))


def acceleration_case(mapping: ExperimentMapping, options: ManoeuvreOptions):
    """Standing start at full speed demand (launch and traction control, engine driveline)."""
    from carparam.fmu.batch import BatchCase

    sv = _start(
        mapping,
        initial_speed=0.0,
        driveline_mode=_DRIVELINE["engine"],
        speed_control=1.0,
        speed_target=200.0,
        steer_mode=0.0,
        steering_wheel_angle=0.0,
        rack_ratio=options.rack_ratio_m_per_rad,
        tc_slip_target=options.traction_control_slip_target,
    )
    return BatchCase(start_values=sv, stop_time=options.acceleration_stop_time_s)


def braking_case(
    mapping: ExperimentMapping,
    options: ManoeuvreOptions,
    start_speed_m_s: float,
    pressure_pa: float,
    brake_bias_front: float,
):
    """Straight-line braking at one constant line pressure from ``start_speed_m_s`` (driveline open)."""
    from carparam.fmu.batch import BatchCase

    end = options.braking_end_speed_kmh / 3.6
    stop = (start_speed_m_s - end) / (BRAKING_DECELERATION_MIN_G * G) + 1.0
    sv = _start(
        mapping,
        initial_speed=start_speed_m_s,
        driveline_mode=_DRIVELINE["open"],
        speed_control=0.0,
        throttle=0.0,
        brake_pressure=pressure_pa,
        brake_bias_front=brake_bias_front,
        steer_mode=0.0,
        steering_wheel_angle=0.0,
        rack_ratio=options.rack_ratio_m_per_rad,
    )
    return BatchCase(start_values=sv, stop_time=stop)


def steer_ramp_rate(options: ManoeuvreOptions, speed_m_s: float) -> float:
    """Steering-wheel ramp rate of the cornering run at ``speed_m_s`` [rad/s]."""
    return options.cornering_steer_rate_rad_per_s


def cornering_case(mapping: ExperimentMapping, options: ManoeuvreOptions, speed_m_s: float):
    """Steering-wheel ramp at constant speed (ideal driveline torque, PI speed control)."""
    from carparam.fmu.batch import BatchCase

    sv = _start(
        mapping,
        initial_speed=speed_m_s,
        driveline_mode=_DRIVELINE["ideal"],
        speed_control=1.0,
        speed_target=speed_m_s,
        steer_mode=1.0,
        steer_ramp_start=RAMP_START_S,
        steer_ramp_rate=steer_ramp_rate(options, speed_m_s),
        rack_ratio=options.rack_ratio_m_per_rad,
    )
    return BatchCase(start_values=sv, stop_time=options.cornering_stop_time_s)


#: Start of the lateral-acceleration ramp, its duration and the start of the longitudinal ramp of a
#: g-g run [s]: the car settles, reaches its lateral target, holds it, then brakes or drives.
GG_AY_RAMP = (1.0, 3.0, 8.0)


def gg_case(
    mapping: ExperimentMapping,
    options: ManoeuvreOptions,
    speed_m_s: float,
    ay_target_m_s2: float,
    direction: str,
    brake_bias_front: float,
):
    """One g-g run: hold ``ay_target`` at ``speed`` (PI ay control), then ramp brake or throttle.

    Braking runs use the ideal driveline at zero command (no engine braking), driving runs the engine
    (its power limit belongs to the traction side of the g-g diagram).
    """
    from carparam.fmu.batch import BatchCase

    t0, ramp, t1 = GG_AY_RAMP
    tr = options.gg_ramp_time_s
    names = mapping.extra.get("inputs", {})
    for n in ("throttle", "brake_pressure"):
        if n not in names:
            raise InputFileError(f"[inputs] {n} missing; the g-g sweep drives it as a time series", mapping.path)
    inputs = np.zeros(
        4, dtype=[("time", float), (names["throttle"]["variable"], float), (names["brake_pressure"]["variable"], float)]
    )
    inputs["time"] = [0.0, t1, t1 + tr, t1 + tr + 10.0]
    if direction == "brake":
        col, top, unit = (
            names["brake_pressure"]["variable"],
            options.braking_pressure_max_bar * 1e5,
            names["brake_pressure"].get("unit", "1"),
        )
    elif direction == "drive":
        col, top, unit = names["throttle"]["variable"], 1.0, names["throttle"].get("unit", "1")
    else:
        raise ValueError(f"direction {direction!r}; expected 'brake' or 'drive'")
    if direction == "drive":  # full throttle at once: traction control takes care of the grip
        inputs["time"] = [0.0, t1, t1 + 0.05, t1 + tr + 10.0]
    inputs[col] = [0.0, 0.0, from_si(top, unit), from_si(top, unit)]
    sv = _start(
        mapping,
        initial_speed=speed_m_s,
        driveline_mode=_DRIVELINE["ideal" if direction == "brake" else "engine"],
        speed_control=1.0,
        speed_target=speed_m_s,
        speed_control_until=t1,
        steer_mode=2.0,
        steer_ramp_start=t0,
        ay_ramp_rate=ay_target_m_s2 / ramp,
        ay_target_max=ay_target_m_s2,
        brake_bias_front=brake_bias_front,
        rack_ratio=options.rack_ratio_m_per_rad,
        tc_slip_target=options.traction_control_slip_target,
    )
    return BatchCase(start_values=sv, inputs=inputs, stop_time=t1 + tr + 0.5)


@dataclass(frozen=True)
class GGPoint:
    """One g-g point: the largest longitudinal acceleration while the lateral target is held.

    Attributes
    ----------
    target_speed_m_s, speed_m_s : float
        Speed of the run and at the point [m/s].
    ax_m_s2, ay_m_s2 : float
        Tangential (negative: braking) and path-normal acceleration at the point [m/s2].
    """

    target_speed_m_s: float
    speed_m_s: float
    ax_m_s2: float
    ay_m_s2: float


def analyse_gg_run(
    sig: dict,
    options: ManoeuvreOptions,
    speed_m_s: float,
    ay_target_m_s2: float,
    direction: str,
    ay_tolerance_m_s2: float,
) -> GGPoint:
    """The g-g point of one run: the most negative (brake) or most positive (drive) tangential
    acceleration after the longitudinal ramp starts while
    ``|a_n - target| <= ay_tolerance`` and no wheel exceeds ``lock_slip_ratio``.

    Raises
    ------
    StageError
        The lateral target was not held when the longitudinal ramp started.
    """
    t = sig["time"]
    v = np.maximum(sig["speed"], 1e-6)
    a_n = (sig["ay"] * sig["vx"] - sig["ax"] * sig["vy"]) / v
    a_t = (sig["ax"] * sig["vx"] + sig["ay"] * sig["vy"]) / v
    slip = np.max(np.abs(np.stack([sig[f"kappa_{w}"] for w in ("fl", "fr", "rl", "rr")])), axis=0)
    after = t >= GG_AY_RAMP[2]
    held = np.abs(a_n - ay_target_m_s2) <= ay_tolerance_m_s2
    k0 = int(np.argmax(after))
    if not held[k0]:
        raise StageError(
            f"g-g at {speed_m_s * 3.6:.0f} km/h: the lateral-acceleration controller did not hold "
            f"{ay_target_m_s2:.2f} m/s2 (reached {a_n[k0]:.2f} m/s2 at t = {t[k0]:.2f} s); expected it "
            f"within {ay_tolerance_m_s2:.2f} m/s2 before the {direction} ramp"
        )
    ok = after & held & (slip <= options.lock_slip_ratio)
    bad = np.nonzero(after & ~ok)[0]
    last = bad[0] if bad.size else t.size
    seg = np.arange(k0, last)
    k = seg[np.argmin(a_t[seg])] if direction == "brake" else seg[np.argmax(a_t[seg])]
    return GGPoint(float(speed_m_s), float(v[k]), float(a_t[k]), float(a_n[k]))


# ------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class AccelerationRun:
    """Standing start to top speed: time [s], speed [m/s], distance [m]; top speed [m/s]."""

    time_s: np.ndarray
    speed_m_s: np.ndarray
    distance_m: np.ndarray
    top_speed_m_s: float
    time_to_100kmh_s: float


@dataclass(frozen=True)
class BrakingRun:
    """Braking from the start to the end speed at ``pressure_pa``; distance 0 at brake onset."""

    time_s: np.ndarray
    speed_m_s: np.ndarray
    distance_m: np.ndarray
    pressure_pa: float
    start_speed_m_s: float
    end_speed_m_s: float
    locked: bool
    largest_slip: float


@dataclass(frozen=True)
class CorneringPoint:
    """Steady-state cornering at one speed.

    Attributes
    ----------
    speed_m_s : float
        Target speed [m/s].
    ay_max_m_s2 : float
        Largest steady lateral acceleration [m/s2], normal to the path: ``(ay vx - ax vy) / v``
        (body-y ay is about this times cos(body slip)).
    ay_m_s2, steer_rad, steering_wheel_rad, body_slip_rad : numpy.ndarray
        Steady curve binned on ay (``CURVE_AY_STEP_M_S2``): lateral acceleration [m/s2], mean front
        road-wheel steer [rad], steering-wheel angle [rad], body slip at the CoG [rad].
    understeer_gradient_rad_per_m_s2 : float
        ``d(steer)/d(ay) - L / v^2`` over the linear range (ay up to half the limit) [rad/(m/s2)].
    limit : str
        How the limit showed: ``"maximum"`` (ay fell again) or ``"unsteady"`` (the car left steady
        state after the maximum).
    """

    speed_m_s: float
    ay_max_m_s2: float
    ay_m_s2: np.ndarray
    steer_rad: np.ndarray
    steering_wheel_rad: np.ndarray
    body_slip_rad: np.ndarray
    understeer_gradient_rad_per_m_s2: float
    limit: str


@dataclass(frozen=True)
class ReferenceManoeuvres:
    """Everything the reference-manoeuvres stage computed (before publication)."""

    acceleration: AccelerationRun
    braking: BrakingRun
    braking_pressures_tried_pa: tuple
    cornering: tuple
    wall_time_s: dict = field(default_factory=dict)
    gg: tuple = ()
    #: ``(speed [m/s], reason)`` of each cornering speed that reached no steady limit
    cornering_skipped: tuple = ()


# ------------------------------------------------------------------------------ analysis
def _resample(t, *ys, step=CURVE_TIME_STEP_S):
    grid = np.arange(t[0], t[-1] + 0.5 * step, step)
    grid = grid[grid <= t[-1]]
    if grid[-1] < t[-1]:
        grid = np.append(grid, t[-1])
    return (grid,) + tuple(np.interp(grid, t, y) for y in ys)


def analyse_acceleration(sig: dict, options: ManoeuvreOptions) -> AccelerationRun:
    """Trim a standing-start run at top speed.

    Raises
    ------
    StageError
        Top speed not reached within the stop time (names the speed and acceleration reached).
    """
    t, v, x, a = sig["time"], sig["speed"], sig["distance"], sig["ax"]
    # acceleration averaged over 0.5 s so that shift gaps do not read as top speed
    n = max(1, int(round(0.5 / max(np.median(np.diff(t)), 1e-9))))
    a_avg = np.convolve(a, np.ones(n) / n, mode="same")
    after = np.nonzero(
        (a_avg < options.top_speed_tolerance_m_per_s2) & (t > 2.0) & (t < t[-1] - 0.5 * n * (t[1] - t[0]))
    )[0]
    if after.size == 0:
        raise StageError(
            f"acceleration: top speed not reached within the stop time {options.acceleration_stop_time_s:g} s "
            f"(speed {v[-1]:.2f} m/s = {v[-1] * 3.6:.1f} km/h, acceleration {a_avg[-n]:.3f} m/s2 at the end); "
            f"expected the acceleration to fall below {options.top_speed_tolerance_m_per_s2:g} m/s2 "
            "(raise acceleration_stop_time_s)"
        )
    k = after[0]
    tt, vv, xx = _resample(t[: k + 1], v[: k + 1], x[: k + 1])
    t100 = float(np.interp(100 / 3.6, v[: k + 1], t[: k + 1])) if v[k] > 100 / 3.6 else float("nan")
    return AccelerationRun(tt - tt[0], vv, xx - xx[0], float(v[k]), t100)


def analyse_braking_run(sig: dict, options: ManoeuvreOptions, pressure_pa: float) -> BrakingRun:
    """Cut a braking run at the end speed and check for locked wheels.

    Raises
    ------
    StageError
        The end speed was not reached within the stop time.
    """
    t, v, x = sig["time"], sig["speed"], sig["distance"]
    end = options.braking_end_speed_kmh / 3.6
    below = np.nonzero(v <= end)[0]
    if below.size == 0:
        raise StageError(
            f"braking at {pressure_pa / 1e5:.1f} bar: end speed {end:.2f} m/s not reached within "
            f"{t[-1]:.2f} s (speed {v[-1]:.2f} m/s at the end); expected a stop time long enough"
        )
    k = below[0]
    slip = max(float(np.max(np.abs(sig[f"kappa_{w}"][: k + 1]))) for w in ("fl", "fr", "rl", "rr"))
    tt, vv, xx = _resample(t[: k + 1], v[: k + 1], x[: k + 1])
    return BrakingRun(
        tt - tt[0], vv, xx - xx[0], float(pressure_pa), float(v[0]), float(v[k]), slip > options.lock_slip_ratio, slip
    )


def analyse_cornering(sig: dict, options: ManoeuvreOptions, speed_m_s: float, wheelbase_m: float) -> CorneringPoint:
    """Steady points, limit and understeer gradient of one steer-ramp run.

    Raises
    ------
    StageError
        The limit was not reached within the stop time, the speed controller could not hold the
        target before the limit, or the steering reached its stop before the limit.
    """
    kmh = speed_m_s * 3.6
    t = sig["time"]
    ramp = t >= RAMP_START_S
    mismatch = np.abs(sig["ay"] - sig["vx"] * sig["yaw_rate"]) / np.maximum(np.abs(sig["vx"]), 1.0)
    steady = (mismatch <= options.steady_body_slip_rate_max_rad_per_s) & (
        np.abs(sig["speed"] - speed_m_s) <= options.steady_speed_error_max_m_per_s
    )
    idx = np.nonzero(ramp)[0]
    first_bad = idx[~steady[idx]]
    end = first_bad[0] if first_bad.size else idx[-1] + 1
    seg = np.arange(idx[0], end)
    if (
        first_bad.size
        and seg.size < 10
        and abs(sig["speed"][first_bad[0]] - speed_m_s) > options.steady_speed_error_max_m_per_s
    ):
        j = first_bad[0]
        raise StageError(
            f"cornering at {kmh:.0f} km/h: the speed controller could not hold {speed_m_s:.2f} m/s "
            f"(speed {sig['speed'][j]:.2f} m/s at t = {t[j]:.2f} s, command saturated: "
            f"{bool(sig['speed_command_saturated'][j] > 0.5)}) before the lateral limit; expected the speed held "
            f"within {options.steady_speed_error_max_m_per_s:g} m/s"
        )
    if seg.size < 10:
        raise StageError(
            f"cornering at {kmh:.0f} km/h: not steady at the start of the steer ramp "
            f"(speed {sig['speed'][idx[0]]:.2f} m/s, body-slip rate {mismatch[idx[0]]:.3g} rad/s); expected a settled car"
        )
    # lateral acceleration normal to the path (the tyres' resultant has a body-x part with body slip)
    a_n = (sig["ay"] * sig["vx"] - sig["ax"] * sig["vy"]) / np.maximum(sig["speed"], 1e-6)
    ay = np.abs(a_n[seg])
    k = int(np.argmax(ay))
    ay_max = float(ay[k])
    if first_bad.size:
        j = first_bad[0]
        if abs(sig["speed"][j] - speed_m_s) > options.steady_speed_error_max_m_per_s and k >= seg.size - 5:
            raise StageError(
                f"cornering at {kmh:.0f} km/h: the speed controller could not hold {speed_m_s:.2f} m/s "
                f"(speed {sig['speed'][j]:.2f} m/s at t = {t[j]:.2f} s, command saturated: "
                f"{bool(sig['speed_command_saturated'][j] > 0.5)}) at ay = {abs(a_n[j]):.2f} m/s2 before the "
                "lateral limit; expected the speed held "
                f"within {options.steady_speed_error_max_m_per_s:g} m/s"
            )
        if k >= seg.size - 5 and not (ay_max - ay[-1] > 0.002 * ay_max):
            raise StageError(
                f"cornering at {kmh:.0f} km/h: the car left steady state (body-slip rate {mismatch[j]:.3g} rad/s, "
                f"speed {sig['speed'][j]:.2f} m/s) at ay = {abs(sig['ay'][j]):.2f} m/s2 while the lateral "
                "acceleration was still rising; expected a maximum first (a slower steer ramp: "
                "cornering_steer_rate_rad_per_s)"
            )
        limit = "unsteady"
    else:
        if not (k < seg.size - 5 and ay_max - ay[-1] > 0.002 * ay_max):
            sw = float(np.abs(sig["steering_wheel_angle"][seg[-1]]))
            what = (
                "the steering reached its stop"
                if sig["steer_saturated"][seg[-1]] > 0.5
                else f"the stop time {t[-1]:.1f} s came"
            )
            raise StageError(
                f"cornering at {kmh:.0f} km/h: lateral acceleration still rising when {what} (reached "
                f"{ay_max:.2f} m/s2 at steering-wheel angle {sw:.3f} rad); expected a maximum "
                "(raise cornering_stop_time_s or cornering_steer_rate_rad_per_s)"
            )
        limit = "maximum"
    upto = seg[: k + 1]
    ay_c = np.abs(a_n[upto])
    side = np.sign(a_n[upto])
    steer = 0.5 * (sig["steer_fl"][upto] + sig["steer_fr"][upto]) * side
    sw = sig["steering_wheel_angle"][upto] * side
    beta = sig["body_slip"][upto] * side
    bins = np.arange(0.0, ay_max + CURVE_AY_STEP_M_S2, CURVE_AY_STEP_M_S2)
    which = np.digitize(ay_c, bins)
    cols: list[list[float]] = [[], [], [], []]
    for b in np.unique(which):
        sel = which == b
        for col, arr in zip(cols, (ay_c, steer, sw, beta)):
            col.append(float(np.mean(arr[sel])))
    lin = (ay_c > 0.05 * ay_max) & (ay_c < 0.5 * ay_max)
    if np.count_nonzero(lin) < 5:
        raise StageError(
            f"cornering at {kmh:.0f} km/h: fewer than 5 steady points below half the limit; "
            "expected a slower steer ramp (cornering_steer_rate_rad_per_s)"
        )
    slope = float(np.polyfit(ay_c[lin], steer[lin], 1)[0])
    ay_bins, steer_bins, sw_bins, beta_bins = (np.array(c) for c in cols)
    return CorneringPoint(
        float(speed_m_s), ay_max, ay_bins, steer_bins, sw_bins, beta_bins, slope - wheelbase_m / speed_m_s**2, limit
    )


# ------------------------------------------------------------------------------ stage
def compute_reference_manoeuvres(
    fmu_path,
    mapping: ExperimentMapping,
    options: ManoeuvreOptions,
    *,
    brake_bias_front: float,
    wheelbase_m: float,
    parameters: dict | None = None,
    n_jobs: int = 1,
    chunk_cache=None,
    progress=None,
) -> tuple[StageResult, ReferenceManoeuvres]:
    """Run the reference manoeuvres on a vehicle FMU and publish the truth curves.

    Parameters
    ----------
    fmu_path : path
        The vehicle-dynamics FMU.
    mapping : ExperimentMapping
        Its mapping (``[signals]`` :data:`SIGNALS`, ``[inputs]`` :data:`INPUTS`).
    options : ManoeuvreOptions
        Manoeuvre settings.
    brake_bias_front : float
        The car's brake bias (front share, 0..1), as the braking stage uses it [1].
    wheelbase_m : float
        Wheelbase for the Ackermann part of the understeer gradient [m].
    parameters : dict, optional
        FMU start values set on every run (the car's own values, :func:`mapping_parameters`).
    n_jobs : int
        Worker processes of the fan-outs.
    chunk_cache : path, optional
        Passed to :func:`carparam.fmu.batch.run_batch` (finished runs survive a crash).
    progress : callable, optional
        ``progress(done, total)`` of the fan-outs.

    Returns
    -------
    StageResult, ReferenceManoeuvres
        The published parameters (keys in docs/vehicle-model.md) and the full result for plots.

    Raises
    ------
    StageError
        A manoeuvre did not reach its limit or a controller could not hold its target.
    """
    import time as _time
    from dataclasses import replace

    from carparam.fmu.batch import run_batch as _run_batch

    def run_batch(fmu, cases, **kw):
        cases = [replace(c, start_values={**(parameters or {}), **(c.start_values or {})}) for c in cases]
        return _run_batch(fmu, cases, **kw)

    if not 0.0 < brake_bias_front < 1.0:
        raise InputFileError(f"brake_bias_front = {brake_bias_front!r}; expected 0 < BB < 1 (front share)")
    out = mapping.output_variables(SIGNALS)
    step = mapping.step_size or 0.01
    kw = dict(output=out, n_jobs=n_jobs, step_size=step, chunk_size=1, chunk_cache=chunk_cache, progress=progress)
    kw.update(mapping.run_limits())
    wall = {}
    t0 = _time.perf_counter()
    speeds = [s / 3.6 for s in options.cornering_speeds_kmh]
    cases = [acceleration_case(mapping, options)] + [cornering_case(mapping, options, s) for s in speeds]
    results = run_batch(fmu_path, cases, **kw)
    wall["acceleration_and_cornering_s"] = _time.perf_counter() - t0
    sem = [mapping.to_semantic(r, SIGNALS) for r in results]
    acc = analyse_acceleration(sem[0], options)
    corners, skipped = _analyse_cornering_runs(sem[1:], options, speeds, wheelbase_m)

    t0 = _time.perf_counter()
    v0 = min(options.braking_start_speed_kmh / 3.6, acc.top_speed_m_s)
    pmax = options.braking_pressure_max_bar * 1e5
    pressures = list(np.linspace(BRAKING_PRESSURE_FIRST * pmax, pmax, options.braking_pressure_steps))
    runs = run_batch(fmu_path, [braking_case(mapping, options, v0, p, brake_bias_front) for p in pressures], **kw)
    brakes = [analyse_braking_run(mapping.to_semantic(r, SIGNALS), options, p) for r, p in zip(runs, pressures)]
    tried = list(pressures)
    if brakes[0].locked:
        raise StageError(
            f"braking: a wheel locks already at the lowest pressure tried, {pressures[0] / 1e5:.1f} bar "
            f"(largest |slip ratio| {brakes[0].largest_slip:.3f} > lock_slip_ratio "
            f"{options.lock_slip_ratio:g}); expected a clean stop at {BRAKING_PRESSURE_FIRST:.0%} of braking_pressure_max_bar"
        )
    clean = max(i for i, b in enumerate(brakes) if not b.locked and all(not x.locked for x in brakes[: i + 1]))
    best = brakes[clean]
    if clean + 1 < len(brakes):
        lo, hi = pressures[clean], pressures[clean + 1]
        for _ in range(4):
            mid = 0.5 * (lo + hi)
            r = run_batch(fmu_path, [braking_case(mapping, options, v0, mid, brake_bias_front)], **{**kw, "n_jobs": 1})[
                0
            ]
            b = analyse_braking_run(mapping.to_semantic(r, SIGNALS), options, mid)
            tried.append(mid)
            if b.locked:
                hi = mid
            else:
                lo, best = mid, b
    wall["braking_s"] = _time.perf_counter() - t0
    gg: tuple[GGPoint, ...] = ()
    if options.gg_speeds_kmh:
        t0 = _time.perf_counter()
        limits = np.array([c.ay_max_m_s2 for c in corners])
        steady_speeds = [c.speed_m_s for c in corners]
        specs, gg_cases = [], []
        for sp in options.gg_speeds_kmh:
            v = sp / 3.6
            lim = float(np.interp(v, steady_speeds, limits))
            for f in options.gg_lateral_fractions:
                for direction in ("brake", "drive"):
                    specs.append((v, f * lim, direction, GG_AY_TOLERANCE * lim))
                    gg_cases.append(gg_case(mapping, options, v, f * lim, direction, brake_bias_front))
        runs = run_batch(fmu_path, gg_cases, **kw)
        gg = tuple(analyse_gg_run(mapping.to_semantic(r, SIGNALS), options, *spec) for r, spec in zip(runs, specs))
        wall["gg_s"] = _time.perf_counter() - t0
    full = ReferenceManoeuvres(acc, best, tuple(tried), corners, wall, gg, skipped)
    return _publish(full, options), full


def _analyse_cornering_runs(sigs, options: ManoeuvreOptions, speeds, wheelbase_m: float) -> tuple[tuple, tuple]:
    """The steady cornering points, and ``(speed [m/s], reason)`` of each run that gave none.

    A run that does not reach a steady limit (the speed not held, the lateral acceleration still
    rising at the stop time or the steering stop, the car unsteady before a maximum) skips that
    speed only, with :func:`analyse_cornering`'s message as the reason.

    Raises
    ------
    StageError
        No run reached a steady limit (nothing to compare with); every run's reason.
    """
    corners, skipped = [], []
    for sig, v in zip(sigs, speeds):
        try:
            corners.append(analyse_cornering(sig, options, v, wheelbase_m))
        except StageError as exc:
            skipped.append((float(v), str(exc)))
    if not corners:
        raise StageError(
            "cornering: no speed reached a steady limit; expected at least one: " + "; ".join(r for _, r in skipped)
        )
    return tuple(corners), tuple(skipped)


@dataclass(frozen=True)
class ManoeuvreInputs:
    """What :func:`compute_reference_manoeuvres` needs from a car folder (see :func:`manoeuvre_inputs`)."""

    fmu_path: str
    mapping: ExperimentMapping
    options: ManoeuvreOptions
    brake_bias_front: float
    wheelbase_m: float
    #: FMU start values of every run: the car's own values through the mapping (:func:`mapping_parameters`)
    parameters: dict = field(default_factory=dict)


def manoeuvre_inputs(car) -> ManoeuvreInputs:
    """The vehicle experiment, its mapping, the options and the car figures the stage uses.

    Parameters
    ----------
    car : carparam.io.car.CarConfig
        The car (``[experiments.vehicle_dynamics]``, ``[options.reference_manoeuvres]``,
        ``[options.braking] brake_bias_front`` and the XML's axle positions).

    Raises
    ------
    InputFileError
        No ``[experiments.vehicle_dynamics]``, a bad option, or no brake bias.
    """
    from carparam.fmu.mapping import read_experiment_mapping

    path = getattr(car, "folder", None)
    exp = car.experiments.get("vehicle_dynamics")
    if not exp or "fmu" not in exp or "mapping" not in exp:
        raise InputFileError(
            "[experiments.vehicle_dynamics] missing or without fmu/mapping; the reference manoeuvres need "
            "a vehicle-dynamics FMU (docs/vehicle-model.md)",
            path,
        )
    options = ManoeuvreOptions.from_dict(car.stage_options("reference_manoeuvres"), path)
    bias = car.stage_options("braking").get("brake_bias_front")
    if not isinstance(bias, (int, float)):
        raise InputFileError(
            f"[options.braking] brake_bias_front = {bias!r}; expected the front share 0 < BB < 1 "
            "(the reference braking run uses the car's bias)",
            path,
        )
    v = car.read_vehicle()
    mapping = read_experiment_mapping(exp["mapping"])
    return ManoeuvreInputs(
        str(exp["fmu"]),
        mapping,
        options,
        float(bias),
        float(v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]),
        mapping_parameters(mapping, v),
    )


def _publish(res: ReferenceManoeuvres, options: ManoeuvreOptions) -> StageResult:
    import pandas as pd

    P = ParameterValue
    a, b = res.acceleration, res.braking
    src = "vehicle-dynamics FMU"

    def C(x_name, x, x_unit, y, unit, what, x_what):
        return Curve(x_name, [float(v) for v in x], x_unit, [float(v) for v in y], unit, what, src, x_what)

    params = {
        "braking_start_speed": P(b.start_speed_m_s, "m/s", "braking: start speed", src),
        "braking_end_speed": P(b.end_speed_m_s, "m/s", "braking: end speed", src),
        "braking_pressure": P(
            b.pressure_pa,
            "Pa",
            "braking: highest line pressure that locks no wheel",
            src,
            {"largest_slip_ratio": b.largest_slip, "lock_slip_ratio": options.lock_slip_ratio},
        ),
        "top_speed": P(a.top_speed_m_s, "m/s", "standing start: top speed", src),
        "acceleration_tc_slip_target": P(
            options.traction_control_slip_target,
            "1",
            "standing start: the traction control's largest driven-wheel slip ratio",
            src,
        ),
        "cornering_limit": P(
            [c.limit for c in res.cornering],
            "",
            "steady cornering: how the limit showed per speed (maximum or unsteady)",
            src,
        ),
    }
    if res.cornering_skipped:
        params["cornering_skipped_speed"] = P(
            [v for v, _ in res.cornering_skipped], "m/s", "steady cornering: speeds that reached no steady limit", src
        )
        params["cornering_skipped_reason"] = P(
            [r for _, r in res.cornering_skipped], "", "steady cornering: why each of those speeds has no limit", src
        )
    if res.gg:
        params["gg_target_speed"] = P([g.target_speed_m_s for g in res.gg], "m/s", "g-g sweep: speed of the run", src)
        params["gg_speed"] = P([g.speed_m_s for g in res.gg], "m/s", "g-g sweep: speed at the point", src)
        params["gg_ax"] = P(
            [g.ax_m_s2 for g in res.gg],
            "m/s2",
            "g-g sweep: tangential acceleration (negative: braking) at the point",
            src,
        )
        params["gg_ay"] = P(
            [g.ay_m_s2 for g in res.gg], "m/s2", "g-g sweep: path-normal acceleration at the point", src
        )
    ta, tb = "standing start: time", "braking: time from brake onset"
    speeds = [c.speed_m_s for c in res.cornering]
    curves = {
        "acceleration_speed": C("acceleration_time", a.time_s, "s", a.speed_m_s, "m/s", "standing start: speed", ta),
        "acceleration_distance": C(
            "acceleration_time", a.time_s, "s", a.distance_m, "m", "standing start: distance", ta
        ),
        "braking_speed": C("braking_time", b.time_s, "s", b.speed_m_s, "m/s", "braking: speed", tb),
        "braking_distance": C(
            "braking_time", b.time_s, "s", b.distance_m, "m", "braking: distance from brake onset", tb
        ),
        "cornering_ay_max": C(
            "cornering_speed",
            speeds,
            "m/s",
            [c.ay_max_m_s2 for c in res.cornering],
            "m/s2",
            "steady cornering: largest steady path-normal acceleration",
            "steady cornering: speed",
        ),
        "cornering_understeer_gradient": C(
            "cornering_speed",
            speeds,
            "m/s",
            [c.understeer_gradient_rad_per_m_s2 for c in res.cornering],
            "rad/(m/s2)",
            "steady cornering: d(steer)/d(ay) - L/v^2 over ay <= ay_max/2",
            "steady cornering: speed",
        ),
    }
    rows = [
        (c.speed_m_s, ay, st, sw, be)
        for c in res.cornering
        for ay, st, sw, be in zip(c.ay_m_s2, c.steer_rad, c.steering_wheel_rad, c.body_slip_rad)
    ]
    frame = pd.DataFrame(rows, columns=["speed", "ay", "steer", "steering_wheel_angle", "body_slip"])
    tables = {
        "cornering_curves": Table(
            frame,
            {"speed": "m/s", "ay": "m/s2", "steer": "rad", "steering_wheel_angle": "rad", "body_slip": "rad"},
            "steady cornering per speed: mean front road-wheel steer, steering-wheel "
            f"angle and body slip vs path-normal acceleration (bins of {CURVE_AY_STEP_M_S2} m/s2)",
        )
    }
    metrics = {
        "time_to_100kmh_s": a.time_to_100kmh_s,
        "braking_pressures_tried_pa": list(res.braking_pressures_tried_pa),
        **res.wall_time_s,
    }
    return StageResult("reference_manoeuvres", params, curves, tables=tables, metrics=metrics, detail=res)


# ------------------------------------------------------------------------------ plots
def _fig(n=1):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(1, n, figsize=(5.0 * n, 3.8), constrained_layout=True)


def plot_acceleration(res: ReferenceManoeuvres):
    """Speed and distance vs time of the standing start (matplotlib Figure)."""
    fig, (ax1, ax2) = _fig(2)
    a = res.acceleration
    ax1.plot(a.time_s, a.speed_m_s * 3.6)
    ax1.set(
        xlabel="time [s]", ylabel="speed [km/h]", title=f"standing start, top speed {a.top_speed_m_s * 3.6:.1f} km/h"
    )
    ax2.plot(a.time_s, a.distance_m)
    ax2.set(xlabel="time [s]", ylabel="distance [m]")
    return fig


def plot_braking(res: ReferenceManoeuvres):
    """Speed and distance vs time of the braking run (matplotlib Figure)."""
    fig, (ax1, ax2) = _fig(2)
    b = res.braking
    ax1.plot(b.time_s, b.speed_m_s * 3.6)
    ax1.set(xlabel="time [s]", ylabel="speed [km/h]", title=f"braking at {b.pressure_pa / 1e5:.1f} bar")
    ax2.plot(b.distance_m, b.speed_m_s * 3.6)
    ax2.set(xlabel="distance from brake onset [m]", ylabel="speed [km/h]")
    return fig


def plot_cornering(res: ReferenceManoeuvres):
    """Limit lateral acceleration vs speed; steer and body slip vs ay per speed (Figure)."""
    fig, (ax1, ax2, ax3) = _fig(3)
    cs = res.cornering
    ax1.plot([c.speed_m_s * 3.6 for c in cs], [c.ay_max_m_s2 / G for c in cs], "o-")
    ax1.set(xlabel="speed [km/h]", ylabel="max steady ay [g]", title="steady-state cornering limit")
    for c in cs:
        ax2.plot(c.ay_m_s2 / G, np.degrees(c.steer_rad), label=f"{c.speed_m_s * 3.6:.0f}")
        ax3.plot(c.ay_m_s2 / G, np.degrees(c.body_slip_rad))
    ax2.set(xlabel="ay [g]", ylabel="mean front steer [deg]")
    ax2.legend(title="km/h", fontsize=6)
    ax3.set(xlabel="ay [g]", ylabel="body slip [deg]")
    return fig


def plot_gg(res: ReferenceManoeuvres):
    """g-g points per speed (matplotlib Figure)."""
    fig, ax = _fig(1)
    for sp in sorted({g.target_speed_m_s for g in res.gg}):
        pts = sorted((g for g in res.gg if g.target_speed_m_s == sp), key=lambda g: (g.ax_m_s2 > 0, g.ay_m_s2))
        ax.plot([g.ay_m_s2 / G for g in pts], [g.ax_m_s2 / G for g in pts], "o-", label=f"{sp * 3.6:.0f} km/h")
    ax.set(xlabel="lateral (path-normal) [g]", ylabel="longitudinal [g]", title="g-g")
    ax.legend(fontsize=7)
    return fig


# ------------------------------------------------------------------------------ the stage
class ReferenceManoeuvresStage(Stage[ManoeuvreOptions]):
    """The reference car driven through the reference manoeuvres (the truth of the consistency check)."""

    name = "reference_manoeuvres"
    option_examples = OptionExamples(("braking_pressure_steps", "many"), ("lock_slip_ratio", 0.0, "greater than 0"))
    check = True  # the truth of the consistency check, not a workbook parameter
    description = "vehicle-dynamics FMU -> standing start, braking, steady cornering, g-g (truth curves)"
    files = ("vehicle_dynamics_fmu", "vehicle_dynamics_mapping", "vehicle_xml", "vehicle_mapping")
    experiments = ("vehicle_dynamics",)
    vehicle_values = ("front.wheel_centre_x", "rear.wheel_centre_x")  # the wheelbase
    Options = ManoeuvreOptions

    @staticmethod
    def brake_bias(car) -> float:
        """The car's brake bias, ``[options.braking] brake_bias_front`` (checked as the braking stage checks it).

        Read from the options, not from the braking stage's result: the manoeuvres need only the
        bias, so an edit of the brake hardware in the XML (which changes braking's torques) does
        not rerun the full-vehicle FMU runs.
        """
        from carparam.stages.braking import BrakingOptions

        table = car.stage_options("braking")
        return float(BrakingOptions.from_table(table, stage="braking", path=car.car_toml).brake_bias_front)

    def key_values(self, car) -> dict:
        """The brake bias (from ``[options.braking]``, not this stage's own table)."""
        return {"brake_bias_front": self.brake_bias(car)}

    def run(self, inputs: StageInputs, options: ManoeuvreOptions) -> StageResult:
        from carparam.fmu.mapping import read_experiment_mapping

        v = inputs.car.vehicle
        bias = self.brake_bias(inputs.car)
        mapping = read_experiment_mapping(inputs.file("vehicle_dynamics_mapping"))
        s = inputs.settings
        with s.progress(1 + len(options.cornering_speeds_kmh), "manoeuvre runs") as update:
            result, _ = compute_reference_manoeuvres(
                inputs.file("vehicle_dynamics_fmu"),
                mapping,
                options,
                brake_bias_front=bias,
                wheelbase_m=float(v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]),
                parameters=mapping_parameters(mapping, v),
                n_jobs=s.n_jobs,
                chunk_cache=s.chunk_cache,
                progress=update,
            )
        return result

    def figures(self, result: StageResult, folder) -> list:
        full = result.detail
        if full is None:
            return []
        figs = {
            "acceleration": plot_acceleration(full),
            "braking": plot_braking(full),
            "cornering": plot_cornering(full),
        }
        if full.gg:
            figs["gg"] = plot_gg(full)
        from pathlib import Path

        from carparam.io.figures import save_figure

        return [save_figure(f, Path(folder) / f"{name}.png") for name, f in figs.items()]


STAGE = ReferenceManoeuvresStage()
