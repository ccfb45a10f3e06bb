"""Build hooks of the reference car's experiment FMUs: XML (and .tir) -> FMU start values and tables.

Each hook turns the car's vehicle parameters into what ``refcar.fmubuild.build_fmu`` needs for one
experiment: scalar start values and generated C tables. What the vehicle XML does not describe
(clutch capacity, shift phases, constant aero coefficients of the straight-line run) stays at the
model's own defaults (``refcar.acceleration.REFERENCE``): they are internals of the reference
"multibody model", as they would be of a Dymola export.
"""

from __future__ import annotations

import math

import numpy as np

from carparam.stages.engine import full_throttle_curve, wheel_torque_envelope
from carparam.tyre import effective_rolling_radius_m
from refcar import acceleration as acc
from refcar.kinematics import vehicle_kinematics

RPM = 60.0 / (2.0 * math.pi)
G = 9.80665  # [m/s2], the full-vehicle model's gravity


def _mass_properties(v) -> tuple[float, float, float]:
    """Total mass [kg], CoG x behind the front axle [m] and CoG height at design [m], by hand."""
    parts = [
        (v["chassis.mass"], v["chassis.cog_x"], v["chassis.cog_z"]),
        (v["driver.mass"], v["driver.cog_x"], v["driver.cog_z"]),
        (v["ballast.mass"], v["ballast.cog_x"], v["ballast.cog_z"]),
    ]
    for axle in ("front", "rear"):
        parts += [(v[f"{axle}.unsprung_mass"], v[f"{axle}.wheel_centre_x"], 0.29)] * 2
    m = sum(p[0] for p in parts)
    x = sum(p[0] * p[1] for p in parts) / m - v["front.wheel_centre_x"]
    z = sum(p[0] * p[2] for p in parts) / m
    return m, x, z


def acceleration_hook(car, vehicle, tyres):
    """Start values and engine-map header of the acceleration FMU from the car's XML and rear .tir."""
    v = vehicle
    speed_rpm = np.asarray(v["engine.speed"]) * RPM
    throttle = np.asarray(v["engine.throttle"])
    torque = np.asarray(v["engine.torque"])
    curve = full_throttle_curve(speed_rpm, throttle, torque)
    gears = np.asarray(v["drivetrain.gear_ratios"])
    env = wheel_torque_envelope(
        curve.engine_speed_rpm,
        curve.engine_torque_nm,
        gears,
        v["drivetrain.final_drive"],
        v["drivetrain.primary_ratio"],
        v["drivetrain.efficiency"],
    )
    mass, cog_x, cog_z = _mass_properties(v)
    wheelbase = v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]
    rear_load = mass * 9.80665 * cog_x / wheelbase / 2.0
    front_load = mass * 9.80665 * (wheelbase - cog_x) / wheelbase / 2.0
    hybrid = v["hybrid.motor_max_torque"] > 0 and v["hybrid.motor_max_power"] > 0
    shift = float(v["drivetrain.shift_time"])
    start, sources = acc.fmu_build_inputs(
        speed_rpm,
        throttle,
        torque,
        gears,
        v["drivetrain.final_drive"],
        primary_ratio=v["drivetrain.primary_ratio"],
        driveline_efficiency=v["drivetrain.efficiency"],
        tyre_params=tyres["rear"].params,
        upshift_engine_speed_rpm=env.shift_engine_speed,
        hybrid_enabled=hybrid,
        mass=mass,
        wheelbase=wheelbase,
        cog_to_front_axle=cog_x,
        cog_height=cog_z,
        rear_rolling_radius=float(effective_rolling_radius_m(tyres["rear"], rear_load)),
        front_rolling_radius=float(effective_rolling_radius_m(tyres["front"], front_load)),
        engine_inertia=max(v["engine.inertia"], 1e-3),
        # the driven axle as the full-vehicle model's: the two wheels' spin inertia of the XML
        rear_axle_inertia=2.0 * v["rear.wheel_spin_inertia"],
        front_axle_inertia=2.0 * v["front.wheel_spin_inertia"],
        rev_limit_rpm=float(speed_rpm[-1]),
        shift_open_time=shift / 3.0,
        shift_gap_time=shift / 3.0,
        shift_close_time=shift / 3.0 * 2.0,
        # the car's motor, deployment window and energy budget (off without a motor)
        **{k: x for k, x in acc.motor_start_values(v).items() if k != "hybrid_enabled"},
        gravity=G,
        tyre_rolling_law=1.0,
        # the driven tyres' inclination to the ground at the static camber, as the vehicle FMU's
        tyre_inclination=-v["rear.static_camber"],
        **_tyre_rolling_parameters(tyres),
        **body_pitch_parameters(vehicle, tyres, vehicle_kinematics(vehicle)),
    )
    return start, sources


