"""The reference car's vehicle-dynamics FMU against physical identities and the other experiments.

Every expected number comes from somewhere the FMU does not compute it: Newton's laws evaluated
here from the per-wheel outputs, the Ackermann angle from the wheelbase and the measured radius,
the MF5.2 peak friction of carparam's own (numpy) tyre model, the separate acceleration and static
experiment FMUs, and an energy balance of independently integrated power terms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description

from carparam.fmu.simulate import simulate_fmu

WHEELS = ("fl", "fr", "rl", "rr")
G = 9.80665


@pytest.fixture(scope="module")
def car(reference_car_built):
    from carparam.io.car import load_car
    from carparam.tyre import read_tir

    c = load_car(reference_car_built)
    v = c.read_vehicle()
    tyres = {a: read_tir(v.resolve_path(v[f"{a}.tyre_file"])) for a in ("front", "rear")}
    return {"car": c, "vehicle": v, "tyres": tyres, "fmu": str(c.experiments["vehicle_dynamics"]["fmu"])}


def _final(fmu, start_values, stop_time, output):
    r = simulate_fmu(fmu, start_values=start_values, stop_time=stop_time, output=sorted(set(output)), step_size=0.01)
    return {k: float(r[k][-1]) for k in r.dtype.names or ()}, r


PER_WHEEL = [f"{q}_{w}" for q in ("fx", "fy", "steer", "fz", "inclination", "travel", "alpha") for w in WHEELS]


def _body_forces(s):
    fxb = np.array(
        [s[f"fx_{w}"] * math.cos(s[f"steer_{w}"]) - s[f"fy_{w}"] * math.sin(s[f"steer_{w}"]) for w in WHEELS]
    )
    fyb = np.array(
        [s[f"fx_{w}"] * math.sin(s[f"steer_{w}"]) + s[f"fy_{w}"] * math.cos(s[f"steer_{w}"]) for w in WHEELS]
    )
    return fxb, fyb


def test_steady_cornering_forces_balance_and_yaw_moment_vanishes(car):
    """Constant steer at 30 m/s: sum Fy = m vx r and the yaw moment about the CoG is zero (< 1e-3)."""
    v = car["vehicle"]
    s, _ = _final(
        car["fmu"],
        {
            "initial_speed": 30.0,
            "driveline_mode": 2,
            "speed_control": 1,
            "speed_target": 30.0,
            "steer_mode": 0,
            "steering_wheel_angle": 0.6,
        },
        8.0,
        PER_WHEEL
        + [
            "vx",
            "vy",
            "yaw_rate",
            "total_mass",
            "wheel_x_front",
            "wheel_x_rear",
            "aero_side_front",
            "aero_side_rear",
            "aero_drag",
        ],
    )
    fxb, fyb = _body_forces(s)
    m_ay = s["total_mass"] * s["vx"] * s["yaw_rate"]
    assert m_ay > 0.9 * s["total_mass"] * G  # a real cornering case (about 1.5 g)
    sum_fy = fyb.sum() + s["aero_side_front"] + s["aero_side_rear"]
    assert abs(sum_fy - m_ay) / m_ay < 1e-3
    x = np.array([s["wheel_x_front"]] * 2 + [s["wheel_x_rear"]] * 2)
    y = np.array([1, -1, 1, -1]) * np.array([abs(v["front.wheel_centre_y"])] * 2 + [abs(v["rear.wheel_centre_y"])] * 2)
    yaw = (
        (x * fyb - y * fxb).sum() + s["wheel_x_front"] * s["aero_side_front"] + s["wheel_x_rear"] * s["aero_side_rear"]
    )
    scale = abs(s["wheel_x_front"] * fyb[:2].sum())
    assert abs(yaw) / scale < 1e-3
    # and the longitudinal balance at constant speed: M (dvx/dt - r vy) = 0 = sum Fx - drag
    expected_fx = s["aero_drag"] - s["total_mass"] * s["yaw_rate"] * s["vy"]
    assert abs(fxb.sum() - expected_fx) / expected_fx < 1e-2


def test_low_speed_steer_is_the_ackermann_angle(car):
    """At 2 m/s the mean front road-wheel steer equals atan(L / R) of the measured radius within 1 %."""
    s, _ = _final(
        car["fmu"],
        {
            "initial_speed": 2.0,
            "driveline_mode": 2,
            "speed_control": 1,
            "speed_target": 2.0,
            "steer_mode": 0,
            "steering_wheel_angle": 2.0,
            "aero_enabled": 0,
        },
        20.0,
        PER_WHEEL + ["vx", "vy", "yaw_rate", "wheel_x_front", "wheel_x_rear"],
    )
    L = s["wheel_x_front"] - s["wheel_x_rear"]
    radius_cog = math.hypot(s["vx"], s["vy"]) / s["yaw_rate"]
    radius_rear_axle = math.sqrt(radius_cog**2 - s["wheel_x_rear"] ** 2)
    ackermann = math.atan(L / radius_rear_axle)
    steer = 0.5 * (s["steer_fl"] + s["steer_fr"])
    assert 0.1 < steer < 0.3
    assert abs(steer - ackermann) / ackermann < 0.01


def _axle_mu(tyre, fz, gamma, steer=(0.0, 0.0), alpha_offset=0.0):
    """Peak body-lateral force / Fz of an axle for a left turn.

    The left tyre as is, the right one mirrored (``Fy_R(a) = -Fy(-a)``); both at one slip angle
    (the right one ``alpha_offset`` more), each force in its wheel plane steered by ``steer``. The
    axle's peak is below the sum of the two tyres' peaks: camber shifts them to different slip angles.
    """
    from carparam.tyre import mf52_forces

    alpha = np.linspace(-0.4, 0.4, 16001)
    fy_left = mf52_forces(tyre, fz[0], 0.0, alpha, gamma[0])[1]
    fy_right = -mf52_forces(tyre, fz[1], 0.0, -(alpha + alpha_offset), gamma[1])[1]
    axle = fy_left * math.cos(steer[0]) + fy_right * math.cos(steer[1])
    return axle.max() / (fz[0] + fz[1])


def test_lateral_limit_without_aero_and_load_transfer_is_tyre_mu_g(car):
    """Aero, load transfer and jacking off: the largest centripetal acceleration is g mu_front.

    The CoG is moved forward (front axle 1.2 m ahead) so that the front axle limits. The acceleration
    is the one normal to the path, (ay vx - ax vy) / v: with body slip beta the tyres' resultant has a
    body-x part, and body-y ay alone is about a_n cos(beta).
    """
    sv = {
        "front_axle_x": 1.2,
        "rear_axle_x": -1.68,
        "initial_speed": 40.0,
        "driveline_mode": 2,
        "speed_control": 1,
        "speed_target": 40.0,
        "steer_mode": 1,
        "steer_ramp_start": 1.0,
        "steer_ramp_rate": 0.05,
        "aero_enabled": 0,
        "cog_height": 0.0,
        "unsprung_cog_height_front": 0.0,
        "unsprung_cog_height_rear": 0.0,
        "kinematic_jacking": 0,
    }
    _, r = _final(car["fmu"], sv, 30.0, PER_WHEEL + ["ax", "ay", "speed", "vx", "vy", "yaw_rate"])
    a_n = (r["ay"] * r["vx"] - r["ax"] * r["vy"]) / r["speed"]  # acceleration normal to the path
    # steady part of the ramp: body-slip rate |ay - vx r| / vx below 0.05 rad/s (then the car spins)
    unsteady = np.nonzero(np.abs(r["ay"] - r["vx"] * r["yaw_rate"]) / r["vx"] > 0.05)[0]
    if unsteady.size:
        a_n = a_n[: unsteady[0]]
    k0 = 5  # static state before the ramp
    fz = {w: r[f"fz_{w}"][k0] for w in WHEELS}
    gam = {w: r[f"inclination_{w}"][k0] for w in WHEELS}
    mu_f = _axle_mu(car["tyres"]["front"], (fz["fl"], fz["fr"]), (gam["fl"], gam["fr"]))
    mu_r = _axle_mu(car["tyres"]["rear"], (fz["rl"], fz["rr"]), (gam["rl"], gam["rr"]))
    # no load transfer: the wheel loads stay at their static values through the ramp
    k = int(np.argmax(a_n))
    for w in WHEELS:
        assert abs(r[f"fz_{w}"][k] - fz[w]) / fz[w] < 2e-3
    assert mu_f < mu_r - 0.01
    # at the limit the front tyres' peak side force acts in their steered wheel planes
    mu_f_body = _axle_mu(
        car["tyres"]["front"],
        (fz["fl"], fz["fr"]),
        (gam["fl"], gam["fr"]),
        (r["steer_fl"][k], r["steer_fr"][k]),
        r["alpha_fr"][k] - r["alpha_fl"][k],
    )
    assert mu_f_body > 0.99 * mu_f
    expected = G * mu_f_body
    assert abs(a_n[k] - expected) / expected < 0.005


def test_braking_energy_balance(car):
    """Kinetic + potential energy lost = brake + aero + rolling + tyre slip + damping work, within 1 %."""
    out = [
        "energy_kinetic",
        "energy_potential",
        "work_brakes",
        "work_aero",
        "work_rolling",
        "work_tyre_slip",
        "work_damping",
        "work_drive",
        "speed",
    ]
    _, r = _final(
        car["fmu"],
        {
            "initial_speed": 69.4,
            "driveline_mode": 0,
            "speed_control": 0,
            "brake_pressure": 8e6,
            "brake_bias_front": 0.6,
        },
        3.5,
        out,
    )
    e0 = r["energy_kinetic"][0] + r["energy_potential"][0]
    e1 = r["energy_kinetic"][-1] + r["energy_potential"][-1]
    assert r["speed"][-1] < 25.0
    work = sum(r[k][-1] for k in ("work_brakes", "work_aero", "work_rolling", "work_tyre_slip", "work_damping"))
    work -= r["work_drive"][-1]
    assert r["work_brakes"][-1] > 0.6 * (e0 - e1)
    assert abs((e0 - e1) - work) / (e0 - e1) < 0.01


def test_at_rest_matches_the_static_experiment(car):
    """Standing still, the vehicle FMU's wheel loads and ride heights are the static FMU's."""
    from carparam.fmu.mapping import read_experiment_mapping

    c = car["car"]
    s, _ = _final(
        car["fmu"],
        {"initial_speed": 0.0, "driveline_mode": 0},
        0.5,
        ["ride_height_front", "ride_height_rear", "fz_fl", "fz_rl"],
    )
    mp = read_experiment_mapping(c.experiments["static"]["mapping"])
    from carparam.io.sources import make_resolver

    resolve = make_resolver(car["vehicle"], car["tyres"], c.stage_options("static"), mp.path)
    st = simulate_fmu(
        c.experiments["static"]["fmu"],
        start_values=mp.start_values(resolve),
        stop_time=mp.stop_time,
        step_size=mp.step_size,
        output=[mp.variable(k) for k in ("ride_height_front", "ride_height_rear", "wheel_load_fl", "wheel_load_rl")],
    )
    sem = mp.to_semantic(st, ("ride_height_front", "ride_height_rear", "wheel_load_fl", "wheel_load_rl"))
    assert abs(s["ride_height_front"] - sem["ride_height_front"][-1]) < 1e-3
    assert abs(s["ride_height_rear"] - sem["ride_height_rear"][-1]) < 1e-3
    assert abs(s["fz_fl"] - sem["wheel_load_fl"][-1]) / sem["wheel_load_fl"][-1] < 0.01
    assert abs(s["fz_rl"] - sem["wheel_load_rl"][-1]) / sem["wheel_load_rl"][-1] < 0.01


def test_acceleration_above_traction_limit_matches_the_acceleration_experiment(car):
    """Standing start (aero off) vs the acceleration FMU from 35 m/s: time 40 -> 65 m/s within 1 %.

    The acceleration FMU as built (the XML's rear wheels' inertia, the tyres' rolling law and loaded
    radius, ``tyre_rolling_law = 1``), no aero, like the vehicle run.
    """
    s0, rv = _final(
        car["fmu"],
        {"initial_speed": 0.0, "driveline_mode": 1, "speed_control": 1, "speed_target": 200.0, "aero_enabled": 0},
        14.0,
        ["speed"],
    )
    ra = simulate_fmu(
        car["car"].experiments["acceleration"]["fmu"],
        stop_time=12.0,
        step_size=0.001,
        start_values={"vehicle_speed_start": 35.0, "cda": 0.0, "cla_front": 0.0, "cla_rear": 0.0},
        output=["vehicle_speed"],
    )

    def span(time, speed):
        return np.interp(65.0, speed, time) - np.interp(40.0, speed, time)

    t_vehicle = span(rv["time"], rv["speed"])
    t_experiment = span(ra["time"], ra["vehicle_speed"])
    assert 3.0 < t_experiment < 5.0
    assert abs(t_vehicle - t_experiment) / t_experiment < 0.01


@pytest.mark.parametrize("law, clutch_ramp, traction", [(1.0, 0.002, 0.003), (0.0, 0.015, 0.005)])
def test_standing_start_matches_the_acceleration_experiment(car, law, clutch_ramp, traction):
    """From standstill (aero off) the two FMUs of the car drive the same launch: the speed at 0.24 s
    (clutch ramp, before the slip's overshoot) and the speed gained 0.8 -> 1.5 s (traction control
    at its slip target) agree within 0.2 % / 0.3 % with the tyres' rolling law of the vehicle model
    (``tyre_rolling_law = 1``, as built); the flat rolling resistance on the body
    (``tyre_rolling_law = 0``, the driven axle 0.1 kg m2 heavier) is more than 1.5 % / 0.5 % slower:
    it charges the driven tyres' rolling resistance to the body where the vehicle model's is a
    moment on the driven wheel, paid by the engine, and levers the drive force on the rolling radius
    instead of the loaded one."""
    rv = simulate_fmu(
        car["fmu"],
        start_values={
            "initial_speed": 0.0,
            "driveline_mode": 1,
            "speed_control": 1,
            "speed_target": 200.0,
            "steer_mode": 0,
            "aero_enabled": 0,
            "max_substep": 1e-4,
        },
        stop_time=1.6,
        output=["speed"],
        step_size=0.01,
    )
    old = {"rear_axle_inertia": 2.0 * car["vehicle"]["rear.wheel_spin_inertia"] + 0.1} if law == 0.0 else {}
    if law == 0.0:
        old["body_pitch"] = 0.0  # the body's pitch needs the tyres' vertical law
    ra = simulate_fmu(
        car["car"].experiments["acceleration"]["fmu"],
        start_values={
            "standing_start": 1.0,
            "cda": 0.0,
            "cla_front": 0.0,
            "cla_rear": 0.0,
            "tyre_rolling_law": law,
            **old,
        },
        stop_time=1.6,
        output=["vehicle_speed"],
        step_size=0.01,
    )
    k, k0, k1 = (int(np.argmin(np.abs(rv["time"] - t))) for t in (0.24, 0.8, 1.5))
    v_ref, v = rv["speed"], ra["vehicle_speed"]
    ramp = (v[k] - v_ref[k]) / v_ref[k]
    gain = ((v[k1] - v[k0]) - (v_ref[k1] - v_ref[k0])) / (v_ref[k1] - v_ref[k0])
    if law == 1.0:
        assert abs(ramp) < clutch_ramp and abs(gain) < traction
    else:
        assert ramp < -clutch_ramp and gain < -traction


def _reach(time, speed, target):
    """Time [s] the speed first reaches ``target`` (linear between samples)."""
    k = int(np.nonzero(speed >= target)[0][0])
    return float(time[k - 1] + (target - speed[k - 1]) / (speed[k] - speed[k - 1]) * (time[k] - time[k - 1]))


def _upshift_speeds(speed, gear):
    return [float(speed[i]) for i in range(1, len(gear)) if gear[i] > gear[i - 1]]


def test_launch_and_upshifts_match_the_acceleration_experiment_with_the_body_pitch(car):
    """From standstill, as the stages run them (aero on: the vehicle FMU's map, the acceleration FMU's
    constants at the static ride heights), the acceleration FMU with the sprung body's pitch
    (``body_pitch = 1``, as built) reaches 18 km/h (the launch end) within 1 ms of the vehicle FMU
    (measured 0.1 ms), shifts at its speeds within 0.05 km/h (0.01) and pitches by the same angle
    at 1 s within 3 % (-1.34 mrad both); without the pitch (the driven axle's load quasi-static) it
    is more than 8 ms late at 18 km/h (11.8 ms): the pitch inertia keeps the driven axle loaded
    through the launch's slip overshoot."""
    from carparam.manoeuvres.cases import acceleration_case
    from carparam.stages.reference_manoeuvres import manoeuvre_inputs

    mi = manoeuvre_inputs(car["car"])
    case = acceleration_case(mi.mapping, mi.options)
    stop = 3.6  # past the second upshift (120 km/h)
    rv = simulate_fmu(
        car["fmu"],
        start_values=dict(case.start_values or {}),
        stop_time=stop,
        output=["vx", "gear", "pitch_angle"],
        step_size=0.001,
    )
    fmu = car["car"].experiments["acceleration"]["fmu"]
    runs = {
        pitch: simulate_fmu(
            fmu,
            start_values={"standing_start": 1.0, "body_pitch": pitch},
            stop_time=stop,
            output=["vehicle_speed", "gear", "pitch_angle"],
            step_size=0.001,
        )
        for pitch in (1.0, 0.0)
    }
    t_ref = _reach(rv["time"], rv["vx"], 5.0)
    ra = runs[1.0]
    assert abs(_reach(ra["time"], ra["vehicle_speed"], 5.0) - t_ref) < 1e-3
    assert _reach(runs[0.0]["time"], runs[0.0]["vehicle_speed"], 5.0) - t_ref > 8e-3
    shifts_ref, shifts = _upshift_speeds(rv["vx"], rv["gear"]), _upshift_speeds(ra["vehicle_speed"], ra["gear"])
    assert len(shifts_ref) == len(shifts) == 2
    np.testing.assert_allclose(shifts, shifts_ref, atol=0.05 / 3.6)
    k1 = int(np.argmin(np.abs(rv["time"] - 1.0)))
    d_ref, d = rv["pitch_angle"][k1] - rv["pitch_angle"][0], ra["pitch_angle"][k1] - ra["pitch_angle"][0]
    assert d_ref < -1e-3
    assert abs(d - d_ref) < 0.03 * abs(d_ref)


def test_acceleration_fmu_at_rest_carries_the_weight_on_its_axles(car):
    """Standing start at t = 0 (after the vertical settling): the axle loads add up to the car's
    weight and split by the CoG found by hand from the XML's parts (sprung parts, unsprung masses at
    the wheel centres), to 1 N; the body pitch with the static sag of each axle's springs."""
    v = car["vehicle"]
    r = simulate_fmu(
        car["car"].experiments["acceleration"]["fmu"],
        start_values={"standing_start": 1.0, "launch_clutch_time": 100.0},
        stop_time=0.002,
        output=["front_axle_load", "rear_axle_load", "vehicle_speed"],
        step_size=0.001,
    )
    parts = [(v[f"{p}.mass"], v[f"{p}.cog_x"]) for p in ("chassis", "driver", "ballast")]
    parts += [(2.0 * v[f"{a}.unsprung_mass"], v[f"{a}.wheel_centre_x"]) for a in ("front", "rear")]
    mass = sum(m for m, _ in parts)
    x = sum(m * xp for m, xp in parts) / mass - v["front.wheel_centre_x"]
    wheelbase = v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]
    assert abs(r["vehicle_speed"][0]) < 1e-9
    assert abs(r["front_axle_load"][0] + r["rear_axle_load"][0] - mass * G) < 1.0
    assert abs(r["rear_axle_load"][0] - mass * G * x / wheelbase) < 1.0


