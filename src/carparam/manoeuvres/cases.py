"""The reference manoeuvres' FMU cases: start values through the mapping's ``[inputs]``, per manoeuvre.

Acceleration (standing start, engine driveline), braking (one constant line pressure, driveline
open), cornering (steering-wheel ramp at constant speed) and g-g runs (lateral target held, then a
brake or throttle ramp); the manoeuvres are described in
:mod:`carparam.stages.reference_manoeuvres` and docs/vehicle-model.md. :data:`SIGNALS` and
:data:`INPUTS` are the semantic names a vehicle FMU's mapping must give.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from carparam.errors import InputFileError
from carparam.fmu.mapping import ExperimentMapping
from carparam.units import from_si

if TYPE_CHECKING:
    from carparam.stages.reference_manoeuvres import ManoeuvreOptions

G = 9.80665
#: Smallest mean deceleration a braking run is given time for [g]; the pressure sweep starts at the
#: pressure fraction BRAKING_PRESSURE_FIRST of the maximum, which reaches it on the reference car.
BRAKING_DECELERATION_MIN_G = 0.5
BRAKING_PRESSURE_FIRST = 0.2
#: Start of the steering-wheel ramp of the cornering runs [s] (the car settles before it).
RAMP_START_S = 2.0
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


def semantic_start_values(mapping: ExperimentMapping, **semantic) -> dict:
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


def mapping_parameters(mapping: ExperimentMapping, vehicle, tyre_files: dict | None = None) -> dict[str, float]:
    """FMU start values of the mapping's ``[parameters]``: the car's own values, set on every run.

    ``vehicle:`` sources (SI, converted to the entry's unit), ``tir.front:`` / ``tir.rear:`` sources
    (a key of the ``.tir`` file the vehicle names for that axle, ``front.tyre_file``, in SI) and
    constants, as a user's FMU takes them (:meth:`carparam.fmu.mapping.ExperimentMapping.start_values`);
    the reference FMU bakes in only what it derives from several values (docs/vehicle-model.md).
    Empty without ``[parameters]``.

    ``tyre_files``: ``{"front": path, "rear": path}``, the stage's own records of the two ``.tir``
    files (default: the files the vehicle names, read through ``vehicle``).
    """
    from carparam.io.sources import mapping_resolver, tir_axles

    if tyre_files is None:
        tyre_files = {a: vehicle.resolve_path(vehicle[f"{a}.tyre_file"]) for a in tir_axles(mapping)}
    return mapping.start_values(mapping_resolver(mapping, vehicle, tyre_files))


def acceleration_case(mapping: ExperimentMapping, options: ManoeuvreOptions):
    """Standing start at full speed demand (launch and traction control, engine driveline), ending
    at its decision point (:func:`carparam.manoeuvres.analysis.acceleration_end`)."""
    from carparam.fmu.batch import BatchCase
    from carparam.manoeuvres.stops import manoeuvre_stop

    sv = semantic_start_values(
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
    stop = manoeuvre_stop(mapping, "acceleration", options.top_speed_tolerance_m_per_s2)
    return BatchCase(start_values=sv, stop_time=options.acceleration_stop_time_s, stop_when=stop)


def braking_case(
    mapping: ExperimentMapping,
    options: ManoeuvreOptions,
    start_speed_m_s: float,
    pressure_pa: float,
    brake_bias_front: float,
):
    """Straight-line braking at one constant line pressure from ``start_speed_m_s`` (driveline open),
    ending at the end speed (:func:`carparam.manoeuvres.analysis.braking_end`)."""
    from carparam.fmu.batch import BatchCase
    from carparam.manoeuvres.stops import manoeuvre_stop

    end = options.braking_end_speed_kmh / 3.6
    stop = (start_speed_m_s - end) / (BRAKING_DECELERATION_MIN_G * G) + 1.0
    sv = semantic_start_values(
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
    return BatchCase(start_values=sv, stop_time=stop, stop_when=manoeuvre_stop(mapping, "braking", end))


def steer_ramp_rate(options: ManoeuvreOptions, speed_m_s: float) -> float:
    """Steering-wheel ramp rate of the cornering run at ``speed_m_s`` [rad/s]."""
    return options.cornering_steer_rate_rad_per_s


def cornering_case(mapping: ExperimentMapping, options: ManoeuvreOptions, speed_m_s: float):
    """Steering-wheel ramp at constant speed (ideal driveline torque, PI speed control), ending past
    its first maximum or when the car leaves steady state (:func:`carparam.manoeuvres.analysis.cornering_end`)."""
    from carparam.fmu.batch import BatchCase
    from carparam.manoeuvres.stops import manoeuvre_stop

    sv = semantic_start_values(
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
    stop = manoeuvre_stop(
        mapping,
        "cornering",
        speed_m_s,
        options.steady_body_slip_rate_max_rad_per_s,
        options.steady_speed_error_max_m_per_s,
    )
    return BatchCase(start_values=sv, stop_time=options.cornering_stop_time_s, stop_when=stop)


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
    ay_tolerance_m_s2: float,
):
    """One g-g run: hold ``ay_target`` at ``speed`` (PI ay control), then ramp brake or throttle,
    ending when the target (within ``ay_tolerance_m_s2``) is lost or a wheel locks
    (:func:`carparam.manoeuvres.analysis.gg_end`).

    Braking runs use the ideal driveline at zero command (no engine braking), driving runs the engine
    (its power limit belongs to the traction side of the g-g diagram).
    """
    from carparam.fmu.batch import BatchCase
    from carparam.manoeuvres.stops import manoeuvre_stop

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
    sv = semantic_start_values(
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
    stop = manoeuvre_stop(mapping, "gg", ay_target_m_s2, ay_tolerance_m_s2, options.lock_slip_ratio)
    return BatchCase(start_values=sv, inputs=inputs, stop_time=t1 + tr + 0.5, stop_when=stop)