def body_pitch_parameters(vehicle, tyres, axles) -> dict:
    """The ``body_pitch = 1`` start values of the acceleration FMU: the full-vehicle model's pitch plane.

    Sprung mass, CoG and pitch inertia as the vehicle FMU forms them
    (:func:`refcar.vehicle.sprung_mass_properties`), both wheels' unsprung mass per axle at the
    unloaded tyre radius, the tyres' vertical damping, and each axle's heave rate and damping at
    the wheel centres from the car's suspension kinematics (:func:`axle_heave_rates`).

    Parameters
    ----------
    vehicle : carparam.io.vehicle.VehicleParameters
        The car's vehicle parameters (SI).
    tyres : dict
        ``front``/``rear`` -> :class:`carparam.tyre.TyreProperties`.
    axles : dict
        ``front``/``rear`` -> :class:`refcar.kinematics.AxleKinematics`.
    """
    from refcar.vehicle import sprung_mass_properties

    v = vehicle
    mp = sprung_mass_properties(v)
    out = {
        "body_pitch": 1.0,
        "sprung_mass": mp["mass"],
        "sprung_iyy": mp["iyy"],
        "sprung_cog_height": mp["z"],
        "sprung_cog_to_front_axle": mp["x"] - v["front.wheel_centre_x"],
    }
    x_front = out["sprung_cog_to_front_axle"]
    wheelbase = v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]
    for axle, share in (("front", 1.0 - x_front / wheelbase), ("rear", x_front / wheelbase)):
        rate, damping = axle_heave_rates(axles[axle], v, axle, share * mp["mass"] * G)
        out.update(
            {
                f"unsprung_mass_{axle}": 2.0 * v[f"{axle}.unsprung_mass"],
                f"unsprung_cog_height_{axle}": tyres[axle].unloaded_radius_m,
                f"suspension_rate_{axle}": rate,
                f"suspension_damping_{axle}": damping,
                f"{axle}_tyre_vertical_damping": float(tyres[axle].require("VERTICAL_DAMPING")),
            }
        )
    return out


def axle_heave_rates(kinematics, vehicle, axle: str, load_n: float, *, step_m: float = 1e-3) -> tuple[float, float]:
    """Heave rate [N/m] and damping [N s/m] of one axle at the wheel centres, both wheels together.

    The force of the vehicle FMU's suspension on the body in pure heave (both wheels at travel
    ``d``): the corner springs ``k_c s_c(d) / MR(d)`` per side (springs at free length at design,
    ``MR = dz_w/ds``) plus the heave spring ``k_h h(d) dh/dd``; its slope at the travel where it
    carries ``load_n`` (the sprung weight share: the static sag), by central differences of the
    linkage solution. Damping at that travel: ``c_c / MR^2`` per side plus ``c_h (dh_d/dd)^2``.
    The anti-roll bar does not twist in heave.

    Parameters
    ----------
    kinematics : refcar.kinematics.AxleKinematics
        The axle's linkage (``vehicle.xml`` ``<kinematics>``).
    vehicle : carparam.io.vehicle.VehicleParameters
        Spring and damper rates of ``axle`` (SI).
    axle : str
        ``front`` or ``rear``.
    load_n : float
        Load the axle's springs carry at rest [N].
    step_m : float
        Travel step of the grid and the differences [m].

    Raises
    ------
    ValueError
        The springs do not carry ``load_n`` inside the linkage's travel range.
    """
    from refcar.kinematics import AxleModel

    v = vehicle
    sweep = kinematics.sweep
    d = np.arange(0.0, sweep.wheel_travel_max_m - step_m, step_m)
    res = AxleModel(kinematics).solve_path(d, d, 0.0)
    kc, cc = v[f"{axle}.spring_rate"], v[f"{axle}.damper_rate"]
    kh, ch = v[f"{axle}.heave_spring_rate"], v[f"{axle}.heave_damper_rate"]
    hs, hd = res["heave_spring_compression"], res["heave_damper_compression"]
    dhs, dhd = np.gradient(hs, d, edge_order=2), np.gradient(hd, d, edge_order=2)
    force = kh * hs * dhs
    damping = ch * dhd**2
    for side in ("left", "right"):
        force = force + kc * res[f"damper_compression_{side}"] / res[f"mr_damper_{side}"]
        damping = damping + cc / res[f"mr_damper_{side}"] ** 2
    if not force[0] <= load_n <= force[-1]:
        raise ValueError(
            f"{axle} suspension: carries {force[0]:.0f}..{force[-1]:.0f} N over 0..{d[-1] * 1e3:.0f} mm of travel; "
            f"expected the static load {load_n:.0f} N inside it"
        )
    rate = np.gradient(force, d, edge_order=2)
    return float(np.interp(load_n, force, rate)), float(np.interp(load_n, force, damping))


def _tyre_rolling_parameters(tyres) -> dict:
    """The ``<axle>_tyre_*`` start values of ``tyre_rolling_law = 1`` from the car's .tir files: the
    full-vehicle model's rolling-resistance moment, loaded radius and effective rolling radius."""
    out = {}
    for axle in ("front", "rear"):
        t = tyres[axle]
        p = t.params
        has_reff = all(k in p and k not in t.defaulted for k in ("BREFF", "DREFF", "FREFF"))
        out.update(
            {
                f"{axle}_tyre_unloaded_radius": t.unloaded_radius_m,
                f"{axle}_tyre_vertical_stiffness": t.vertical_stiffness_n_per_m,
                f"{axle}_tyre_fnomin": float(t.require("FNOMIN")),
                f"{axle}_tyre_has_reff": 1.0 if has_reff else 0.0,
                **{f"{axle}_tyre_{k.lower()}": float(p.get(k, 0.0)) for k in ("BREFF", "DREFF", "FREFF")},
                **{f"{axle}_tyre_{k.lower()}": float(t.require(k)) for k in ("QSY1", "QSY3", "QSY4")},
                f"{axle}_tyre_longvl": float(t.require("LONGVL")),
            }
        )
    return out


def register_experiments(register) -> None:
    register("acceleration", "acceleration", acceleration_hook)