@pytest.mark.parametrize(
    "start, message",
    [
        ({"tyre_rolling_law": 0.0}, "body_pitch = 1 with tyre_rolling_law = 0; expected tyre_rolling_law = 1"),
        (
            {"sprung_mass": 500.0},
            "sprung_mass \\+ unsprung_mass_front \\+ unsprung_mass_rear = 586 kg; expected mass = 673 kg",
        ),
    ],
)
def test_acceleration_fmu_refuses_a_body_pitch_it_cannot_model(car, start, message):
    """The pitch needs the tyres' vertical law, and its masses must add up to the car's."""
    from carparam.errors import FmuError

    with pytest.raises(FmuError, match=message):
        simulate_fmu(
            car["car"].experiments["acceleration"]["fmu"],
            start_values=start,
            stop_time=0.01,
            output=["vehicle_speed"],
            step_size=0.001,
        )


def test_brake_torque_is_the_braking_stages_at_the_same_line_pressure(car):
    """At one line pressure and bias, the FMU's wheel brake torques are the braking stage's axle torques
    (2 BB p A R mu, thesis sec. 4.2) split over the two wheels: the two sides share one convention."""
    from carparam.stages.braking import BrakeAxle, compute_braking_parameters

    v = car["vehicle"]
    p, bb = 3.0e6, 0.6
    s, _ = _final(
        car["fmu"],
        {"initial_speed": 60.0, "driveline_mode": 0, "speed_control": 0, "brake_pressure": p, "brake_bias_front": bb},
        0.3,
        [f"brake_torque_{w}" for w in WHEELS] + ["speed"],
    )
    axles = {
        a: BrakeAxle(v[f"{a}.brake_piston_area"], v[f"{a}.brake_effective_radius"], v[f"{a}.brake_pad_friction"])
        for a in ("front", "rear")
    }
    stage = compute_braking_parameters(axles["front"], axles["rear"], max_pressure_pa=p, brake_bias_front=bb)
    assert s["speed"] > 40.0  # wheels still turning: the full torque acts
    for axle, (left, right) in (("front", ("fl", "fr")), ("rear", ("rl", "rr"))):
        expected = stage.parameters[f"max_brake_torque_{axle}"].value
        assert abs(s[f"brake_torque_{left}"] + s[f"brake_torque_{right}"] - expected) / expected < 1e-9


