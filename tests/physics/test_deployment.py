"""A hybrid's energy budget on the QSS lap against hand calculations and its two limits."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from synthetic_car import synthetic_parameters

from carparam.errors import StageError, VehicleParameterError
from carparam.io.vehicle import read_vehicle
from carparam.laptime.deployment import (
    budgeted_lap,
    deploy_lap,
    engine_only_model,
    motor_energy_on_lap,
    motor_segment_energy_j,
)
from carparam.laptime.layout import CARPARAM_PARK, centre_line_csv
from carparam.laptime.qss import LapTables, simulate_lap
from carparam.laptime.track import parse_track
from carparam.model import DoubleTrackModel, ModelOptions, build_envelope
from carparam.model.parameters import HybridMotor
from carparam.model.solvers import GGVEnvelope

GRID = {"n_speeds": 20, "n_directions": 36}
MOTOR = HybridMotor(max_torque_nm=400.0, max_power_w=60e3, energy_max_j=1.0e6, speed_min_m_s=0.0, speed_max_m_s=100.0)


def _flat_envelope(a_drive: float, top: float, *, a_brake: float = 12.0, ay_top: float = 30.0) -> GGVEnvelope:
    """Drive ``a_drive`` and braking ``a_brake`` [m/s2] at every ay up to 98 % of ``ay_top``, at every speed."""
    v = np.linspace(5.0, top, 18)
    th = 2 * np.pi * np.arange(36) / 36
    ax = np.where(np.cos(th) > 1e-9, a_drive, np.where(np.cos(th) < -1e-9, -a_brake, 0.0))
    ay = ay_top * np.sin(th)
    return GGVEnvelope(v, th, np.tile(ax, (len(v), 1)), np.tile(ay, (len(v), 1)), top)


def _circle(radius: float, n: int):
    th = 2 * np.pi * np.arange(n) / n
    rows = [f"{radius * math.cos(t):.6f},{radius * math.sin(t):.6f},5,5" for t in th]
    return parse_track("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n", name=f"circle R{radius:g}")


def test_budget_runs_out_where_the_hand_calculation_says():
    # standing start on a near-straight (R = 3 km: ay < 7 % of the envelope's, where its drive boundary
    # is flat): 8 m/s2 with the motor, 5 m/s2 without; the motor pushes with a constant 2 kN, so the
    # energy used by distance s is F s and a 0.8 MJ budget runs out at s_B = 400 m, at
    # v_B = sqrt(2 a_on s_B) = 80 m/s; beyond it v^2 = v_B^2 + 2 a_off (s - s_B)
    a_on, a_off, force, budget = 8.0, 5.0, 2000.0, 0.8e6
    track = _circle(3000.0, 6000)
    on, off = LapTables.from_envelope(_flat_envelope(a_on, 95.0)), LapTables.from_envelope(_flat_envelope(a_off, 95.0))
    ds = track.length_m / len(track.s_m)

    def energy(lap):  # the motor's constant force over each accelerating segment
        return np.where(lap.ax_m_s2 > 0, force * ds, 0.0)

    d = deploy_lap(on, off, track, budget, energy, standing_start=True)
    s_b = budget / force
    k = int(np.searchsorted(track.s_m, s_b - 1e-9))
    assert d.spent_at_m == pytest.approx(track.s_m[k])
    assert d.spent_at_m is not None and 0.0 <= d.spent_at_m - s_b < ds
    assert d.energy_used_j == pytest.approx(force * track.s_m[k], rel=1e-12)
    v = d.lap.speed_m_s
    assert v[k] == pytest.approx(math.sqrt(2 * a_on * track.s_m[k]), rel=1e-9)
    assert v[k] == pytest.approx(80.0, abs=0.15)
    j = int(np.searchsorted(track.s_m, 500.0))
    expect = math.sqrt(2 * a_on * track.s_m[k] + 2 * a_off * (track.s_m[j] - track.s_m[k]))
    assert v[j] == pytest.approx(expect, rel=1e-9)
    assert v[j] == pytest.approx(math.sqrt(7400.0), abs=0.1)


@pytest.fixture(scope="module")
def cars():
    """The synthetic car, and the same car with a motor added to its traction curve."""
    p = synthetic_parameters()
    w0 = p.traction_wheel_speed_rad_s
    # the curve on its own speeds plus the motor's corner P / T, so that it holds the motor exactly
    w = np.unique(np.append(w0, MOTOR.max_power_w / MOTOR.max_torque_nm))
    t = np.interp(w, w0, p.traction_wheel_torque_nm) + MOTOR.torque_nm(w, w * p.rolling_radius_rear_m)
    hybrid = dataclasses.replace(p, traction_wheel_speed_rad_s=w, traction_wheel_torque_nm=t, motor=MOTOR)
    return DoubleTrackModel(p, ModelOptions()), DoubleTrackModel(hybrid, ModelOptions())


@pytest.fixture(scope="module")
def park():
    return parse_track(centre_line_csv(CARPARAM_PARK), name="carparam park")


@pytest.fixture(scope="module")
def envelopes(cars):
    base, hybrid = cars
    return build_envelope(base, **GRID), build_envelope(hybrid, **GRID)


def _with_budget(model, budget_j):
    p = model.params
    return DoubleTrackModel(
        dataclasses.replace(p, motor=dataclasses.replace(p.motor, energy_max_j=budget_j)), model.options
    )


def test_budget_zero_is_the_motorless_car(cars, envelopes, park):
    base, hybrid = cars
    d = budgeted_lap(_with_budget(hybrid, 0.0), envelopes[1], park, **GRID)
    assert d is not None  # a car with a motor
    plain = simulate_lap(envelopes[0], park)
    assert d.energy_used_j == 0.0 and d.spent_at_m == 0.0
    assert d.lap.lap_time_s == pytest.approx(plain.lap_time_s, rel=1e-9)
    np.testing.assert_allclose(d.lap.speed_m_s, plain.speed_m_s, rtol=1e-7)


def test_unlimited_budget_is_the_lap_without_one(cars, envelopes, park):
    _, hybrid = cars
    d = budgeted_lap(_with_budget(hybrid, 1e9), envelopes[1], park, **GRID)
    assert d is not None  # a car with a motor
    plain = simulate_lap(envelopes[1], park)
    assert d.spent_at_m is None and d.passes == 1
    assert d.lap.lap_time_s == plain.lap_time_s
    np.testing.assert_array_equal(d.lap.speed_m_s, plain.speed_m_s)
    assert d.energy_used_j == pytest.approx(float(np.sum(motor_segment_energy_j(hybrid, plain))))


def test_a_budget_in_between_runs_out_on_the_lap(cars, envelopes, park):
    base, hybrid = cars
    full = simulate_lap(envelopes[1], park)
    used = float(np.sum(motor_segment_energy_j(hybrid, full)))
    model = _with_budget(hybrid, 0.5 * used)
    d = budgeted_lap(model, envelopes[1], park, **GRID)
    assert d is not None  # a car with a motor
    assert d.spent_at_m is not None and 0.0 < d.spent_at_m < park.length_m
    assert d.energy_used_j == pytest.approx(0.5 * used, rel=0.01)  # within the last segment's energy
    assert full.lap_time_s < d.lap.lap_time_s < simulate_lap(envelopes[0], park).lap_time_s
    # before the point the budget runs out the lap is the motor's (outside braking zones reaching back)
    assert motor_energy_on_lap(model, d.lap) == pytest.approx((d.energy_used_j, d.spent_at_m))


def test_engine_only_curve_takes_the_motor_off(cars):
    base, hybrid = cars
    engine = engine_only_model(hybrid)
    w = np.linspace(5.0, float(base.params.traction_wheel_speed_rad_s[-1]) * 0.99, 500)
    ours = np.interp(w, engine.params.traction_wheel_speed_rad_s, engine.params.traction_wheel_torque_nm)
    theirs = np.interp(w, base.params.traction_wheel_speed_rad_s, base.params.traction_wheel_torque_nm)
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-6)
    assert engine.params.motor is None


def test_full_throttle_above_the_corner_uses_the_motors_power(cars, envelopes, park):
    # above w = P / T the motor is power-limited: at full throttle dE = P dt per segment
    _, hybrid = cars
    lap = simulate_lap(envelopes[1], park)
    e = motor_segment_energy_j(hybrid, lap)
    st = hybrid.state(lap.speed_m_s, lap.ax_m_s2, lap.ay_m_s2)
    w = lap.speed_m_s * (1 + st.drive_slip_ratio) / hybrid.params.rolling_radius_rear_m
    full = (st.power_usage > 0.999) & (w > 1.01 * MOTOR.max_power_w / MOTOR.max_torque_nm)
    assert full.sum() > 50
    dt = np.diff(np.append(lap.time_s, lap.lap_time_s))
    np.testing.assert_allclose(e[full], MOTOR.max_power_w * dt[full] * st.power_usage[full], rtol=1e-9)
    assert np.all(e >= 0)


def test_negative_budget_is_refused(park):
    t = LapTables.from_envelope(_flat_envelope(5.0, 90.0))
    with pytest.raises(StageError, match=r"motor energy budget -1\.0 J; expected a finite budget >= 0 J"):
        deploy_lap(t, t, park, -1.0, lambda lap: np.zeros(len(lap.s_m)))


REPO = Path(__file__).resolve().parents[2]
F3 = REPO / "data" / "cars" / "f3-ref"


def test_a_motor_without_its_budget_is_one_clear_error(tmp_path):
    motor = {"hybrid.motor_max_torque": 800.0, "hybrid.motor_max_power": 120e3}
    with pytest.raises(VehicleParameterError) as exc:
        read_vehicle(_without_deployment_rule(tmp_path), F3 / "mappings" / "vehicle.toml", motor)
    text = str(exc.value)
    assert "hybrid.motor_energy_max missing: the car has a motor (hybrid.motor_max_torque = 800 N.m" in text
    assert "hybrid.motor_speed_min missing" in text and "hybrid.motor_speed_max missing" in text


def test_a_negative_budget_or_an_empty_window_is_refused():
    bad = {
        "hybrid.motor_max_torque": 800.0,
        "hybrid.motor_max_power": 120e3,
        "hybrid.motor_energy_max": -4e6,
        "hybrid.motor_speed_min": 50.0,
        "hybrid.motor_speed_max": 20.0,
    }
    with pytest.raises(VehicleParameterError) as exc:
        read_vehicle(F3 / "vehicle.xml", F3 / "mappings" / "vehicle.toml", bad)
    text = str(exc.value)
    assert "override hybrid.motor_energy_max = -4000000.0 J; expected 0 .. 1e+09 J" in text
    assert "hybrid.motor_speed_min = 50 m/s, hybrid.motor_speed_max = 20 m/s; expected min < max" in text


def _without_deployment_rule(tmp_path) -> Path:
    """f3-ref's vehicle XML without the motor's budget and window elements."""
    text = (F3 / "vehicle.xml").read_text()
    for tag in ("motor_energy_max", "motor_speed_min", "motor_speed_max"):
        start = text.index(f"<{tag} ")
        text = text[:start] + text[text.index(f"</{tag}>", start) + len(f"</{tag}>") :]
    (tmp_path / "vehicle.xml").write_text(text)
    return tmp_path / "vehicle.xml"


def test_no_motor_needs_no_budget(tmp_path):
    # f3-ref writes a rule for the motor it does not have; without the elements it reads as well
    v = read_vehicle(F3 / "vehicle.xml", F3 / "mappings" / "vehicle.toml")
    assert v["hybrid.motor_energy_max"] == 0.0 and v["hybrid.motor_speed_max"] == pytest.approx(100.0)
    v = read_vehicle(_without_deployment_rule(tmp_path), F3 / "mappings" / "vehicle.toml")
    assert v.get("hybrid.motor_energy_max") is None and v["hybrid.motor_max_power"] == 0.0


def _workbook(folder: Path, motor: dict | None) -> Path:
    import json

    from synthetic_car import synthetic_doc, synthetic_network

    folder.mkdir(parents=True)
    doc = synthetic_doc()
    for key, (value, unit) in (motor or {}).items():
        doc["stages"]["engine"][key] = {"value": value, "unit": unit}
    (folder / "parameters.json").write_text(json.dumps(doc))
    synthetic_network().save(folder / "aero_nn.json")
    return folder


def _motor_keys(budget_j: float) -> dict:
    # the synthetic workbook's flat traction curve holds this motor's share: the budget alone is new
    return {
        "motor_max_torque": (400.0, "N.m"),
        "motor_max_power": (60e3, "W"),
        "motor_energy_max": (budget_j, "J"),
        "motor_speed_min": (0.0, "m/s"),
        "motor_speed_max": (100.0, "m/s"),
    }


def test_the_lap_command_honours_the_workbooks_budget_and_reports_its_energy(tmp_path):
    import json

    from carparam.laptime.pipeline import LapOptions, run_laptime

    track, fast = (
        REPO / "data" / "tracks" / "carparam_park.csv",
        LapOptions(spacing_m=5.0, n_speeds=12, n_directions=24),
    )
    plain = run_laptime(_workbook(tmp_path / "plain", None), track, fast)
    unlimited = run_laptime(_workbook(tmp_path / "unlimited", _motor_keys(1e9)), track, fast)
    assert unlimited.lap.lap_time_s == plain.lap.lap_time_s
    folder = _workbook(tmp_path / "budget", _motor_keys(0.4e6))
    budget = run_laptime(folder, track, fast)
    assert budget.lap.lap_time_s > plain.lap.lap_time_s
    e = json.loads((folder / "laptime" / "carparam_park" / "summary.json").read_text())["energy"]
    assert e["motor_energy_max"] == 0.4e6 and 0.0 < e["motor_spent_at"] < budget.track.length_m
    assert 0.4e6 <= e["motor_energy"] < 0.4e6 * 1.02  # the last segment before the point may overshoot
    assert e["motor_units"] == {"motor_energy": "J", "motor_energy_max": "J", "motor_spent_at": "m"}


def test_a_partial_motor_in_the_workbook_is_one_error(tmp_path):
    from carparam.laptime.pipeline import load_model

    keys = _motor_keys(1e6)
    del keys["motor_energy_max"]
    with pytest.raises(StageError, match=r"stages.engine has motor_max_torque, .* but not motor_energy_max"):
        load_model(_workbook(tmp_path / "partial", keys))
    keys = _motor_keys(-5.0)
    with pytest.raises(StageError, match=r"motor_energy_max = -5\.0"):
        load_model(_workbook(tmp_path / "negative", keys))


def test_the_engine_stage_publishes_the_hybrids_motor_and_budget():
    from carparam.stages.engine import motor_parameters

    hybrid = read_vehicle(
        F3 / "vehicle.xml",
        F3 / "mappings" / "vehicle.toml",
        {
            "hybrid.motor_max_torque": 800.0,
            "hybrid.motor_max_power": 120e3,
            "hybrid.motor_energy_max": 4e6,
            "hybrid.motor_speed_min": 0.0,
            "hybrid.motor_speed_max": 100.0,
        },
    )
    got = {k: (p.value, p.unit) for k, p in motor_parameters(hybrid, "vehicle XML").items()}
    assert got == {
        "motor_max_torque": (800.0, "N.m"),
        "motor_max_power": (120e3, "W"),
        "motor_energy_max": (4e6, "J"),
        "motor_speed_min": (0.0, "m/s"),
        "motor_speed_max": (100.0, "m/s"),
    }
    assert motor_parameters(read_vehicle(F3 / "vehicle.xml", F3 / "mappings" / "vehicle.toml"), "vehicle XML") == {}


def test_part_load_throttle_carries_the_engines_closed_throttle_drag(cars):
    # engine torque linear in throttle from T_0 = -100 N m (drag) to full load; the motor at thr T_m:
    # a drive of u T_c needs thr = (u T_c - T_0) / (T_c - T_0): u = 0.5 on the flat 1800 N m + motor curve
    from carparam.laptime.deployment import part_load_throttle

    _, hybrid = cars
    p = hybrid.params
    w = np.array([50.0, 200.0, 200.0, 200.0, 200.0])
    u = np.array([0.5, 0.5, 1.0, 0.0, 0.25])
    drag = dataclasses.replace(p.motor, drag_wheel_speed_rad_s=(0.0, 1000.0), drag_wheel_torque_nm=(-100.0, -100.0))
    with_drag = DoubleTrackModel(dataclasses.replace(p, motor=drag), hybrid.options)
    t_c = np.interp(w, p.traction_wheel_speed_rad_s, p.traction_wheel_torque_nm)
    np.testing.assert_allclose(t_c, 1800.0 + MOTOR.torque_nm(w, w * p.rolling_radius_rear_m), rtol=1e-4)  # linear
    expect = np.where(u > 0, (u * t_c + 100.0) / (t_c + 100.0), 0.0)
    np.testing.assert_allclose(part_load_throttle(with_drag, u, w), expect, rtol=1e-12)
    assert part_load_throttle(with_drag, u, w)[2] == 1.0 and part_load_throttle(with_drag, u, w)[3] == 0.0
    np.testing.assert_array_equal(part_load_throttle(hybrid, u, w), u)  # no drag curve: the usage itself


def test_the_engine_stage_publishes_the_closed_throttle_drag_of_the_map():
    # the reference map's throttle-0 column through the envelope's gear: eta N_g T_e(w N_g, 0)
    from carparam.stages.engine import closed_throttle_wheel_torque, envelope_from_vehicle

    v = read_vehicle(F3 / "vehicle.xml", F3 / "mappings" / "vehicle.toml")
    env = envelope_from_vehicle(v)
    drag = closed_throttle_wheel_torque(v, env)
    assert drag is not None and np.all(drag < 0)
    i = len(env.wheel_speed) // 2
    g = int(env.gear[i])
    n = v["drivetrain.gear_ratios"][g - 1] * v["drivetrain.final_drive"] * v["drivetrain.primary_ratio"]
    rpm = env.wheel_speed[i] * n * 60.0 / (2.0 * math.pi)
    t0 = np.interp(rpm, np.asarray(v["engine.speed"]) * 60.0 / (2.0 * math.pi), np.asarray(v["engine.torque"])[:, 0])
    assert drag[i] == pytest.approx(v["drivetrain.efficiency"] * n * t0, rel=1e-12)
