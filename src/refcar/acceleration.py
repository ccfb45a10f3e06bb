"""Acceleration experiment of the reference car: build inputs of its FMU and reference figures.

The FMU (``refcar/fmus/acceleration``) is a straight-line run at full throttle from a start speed to
near top speed: engine map, clutch with timed upshifts, gearbox, driven (rear) axle with inertia,
MF5.2 pure-longitudinal tyre force, aero drag/downforce, load transfer, rolling resistance and an
optional electric motor on the driven axle (``hybrid_enabled``).

:func:`fmu_build_inputs` turns plain Python data (what the vehicle XML holds) into the builder's
``start_values`` and ``generated_sources`` (the engine map baked into a C header), so the build does
not depend on the XML reader.

Reference-car figures (:data:`REFERENCE`) are plausible values for a Formula-3-class single-seater
(Dallara F3 2019: 673 kg with driver, 3.4 L V6, 380 hp at 8000 rpm, Hewland 6-speed). Gear ratios,
final drive, inertias, CoG height, aero and tyre coefficients are not public: chosen, not measured.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = [
    "MODEL_DIR",
    "MAX_GEARS",
    "REFERENCE",
    "REFERENCE_REAR_TYRE",
    "SIGNAL_MAPPING",
    "TYRE_KEYS",
    "reference_build_inputs",
    "reference_engine_map",
    "engine_map_header",
    "common_sources",
    "fmu_build_inputs",
    "build_reference_fmu",
]

MODEL_DIR = Path(__file__).resolve().parent / "fmus" / "acceleration"
COMMON_DIR = Path(__file__).resolve().parent / "fmus" / "common"
MAX_GEARS = 8  # size of the gear arrays in the FMU (unused gears are ignored)
TABLE_HEADER = "acceleration_tables.h"

#: Reference-car powertrain and vehicle figures (SI; engine speeds in rpm as stated).
REFERENCE: dict = {
    "gear_ratios": [2.92, 2.17, 1.76, 1.49, 1.30, 1.16],
    "final_drive": 3.08,  # top speed ~ 260 km/h at 8500 rpm in 6th (0.29 m) [1]
    "primary_ratio": 1.0,
    "driveline_efficiency": 0.92,
    "mass_kg": 673.0,  # with driver
    "wheelbase_m": 2.88,
    "cog_to_front_axle_m": 1.21,  # 58 % static load on the rear axle
    "cog_height_m": 0.28,
    "rear_rolling_radius_m": 0.29,
    "front_rolling_radius_m": 0.28,
    "engine_inertia_kgm2": 0.04,  # crank, flywheel-less clutch, gearbox input
    "rear_axle_inertia_kgm2": 1.6,  # two rear wheels + tyres + driveshafts + diff
    "front_axle_inertia_kgm2": 1.0,  # two front wheels + tyres
    "cda_m2": 1.1,
    "cla_front_m2": 1.3,
    "cla_rear_m2": 1.7,  # ClA = 3.0 m2, 43 % front
    "air_density_kg_m3": 1.2,
    "rolling_resistance": 0.012,
    "clutch_capacity_nm": 700.0,  # torque capacity of the closed clutch (1.6 x peak torque)
    "shift_open_time_s": 0.02,
    "shift_gap_time_s": 0.02,
    "shift_close_time_s": 0.04,  # 80 ms from shift request to clutch closed (plus slip)
    "upshift_engine_speed_rpm": 8300.0,
    "rev_limit_rpm": 8500.0,
    "idle_rpm": 1000.0,
    "vehicle_speed_start_m_s": 20.0,
    # hybrid variant: motor on the driven axle
    "motor_power_max_w": 120e3,
    "motor_torque_max_wheel_nm": 800.0,
    "motor_speed_min_m_s": 0.0,
    "motor_speed_max_m_s": 100.0,
    "motor_energy_max_j": 4.0e6,
}

#: Rear tyre MF5.2 longitudinal coefficients of the reference car (a plausible slick, chosen; the
#: car's rear .tir supersedes these when the lead wires it).
REFERENCE_REAR_TYRE: dict = {
    "FNOMIN": 3500.0,
    "LFZO": 1.0,
    "PCX1": 1.55,
    "PDX1": 1.65,
    "PDX2": -0.10,
    "PEX1": 0.30,
    "PEX2": -0.10,
    "PEX3": 0.0,
    "PEX4": 0.10,
    "PKX1": 24.0,
    "PKX2": 0.0,
    "PKX3": -0.20,
    "PHX1": 0.0,
    "PHX2": 0.0,
    "PVX1": 0.0,
    "PVX2": 0.0,
    "LCX": 1.0,
    "LMUX": 1.0,
    "LEX": 1.0,
    "LKX": 1.0,
    "LHX": 1.0,
    "LVX": 1.0,
}

#: .tir keys the FMU reads (pure longitudinal MF5.2 at the inclination ``tyre_inclination``); other keys are ignored.
TYRE_KEYS = (
    "FNOMIN",
    "LFZO",
    "PCX1",
    "PDX1",
    "PDX2",
    "PDX3",
    "PEX1",
    "PEX2",
    "PEX3",
    "PEX4",
    "PKX1",
    "PKX2",
    "PKX3",
    "PHX1",
    "PHX2",
    "PVX1",
    "PVX2",
    "LCX",
    "LMUX",
    "LGAX",
    "LEX",
    "LKX",
    "LHX",
    "LVX",
)

#: Semantic signal -> FMU output variable (for the post-processing mapping).
SIGNAL_MAPPING: dict = {
    "time": "time",
    "wheel_speed": "wheel_speed",
    "wheel_torque": "driven_axle_wheel_torque",
    "clutch": "clutch_engagement",
    "gear": "gear",
    "vehicle_speed": "vehicle_speed",
    "engine_speed": "engine_speed",
    "motor_torque": "motor_torque_wheel",
}

# full-throttle knots of the reference engine [rpm], [N m]: 420 N m at 6000 rpm, 280 kW at 8000 rpm
_FT_SPEED = np.array([1000, 2000, 3000, 4000, 5000, 6000, 6500, 7000, 7500, 8000, 8500], dtype=float)
_FT_TORQUE = np.array([215, 262, 308, 352, 394, 420, 408, 382, 358, 334, 298], dtype=float)


def reference_engine_map(n_speed: int = 31, n_throttle: int = 11):
    """Engine map of the reference car: torque over engine speed and throttle.

    Full throttle follows smooth knots (peak 420 N m at 6000 rpm, 280 kW at 8000 rpm); closed
    throttle gives the friction/pumping torque ``-(18 + 0.004 n)`` N m; part throttle blends the
    two progressively (more torque per throttle at low speed), ``h = 1 - (1 - th)^k(n)``.

    Parameters
    ----------
    n_speed, n_throttle : int
        Number of speed points (1000-8500 rpm) and throttle points (0-1).

    Returns
    -------
    speed_rpm : numpy.ndarray, shape (n_speed,)
    throttle : numpy.ndarray, shape (n_throttle,)
    torque_nm : numpy.ndarray, shape (n_speed, n_throttle)
    """
    from scipy.interpolate import PchipInterpolator

    speed = np.linspace(1000.0, 8500.0, n_speed)
    throttle = np.linspace(0.0, 1.0, n_throttle)
    full = PchipInterpolator(_FT_SPEED, _FT_TORQUE)(speed)
    friction = 18.0 + 0.004 * speed
    k = 3.0 - 1.5 * (speed - 1000.0) / 7500.0
    h = 1.0 - (1.0 - throttle[None, :]) ** k[:, None]
    torque = (full + friction)[:, None] * h - friction[:, None]
    return speed, throttle, torque


def engine_map_header(engine_speed_rpm, throttle, torque_map_nm) -> str:
    """C header text holding the engine map as static tables (``acceleration_tables.h``)."""
    n = np.asarray(engine_speed_rpm, dtype=float).ravel()
    th = np.asarray(throttle, dtype=float).ravel()
    t = np.asarray(torque_map_nm, dtype=float)
    if t.shape != (n.size, th.size):
        raise ValueError(f"engine map torque: shape {t.shape}; expected ({n.size}, {th.size})")
    fmt = lambda a: ", ".join(repr(float(x)) for x in np.ravel(a))  # noqa: E731
    return (
        "/* generated by refcar.acceleration.engine_map_header: do not edit */\n"
        "#ifndef ACCELERATION_TABLES_H\n#define ACCELERATION_TABLES_H\n"
        f"#define ENGINE_MAP_N_SPEED {n.size}\n#define ENGINE_MAP_N_THROTTLE {th.size}\n"
        f"static const double ENGINE_MAP_SPEED_RPM[{n.size}] = {{{fmt(n)}}};\n"
        f"static const double ENGINE_MAP_THROTTLE[{th.size}] = {{{fmt(th)}}};\n"
        f"/* row-major: [speed][throttle] */\n"
        f"static const double ENGINE_MAP_TORQUE_NM[{t.size}] = {{{fmt(t)}}};\n"
        "#endif\n"
    )


def common_sources() -> dict:
    """``{file name: C text}`` of the headers shared by the reference models (``fmus/common``)."""
    return {p.name: p.read_text() for p in sorted(COMMON_DIR.glob("*.h"))}


def fmu_build_inputs(
    engine_speed_rpm,
    throttle,
    torque_map_nm,
    gear_ratios,
    final_drive,
    *,
    primary_ratio: float = 1.0,
    driveline_efficiency: float = 0.92,
    tyre_params: dict | None = None,
    upshift_engine_speed_rpm=None,
    hybrid_enabled: bool = False,
    **vehicle,
) -> tuple[dict, dict]:
    """Start values and generated sources for building the acceleration FMU.

    Parameters
    ----------
    engine_speed_rpm : array_like, shape (n,)
        Engine map speed breakpoints, strictly increasing [rpm].
    throttle : array_like, shape (m,)
        Engine map throttle breakpoints [1].
    torque_map_nm : array_like, shape (n, m)
        Engine torque [N m].
    gear_ratios : sequence of float
        Gear ratios, first gear first (at most ``MAX_GEARS``) [1].
    final_drive : float
        Final-drive ratio [1].
    primary_ratio : float
        Primary ratio [1].
    driveline_efficiency : float
        Driveline efficiency on torque [1].
    tyre_params : dict, optional
        Rear-tyre MF5.2 coefficients by .tir name (``PCX1``, ``PDX1``, ..., ``FNOMIN``, ``LFZO``,
        ``LMUX``, ...; see ``TYRE_KEYS``); other keys (lateral, camber) are ignored, missing ones
        keep the FMU's defaults (scaling factors 1).
    upshift_engine_speed_rpm : float or sequence, optional
        Upshift engine speed: one value for all gears, or one per upshift (e.g. the ideal shift
        speeds of :func:`carparam.stages.engine.wheel_torque_envelope`) [rpm].
    hybrid_enabled : bool
        Enable the driven-axle electric motor.
    **vehicle
        Further FMU parameters by their FMU name (e.g. ``mass=673.0``, ``cog_height=0.28``,
        ``vehicle_speed_start=20.0``, ``motor_power_max=120e3``).

    Returns
    -------
    start_values : dict
        ``{FMU parameter name: value}`` (arrays by base name) for ``refcar.fmubuild.build_fmu``.
    generated_sources : dict
        ``{"acceleration_tables.h": C text}`` (the engine map).
    """
    ratios = [float(r) for r in np.ravel(gear_ratios)]
    if not 1 <= len(ratios) <= MAX_GEARS:
        raise ValueError(f"gear ratios: {len(ratios)} gears; expected 1..{MAX_GEARS}")
    padded = ratios + [ratios[-1]] * (MAX_GEARS - len(ratios))
    start: dict = {
        "n_gears": float(len(ratios)),
        "gear_ratio": padded,
        "final_drive": float(final_drive),
        "primary_ratio": float(primary_ratio),
        "driveline_efficiency": float(driveline_efficiency),
        "hybrid_enabled": 1.0 if hybrid_enabled else 0.0,
    }
    if upshift_engine_speed_rpm is not None:
        up = np.atleast_1d(np.asarray(upshift_engine_speed_rpm, dtype=float))
        if up.size == 1:
            up = np.full(len(ratios) - 1, up[0])
        if up.size != len(ratios) - 1:
            raise ValueError(f"upshift engine speeds: {up.size} values; expected 1 or {len(ratios) - 1}")
        start["upshift_rpm"] = list(up) + [float(up[-1]) if up.size else 8500.0] * (MAX_GEARS - up.size)
    for key, value in (tyre_params or {}).items():
        if key.upper() in TYRE_KEYS:
            start[f"tyre_{key.upper()}"] = float(value)
    for key, value in vehicle.items():
        start[key] = value if isinstance(value, (list, tuple, np.ndarray)) else float(value)
    sources = {TABLE_HEADER: engine_map_header(engine_speed_rpm, throttle, torque_map_nm), **common_sources()}
    return start, sources


def motor_start_values(vehicle) -> dict:
    """Start values of the driven-axle motor from a car's vehicle values (``hybrid.*``, SI).

    With a motor (``hybrid.motor_max_torque`` and ``motor_max_power`` > 0) its limits, deployment
    window and energy budget are the car's; without one the motor is off (window and budget then
    :data:`REFERENCE`'s, unused).
    """
    hybrid = vehicle["hybrid.motor_max_torque"] > 0 and vehicle["hybrid.motor_max_power"] > 0
    if not hybrid:
        return {
            "hybrid_enabled": 0.0,
            "motor_torque_max_wheel": 0.0,
            "motor_power_max": 0.0,
            "motor_speed_min": REFERENCE["motor_speed_min_m_s"],
            "motor_speed_max": REFERENCE["motor_speed_max_m_s"],
            "motor_energy_max": REFERENCE["motor_energy_max_j"],
        }
    return {
        "hybrid_enabled": 1.0,
        "motor_torque_max_wheel": float(vehicle["hybrid.motor_max_torque"]),
        "motor_power_max": float(vehicle["hybrid.motor_max_power"]),
        "motor_speed_min": float(vehicle["hybrid.motor_speed_min"]),
        "motor_speed_max": float(vehicle["hybrid.motor_speed_max"]),
        "motor_energy_max": float(vehicle["hybrid.motor_energy_max"]),
    }


def reference_build_inputs(*, hybrid_enabled: bool = False, upshift_engine_speed_rpm=None, **overrides):
    """:func:`fmu_build_inputs` for the reference car with the figures of :data:`REFERENCE`."""
    r = REFERENCE
    speed, throttle, torque = reference_engine_map()
    vehicle = {
        "mass": r["mass_kg"],
        "wheelbase": r["wheelbase_m"],
        "cog_to_front_axle": r["cog_to_front_axle_m"],
        "cog_height": r["cog_height_m"],
        "rear_rolling_radius": r["rear_rolling_radius_m"],
        "front_rolling_radius": r["front_rolling_radius_m"],
        "engine_inertia": r["engine_inertia_kgm2"],
        "rear_axle_inertia": r["rear_axle_inertia_kgm2"],
        "front_axle_inertia": r["front_axle_inertia_kgm2"],
        "cda": r["cda_m2"],
        "cla_front": r["cla_front_m2"],
        "cla_rear": r["cla_rear_m2"],
        "air_density": r["air_density_kg_m3"],
        "rolling_resistance": r["rolling_resistance"],
        "clutch_capacity": r["clutch_capacity_nm"],
        "shift_open_time": r["shift_open_time_s"],
        "shift_gap_time": r["shift_gap_time_s"],
        "shift_close_time": r["shift_close_time_s"],
        "rev_limit_rpm": r["rev_limit_rpm"],
        "vehicle_speed_start": r["vehicle_speed_start_m_s"],
        "motor_power_max": r["motor_power_max_w"],
        "motor_torque_max_wheel": r["motor_torque_max_wheel_nm"],
        "motor_speed_min": r["motor_speed_min_m_s"],
        "motor_speed_max": r["motor_speed_max_m_s"],
        "motor_energy_max": r["motor_energy_max_j"],
    }
    vehicle.update(overrides)
    up = r["upshift_engine_speed_rpm"] if upshift_engine_speed_rpm is None else upshift_engine_speed_rpm
    return fmu_build_inputs(
        speed,
        throttle,
        torque,
        r["gear_ratios"],
        r["final_drive"],
        primary_ratio=r["primary_ratio"],
        driveline_efficiency=r["driveline_efficiency"],
        tyre_params=REFERENCE_REAR_TYRE,
        upshift_engine_speed_rpm=up,
        hybrid_enabled=hybrid_enabled,
        **vehicle,
    )


def build_reference_fmu(
    out_fmu, *, hybrid_enabled: bool = False, upshift_engine_speed_rpm=None, force: bool = False, **overrides
) -> Path:
    """Build the reference car's acceleration FMU (combustion or hybrid) at ``out_fmu``."""
    from refcar.fmubuild import build_fmu

    start, sources = reference_build_inputs(
        hybrid_enabled=hybrid_enabled, upshift_engine_speed_rpm=upshift_engine_speed_rpm, **overrides
    )
    return build_fmu(MODEL_DIR, out_fmu, start_values=start, generated_sources=sources, force=force)