def test_consistency_switches_hold_camber_and_steer_at_their_static_values(car):
    """camber_kinematics = 0: every tyre at the XML's static camber whatever the roll and travel;
    steer_kinematics = 0: the rear wheels (no rack) keep zero steer however they travel."""
    v = car["vehicle"]
    sv = {
        "initial_speed": 30.0,
        "driveline_mode": 2,
        "speed_control": 1,
        "speed_target": 30.0,
        "steer_mode": 1,
        "steer_ramp_start": 0.5,
        "steer_ramp_rate": 0.1,
        "camber_kinematics": 0,
        "steer_kinematics": 0,
    }
    _, r = _final(car["fmu"], sv, 4.0, PER_WHEEL + ["roll_angle"])
    assert np.max(np.abs(r["roll_angle"])) > 0.002 and np.max(np.abs(r["travel_rr"])) > 1e-3  # it did roll
    for w in WHEELS:
        static = v["front.static_camber" if w[0] == "f" else "rear.static_camber"]
        np.testing.assert_allclose(r[f"inclination_{w}"], -static, atol=1e-12)
    for w in ("rl", "rr"):
        np.testing.assert_allclose(r[f"steer_{w}"], r[f"steer_{w}"][0], atol=1e-12)
    # with the kinematics on, the same run moves the camber
    sv.update(camber_kinematics=1, steer_kinematics=1)
    _, r1 = _final(car["fmu"], sv, 4.0, PER_WHEEL + ["roll_angle"])
    assert np.ptp(r1["inclination_fr"]) > 1e-3


def test_hybrid_motor_adds_min_of_torque_and_power_limit_at_the_differential(car):
    """Motor on (start values as the hybrid car's build sets them): drive torque minus the engine's
    share is min(T_max, P_max / w_diff), the power limit checked at two speeds; off by default."""
    v = car["vehicle"]
    eta, n6 = v["drivetrain.efficiency"], None
    out = ["motor_torque", "drive_torque", "engine_torque", "omega_rl", "omega_rr", "gear", "clutch_engagement"]
    for speed, t_max, p_max in ((30.0, 800.0, 120e3), (60.0, 800.0, 120e3), (60.0, 300.0, 120e3)):
        s, _ = _final(
            car["fmu"],
            {
                "initial_speed": speed,
                "driveline_mode": 1,
                "speed_control": 0,
                "throttle": 1.0,
                "steer_mode": 0,
                "hybrid_enabled": 1,
                "motor_torque_max_wheel": t_max,
                "motor_power_max": p_max,
                "tc_slip_target": 0.3,  # the traction control stays out of the way
            },
            0.2,
            out,
        )
        w = 0.5 * (s["omega_rl"] + s["omega_rr"])
        expected = min(t_max, p_max / w)
        assert s["motor_torque"] == pytest.approx(expected, rel=1e-9)
        if s["clutch_engagement"] >= 1.0:  # locked: the drive torque is engine + motor (less inertia)
            n6 = v["drivetrain.gear_ratios"][int(s["gear"]) - 1] * v["drivetrain.final_drive"]
            assert s["drive_torque"] > eta * n6 * s["engine_torque"] * 0.9 + 0.9 * expected
    s, _ = _final(
        car["fmu"],
        {"initial_speed": 30.0, "driveline_mode": 1, "speed_control": 0, "throttle": 1.0, "steer_mode": 0},
        0.2,
        out,
    )
    assert s["motor_torque"] == 0.0


def test_launch_hands_over_to_traction_control_without_a_torque_dip(car):
    """At the launch clutch's lock-up the engine torque carries on (bumpless); with the old handover
    (launch_tc_bumpless = 0) the traction-control factor drops the engine torque by about half."""
    base = {"initial_speed": 0.0, "driveline_mode": 1, "speed_control": 1, "speed_target": 200.0, "steer_mode": 0}
    out = ["engine_torque", "clutch_engagement"]
    drops = {}
    for bumpless in (1.0, 0.0):
        r = simulate_fmu(
            car["fmu"], start_values={**base, "launch_tc_bumpless": bumpless}, stop_time=2.5, output=out, step_size=0.01
        )
        lock = int(np.nonzero(r["clutch_engagement"] >= 1.0)[0][0])
        before = r["engine_torque"][lock - 1]
        drops[bumpless] = (before - r["engine_torque"][lock : lock + 20].min()) / before
    assert drops[1.0] < 0.05
    assert drops[0.0] > 0.3


def test_an_fmus_message_reaches_its_own_run_after_another_fmu_was_opened(car):
    """fmpy's logger proxy forwards to one global logger: with it shared, the acceleration FMU's
    refusal, reused after the aero-map FMU was opened in the same process, arrived as a bare
    'fmi2ExitInitializationMode failed' (its text went to the other FMU's instance)."""
    from carparam.errors import FmuError

    exps = car["car"].experiments
    acc, aero = exps["acceleration"]["fmu"], exps["aero_map"]["fmu"]
    simulate_fmu(acc, start_values={}, stop_time=0.01, output=["vehicle_speed"], step_size=0.001)
    out = [v.name for v in read_model_description(str(aero)).modelVariables if v.causality == "output"][:1]
    simulate_fmu(aero, start_values={}, stop_time=0.01, output=out, step_size=0.001)
    with pytest.raises(FmuError, match="body_pitch = 1 with tyre_rolling_law = 0; expected tyre_rolling_law = 1"):
        simulate_fmu(
            acc, start_values={"tyre_rolling_law": 0.0}, stop_time=0.01, output=["vehicle_speed"], step_size=0.001
        )
