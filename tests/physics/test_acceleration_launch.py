"""Standing start: the launch end of the acceleration experiment (carparam.stages.acceleration), the model's
standing start from it (carparam.model) and the reference FMU's launch control."""

from __future__ import annotations

import dataclasses
import math
import shutil

import numpy as np
import pytest
from numpy.testing import assert_allclose
from synthetic_car import R_ROLL, synthetic_doc, synthetic_network, synthetic_parameters

from carparam.errors import InputFileError, StageError
from carparam.model import DoubleTrackModel, LaunchPhase, ModelOptions, parse_model_parameters, solve_acceleration
from carparam.stages.acceleration import AccelerationOptions, find_launch_end, plot_standing_start

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C compiler")

DT = 1e-3
TARGET = 0.08


def synthetic_launch(t_lock=2.0, settle=True):
    """A standing start with a known answer: slip ramps to 0.5 at 0.26 s, then (settle) decays as
    0.08 + 0.42 exp(-(t - 0.26) / 0.05) while the clutch slips; the clutch locks at t_lock, after which
    the slip is 0.07. Speed v = 10 t [m/s], distance 5 t^2 [m]."""
    t = np.arange(0.0, 3.0 + DT / 2, DT)
    k = np.where(t < 0.26, 0.5 * t / 0.26, TARGET + 0.42 * np.exp(-(t - 0.26) / 0.05))
    if not settle:  # the slip stays 0.02 above the target until the lock-up
        k = np.where(t < 0.26, k, TARGET + 0.02 + 0.4 * np.exp(-(t - 0.26) / 0.05))
    locked = (t >= t_lock).astype(float)
    k = np.where(locked > 0, 0.07, k)
    return t, 10.0 * t, 5.0 * t**2, k, locked


def test_launch_ends_when_the_slip_has_settled_at_the_target():
    t, v, x, k, locked = synthetic_launch()
    end = find_launch_end(t, v, x, k, locked, slip_target=TARGET, slip_band=0.005, hold_s=0.1)
    # 0.42 exp(-(t - 0.26) / 0.05) = 0.005  ->  t = 0.26 + 0.05 ln(84), the next sample on the 1 ms grid
    t_exact = 0.26 + 0.05 * math.log(84.0)
    assert end.reason == "slip settled"
    assert t_exact <= end.time_s < t_exact + DT
    assert_allclose(end.speed_m_s, 10.0 * end.time_s, rtol=1e-12)
    assert_allclose(end.distance_m, 5.0 * end.time_s**2, rtol=1e-12)


def test_launch_ends_at_lock_up_when_the_slip_does_not_settle_before():
    t, v, x, k, locked = synthetic_launch(t_lock=1.5, settle=False)
    end = find_launch_end(t, v, x, k, locked, slip_target=TARGET, slip_band=0.005, hold_s=0.1)
    assert end.reason == "clutch locked"
    assert_allclose(end.time_s, 1.5, atol=DT / 2)
    assert_allclose((end.speed_m_s, end.distance_m), (15.0, 11.25), rtol=1e-9)
    # a hold longer than the settled stretch before the lock-up: the lock-up decides
    t, v, x, k, locked = synthetic_launch(t_lock=0.55)
    assert find_launch_end(t, v, x, k, locked, slip_target=TARGET, hold_s=0.1).reason == "clutch locked"


def test_launch_end_errors():
    t, v, x, k, locked = synthetic_launch()
    with pytest.raises(StageError, match="expected a start from standstill"):
        find_launch_end(t, v + 1.0, x, k, locked, slip_target=TARGET)
    with pytest.raises(StageError, match="the launch does not end"):
        find_launch_end(t, v, x, np.full(t.size, 0.3), np.zeros(t.size), slip_target=TARGET)
    with pytest.raises(InputFileError, match=r"launch_slip_target = 1\.2; expected a slip ratio"):
        find_launch_end(t, v, x, k, locked, slip_target=1.2)
    with pytest.raises(ValueError, match="standing_start = true needs launch_slip_target"):
        AccelerationOptions(standing_start=True)
    opts = AccelerationOptions(standing_start=True, launch_slip_target=0.08, start_speed_m_s=35.0)
    assert opts.run_options(standing_start=True)["standing_start"] == 1.0
    assert opts.run_options()["standing_start"] == 0.0
    assert "standing_start" not in opts.filter_options()


def test_standing_start_figure(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    t, v, x, k, locked = synthetic_launch()
    end = find_launch_end(t, v, x, k, locked, slip_target=TARGET)
    assert plot_standing_start(t, v, end, tmp_path / "s.png").stat().st_size > 1000


# ----------------------------------------------------------------------------- the model


def _model(launch=None):
    p = synthetic_parameters()
    if launch is not None:
        p = dataclasses.replace(p, launch=launch)
    return DoubleTrackModel(p, ModelOptions())


def test_model_standing_start_begins_at_the_measured_launch_end():
    """t(v) = t_L + t_quasi-steady(v_L -> v): the run with a launch equals a run without it started at
    v_L, shifted by t_L (and its distance by s_L)."""
    launch = LaunchPhase(time_s=0.5, speed_m_s=6.0, distance_m=1.4)
    with_launch = solve_acceleration(_model(launch), start_speed_m_s=0.0)
    from_vl = solve_acceleration(_model(), start_speed_m_s=6.0)
    assert with_launch.time_s[0] == 0.0 and with_launch.speed_m_s[0] == 0.0
    assert_allclose(with_launch.time_s[1:], 0.5 + from_vl.time_s, rtol=0, atol=1e-9)
    assert_allclose(with_launch.speed_m_s[1:], from_vl.speed_m_s, rtol=0, atol=0)
    assert_allclose(with_launch.distance_m[1:], 1.4 + from_vl.distance_m, rtol=0, atol=1e-9)
    for v in (20.0, 40.0, 60.0):
        assert_allclose(with_launch.time_to_speed(v), 0.5 + from_vl.time_to_speed(v), atol=1e-9)
    # below v_L the launch's chord: mean acceleration v_L / t_L
    assert_allclose(with_launch.time_to_speed(3.0), 0.25, atol=1e-12)
    # a rolling start ignores the launch
    rolling = solve_acceleration(_model(launch), start_speed_m_s=6.0)
    assert_allclose(rolling.time_s, from_vl.time_s, atol=0)


def _doc_with_launch(**keys):
    doc = synthetic_doc()
    units = {"launch_time": "s", "launch_speed": "m/s", "launch_distance": "m"}
    doc["stages"]["acceleration"] = {k: {"value": v, "unit": units[k]} for k, v in keys.items()}
    return doc


def test_workbook_launch_keys_are_read_and_checked():
    net = synthetic_network()
    p = parse_model_parameters(_doc_with_launch(launch_time=0.5, launch_speed=6.0, launch_distance=1.4), network=net)
    assert p.launch == LaunchPhase(0.5, 6.0, 1.4)
    none = parse_model_parameters(synthetic_doc(), network=net)
    assert none.launch is None
    assert any("no launch in the workbook" in a for a in none.assumptions)
    with pytest.raises(StageError, match=r"stages\.acceleration\.launch_time = -0\.1 s; expected >= 0"):
        parse_model_parameters(_doc_with_launch(launch_time=-0.1, launch_speed=6.0, launch_distance=1.4), network=net)
    # the synthetic car's first upshift: 100 rad/s x R_e
    first = 100.0 * R_ROLL
    with pytest.raises(StageError, match=r"stages\.acceleration\.launch_speed = 40\.0 m/s; expected below the first"):
        parse_model_parameters(_doc_with_launch(launch_time=2.0, launch_speed=40.0, launch_distance=40.0), network=net)
    assert 40.0 > first
    with pytest.raises(StageError, match=r"has launch_time, launch_speed but not launch_distance"):
        parse_model_parameters(_doc_with_launch(launch_time=0.5, launch_speed=6.0), network=net)
    doc = _doc_with_launch(launch_time=0.5, launch_speed=6.0, launch_distance=1.4)
    doc["stages"]["acceleration"]["standing_start_shift_speed"] = {"value": [25.0, 33.0], "unit": "m/s"}
    assert parse_model_parameters(doc, network=net).launch == LaunchPhase(0.5, 6.0, 1.4, (25.0, 33.0))
    doc["stages"]["acceleration"]["standing_start_shift_speed"]["value"] = [33.0, 25.0]
    with pytest.raises(StageError, match=r"standing_start_shift_speed = \[33\.0, 25\.0\] m/s; expected increasing"):
        parse_model_parameters(doc, network=net)


# ----------------------------------------------------------------------------- the reference FMU


@pytest.fixture(scope="module")
def acceleration_fmu(tmp_path_factory):
    pytest.importorskip("refcar.fmubuild")
    from refcar.acceleration import build_reference_fmu

    return build_reference_fmu(tmp_path_factory.mktemp("launch_fmu") / "acceleration.fmu")


def _run(path, **start):
    from carparam.fmu.simulate import simulate_fmu

    out = ["vehicle_speed", "slip_ratio", "clutch_locked", "launch_active", "traction_control", "gear", "distance"]
    return simulate_fmu(str(path), start_values=start, stop_time=8.0, step_size=1e-3, output=out)


def _time_between(r, v1, v2):
    """Time from the first crossing of v1 to the first crossing of v2 [s] (1 ms samples)."""
    t, v = r["time"], r["vehicle_speed"]
    assert v.max() > v2
    return float(t[np.argmax(v >= v2)] - t[np.argmax(v >= v1)])


@needs_gcc
def test_fmu_standing_start_with_an_instant_clutch_and_no_traction_control_approaches_the_rolling_run(
    acceleration_fmu,
):
    # grip not limiting (LMUX 3): without traction control the tyres do not spin up (with the
    # reference grip both runs spin their wheels, the standing start upshifting on the spinning wheels)
    grip = {"tyre_LMUX": 3.0}
    rolling = _run(acceleration_fmu, vehicle_speed_start=20.0, **grip)
    ideal = _run(acceleration_fmu, standing_start=1.0, launch_clutch_time=1e-4, tc_gain=0.0, **grip)
    assert ideal["vehicle_speed"][0] == 0.0 and ideal["launch_active"][0] == 1.0
    assert np.all(ideal["traction_control"] == 1.0)  # gain 0: the factor never leaves 1
    i_lock = int(np.argmax(ideal["clutch_locked"] > 0.5))
    assert ideal["vehicle_speed"][i_lock] < 20.0 and ideal["launch_active"][i_lock] == 0.0
    # past the launch both are the same car: the same time from 25 to 55 m/s (four upshifts)
    a, b = _time_between(rolling, 25.0, 55.0), _time_between(ideal, 25.0, 55.0)
    assert_allclose(b, a, rtol=2e-3)
    # the default launch (0.6 s clutch ramp, traction control at slip 0.08) holds the slip at the target
    launch = _run(acceleration_fmu, standing_start=1.0)
    slipping = (launch["time"] > 0.7) & (launch["launch_active"] > 0.5)
    assert slipping.sum() > 100
    assert_allclose(launch["slip_ratio"][slipping], 0.08, atol=0.005)
    assert np.all(np.diff(launch["gear"][launch["launch_active"] > 0.5]) == 0)  # no upshift in the launch


# ----------------------------------------------------------------------------- the standing start's upshifts


def _speed_from_torque(t, torque, per_nm: float) -> np.ndarray:
    """Speed [m/s] of a car whose acceleration is ``per_nm`` [m/s2 per N m] x the wheel torque, from 5 m/s."""
    return 5.0 + np.concatenate([[0.0], np.cumsum(0.5 * (torque[1:] + torque[:-1]) * per_nm * np.diff(t))])


def test_standing_start_shifts_speed_and_loss_of_a_known_interruption():
    """One upshift at t = 1.0 s, the car at the full curve (1000 N m, 10 m/s2) before it: the clutch
    opens 1.0 -> 1.1 s (no torque), closes, and the wheel torque is 50 % of the full curve for 0.2 s
    (the traction control's recovery), then full; the acceleration follows the torque. The request is
    the last closed sample (1.0 s); the loss 0.1 + 0.5 x 0.2 = 0.2 s, the upshift engine-limited."""
    from carparam.stages.acceleration import standing_start_shifts

    t = np.arange(0.0, 2.0 + DT / 2, DT)
    w = 50.0 + 10.0 * t
    full_w, full_t = np.array([0.0, 200.0]), np.array([1000.0, 1000.0])
    clutch = np.where((t > 1.0 + DT / 2) & (t < 1.1 - DT / 2), 0.0, 1.0)
    torque = np.where(clutch < 1.0, 0.0, np.where((t >= 1.1 - DT / 2) & (t < 1.3 - DT / 2), 500.0, 1000.0))
    gear = np.where(t < 1.05, 1.0, 2.0)
    v = _speed_from_torque(t, torque, 0.01)
    s = standing_start_shifts(t, v, w, torque, gear, clutch, full_w, full_t)
    assert_allclose(s.speed_m_s, [v[1000]], atol=1e-9)
    assert_allclose(s.loss_time_s, [0.2], atol=2 * DT)
    assert list(s.traction_limited) == [False]


def test_every_upshift_traction_or_engine_limited_publishes_its_drive_profile():
    """Two upshifts, the curve 1000 N m and 10 m/s2 per 1000 N m: before the first (request 1.0 s) the
    traction control holds 600 N m (traction-limited), before the second (2.0 s) the car drives the
    full curve (engine-limited). Each: clutch open 0.1 s (no torque), then 50 % of the drive before
    it for 0.1 s, then that drive. Both publish their profile, one block each in upshift order: 0 in
    the gap, 0.5 in the recovery; the grid ends with the longer window, at 0.2 s (the model reads 1
    after it); the losses 0.1 + 0.5 x 0.1 = 0.15 s."""
    from carparam.stages.acceleration import SHIFT_PROFILE_STEP_S, shift_profile_parameters, standing_start_shifts

    t = np.arange(0.0, 3.0 + DT / 2, DT)
    drive = np.where(t < 1.5, 600.0, 1000.0)
    gap = ((t > 1.0 + DT / 2) & (t < 1.1 - DT / 2)) | ((t > 2.0 + DT / 2) & (t < 2.1 - DT / 2))
    back = ((t >= 1.1 - DT / 2) & (t < 1.2 - DT / 2)) | ((t >= 2.1 - DT / 2) & (t < 2.2 - DT / 2))
    clutch = np.where(gap, 0.0, 1.0)
    torque = np.where(gap, 0.0, np.where(back, 0.5 * drive, drive))
    gear = np.where(t < 1.05, 1.0, np.where(t < 2.05, 2.0, 3.0))
    v = _speed_from_torque(t, torque, 0.01)
    full_w, full_t = np.array([0.0, 200.0]), np.array([1000.0, 1000.0])
    s = standing_start_shifts(t, v, 50.0 + 10.0 * t, torque, gear, clutch, full_w, full_t, np.full(t.size, 0.05))
    assert list(s.traction_limited) == [True, False]
    assert_allclose(s.loss_time_s, [0.15, 0.15], atol=3 * DT)
    params = shift_profile_parameters(s, "synthetic")
    tau = np.asarray(params["standing_start_shift_profile_time"].value)
    frac = np.asarray(params["standing_start_shift_drive_fraction"].value).reshape(2, -1)
    assert params["standing_start_shift_profile_time"].unit == "s"
    assert params["standing_start_shift_drive_fraction"].unit == "1"
    assert 0.2 - SHIFT_PROFILE_STEP_S < tau[-1] <= 0.2 + 2 * SHIFT_PROFILE_STEP_S
    for f in frac:  # the traction-limited and the engine-limited upshift alike
        assert_allclose(f[(tau > 0.005) & (tau < 0.095)], 0.0, atol=1e-9)
        assert_allclose(f[(tau > 0.105) & (tau < 0.195)], 0.5, atol=1e-9)
    assert shift_profile_parameters(dataclasses.replace(s, speed_m_s=np.zeros(0)), "synthetic") == {}


def test_a_traction_limited_upshift_is_measured_against_the_drive_before_its_request():
    """The traction control holds the wheel torque at 600 N m, 60 % of the full curve's 1000 N m, and
    the slip at 0.05 before the request (1.0 s); the acceleration is 10 m/s2 per 600 N m. The clutch
    is open 1.0 -> 1.1 s (no torque), the re-engagement spikes the torque to 900 N m and the slip to
    0.2 for 60 ms, the traction control's recovery holds 300 N m for 0.2 s, then 600 N m again. Against
    the acceleration before the request: the profile 0 for 0.1 s, 1.5 for 60 ms, 0.5 for 0.2 s, then
    1; the loss 0.1 - 0.5 x 0.06 + 0.5 x 0.2 = 0.17 s; the window ends at 1.36 s, after the spike (the
    torque is above 99 % of the drive for longer than the 50 ms hold during it, but the slip is not
    back: without the slip the window would end in the spike)."""
    from carparam.stages.acceleration import SHIFT_PROFILE_STEP_S, standing_start_shifts

    t = np.arange(0.0, 2.0 + DT / 2, DT)
    clutch = np.where((t > 1.0 + DT / 2) & (t < 1.1 - DT / 2), 0.0, 1.0)
    torque = np.full_like(t, 600.0)
    torque[clutch < 1.0] = 0.0
    spike = (t >= 1.1 - DT / 2) & (t < 1.16 - DT / 2)
    torque[spike] = 900.0
    torque[(t >= 1.16 - DT / 2) & (t < 1.36 - DT / 2)] = 300.0
    slip = np.where(spike, 0.2, 0.05)
    gear = np.where(t < 1.05, 1.0, 2.0)
    v = _speed_from_torque(t, torque, 10.0 / 600.0)
    full_w, full_t = np.array([0.0, 200.0]), np.array([1000.0, 1000.0])
    s = standing_start_shifts(t, v, 50.0 + 10.0 * t, torque, gear, clutch, full_w, full_t, slip)
    assert list(s.traction_limited) == [True]
    assert_allclose(s.loss_time_s, [0.17], atol=3 * DT)
    assert_allclose(s.request_time_s, [1.0], atol=DT / 2)
    assert_allclose(s.end_time_s, [1.36], atol=1.5 * DT)
    assert s.profile_time_s[0] == 0.0
    assert_allclose(np.diff(s.profile_time_s), SHIFT_PROFILE_STEP_S, rtol=1e-9)
    f, tau = s.drive_fraction[0], s.profile_time_s
    assert_allclose(f[(tau > 0.005) & (tau < 0.095)], 0.0, atol=1e-9)
    assert_allclose(f[(tau > 0.103) & (tau < 0.157)], 1.5, atol=1e-9)
    assert_allclose(f[(tau > 0.165) & (tau < 0.355)], 0.5, atol=1e-9)
    assert tau[-1] == pytest.approx(0.36, abs=SHIFT_PROFILE_STEP_S)  # the window's end (1 after it)
    early = standing_start_shifts(t, v, 50.0 + 10.0 * t, torque, gear, clutch, full_w, full_t)
    assert_allclose(early.end_time_s, [1.1], atol=1.5 * DT)  # without the slip: in the spike


def test_standing_start_slip_leaves_out_the_upshift_windows():
    """v = 10 t, slip 0.08 everywhere but 0.05 in an upshift's recovery (2.1-2.4 s, clutch closed):
    with the upshift's window (2.0, 2.4) no bin between 20 and 24 m/s, every bin 0.08."""
    from carparam.stages.acceleration import standing_start_slip

    t = np.arange(0.0, 3.0 + DT / 2, DT)
    v = 10.0 * t
    clutch = np.where((t > 2.0) & (t < 2.1), 0.0, 1.0)
    slip = np.where((t >= 2.1) & (t < 2.4), 0.05, 0.08)
    locked = np.ones_like(t)
    with_windows, slips = standing_start_slip(t, v, slip, clutch, locked, 0.5, upshift_windows=[(2.0, 2.4)])
    assert not np.any((with_windows > 20.0) & (with_windows < 24.0))
    assert_allclose(slips, 0.08, atol=0)
    _, without = standing_start_slip(t, v, slip, clutch, locked, 0.5)
    assert np.any(without == 0.05)


def test_model_drives_the_standing_starts_upshift_profile():
    """An upshift at 24 m/s with a drive profile, the fraction of the acceleration at the request: 0 for
    0.1 s then 1 holds the speed for 0.1 s, so every later speed comes exactly 0.1 s later than without
    an interruption (the drive depends on the speed alone); 1 throughout is no interruption; 0.5 for
    0.2 s is half the acceleration for 0.2 s, 0.1 s later within the acceleration's change over the
    0.1 s x a the car gains meanwhile."""
    tau = tuple(np.round(np.arange(0.0, 0.3001, 0.001), 6))

    def run(fraction=None):
        launch = LaunchPhase(0.5, 6.0, 1.4, shift_speed_m_s=(24.0,))
        if fraction is not None:
            launch = dataclasses.replace(launch, shift_profile_time_s=tau, shift_drive_fraction=(fraction,))
        p = dataclasses.replace(synthetic_parameters(), shift_time_s=0.0, launch=launch)
        r = solve_acceleration(DoubleTrackModel(p, ModelOptions()), start_speed_m_s=0.0, end_speed_m_s=45.0, dt_s=1e-4)
        return lambda v: float(np.interp(v, r.speed_m_s, r.time_s))  # the speed never falls here

    held = run(tuple(0.0 if x < 0.1 - 1e-9 else 1.0 for x in tau))
    half = run(tuple(0.5 if x < 0.2 - 1e-9 else 1.0 for x in tau))
    none, ones = run(), run(tuple(1.0 for _ in tau))
    assert held(20.0) == pytest.approx(none(20.0), abs=1e-9)
    for v in (30.0, 40.0):
        assert held(v) - none(v) == pytest.approx(0.1, abs=1e-3)  # the profile's 1 ms ramp at 0.1 s
        assert ones(v) == pytest.approx(none(v), abs=1e-9)
        assert half(v) - none(v) == pytest.approx(0.1, abs=5e-3)


def test_workbook_upshift_profiles_are_read_per_upshift_and_checked():
    """Two upshifts, a profile grid of 3 times: 6 fractions are two blocks of 3, in upshift order, 3 the
    first upshift's alone; 5 fractions, a grid not from 0 or one key without the other is one error
    naming the keys."""
    doc = synthetic_doc()
    acc = {
        "launch_time": (0.5, "s"),
        "launch_speed": (3.0, "m/s"),
        "launch_distance": (0.75, "m"),
        "standing_start_shift_speed": ([24.0, 40.0], "m/s"),
        "standing_start_shift_profile_time": ([0.0, 0.05, 0.1], "s"),
        "standing_start_shift_drive_fraction": ([0.0, 0.5, 1.0, 0.2, 0.7, 1.0], "1"),
    }
    doc["stages"]["acceleration"] = {k: {"value": v, "unit": u} for k, (v, u) in acc.items()}
    launch = parse_model_parameters(doc, network=synthetic_network()).launch
    assert launch is not None
    assert launch.shift_profile_time_s == (0.0, 0.05, 0.1)
    assert launch.shift_drive_fraction == ((0.0, 0.5, 1.0), (0.2, 0.7, 1.0))
    one = {**doc, "stages": {**doc["stages"], "acceleration": dict(doc["stages"]["acceleration"])}}
    one["stages"]["acceleration"]["standing_start_shift_drive_fraction"] = {"value": [0.0, 0.5, 1.0], "unit": "1"}
    first = parse_model_parameters(one, network=synthetic_network()).launch
    assert first is not None and first.shift_drive_fraction == ((0.0, 0.5, 1.0),)
    for key, value in (
        ("standing_start_shift_drive_fraction", [0.0, 0.5, 1.0, 0.2, 0.7]),
        ("standing_start_shift_profile_time", [0.01, 0.05, 0.1]),
    ):
        bad = {**doc, "stages": {**doc["stages"], "acceleration": dict(doc["stages"]["acceleration"])}}
        bad["stages"]["acceleration"][key] = {"value": value, "unit": acc[key][1]}
        with pytest.raises(StageError, match="standing_start_shift_drive_fraction.*2 upshifts: at most 6 values"):
            parse_model_parameters(bad, network=synthetic_network())
    del doc["stages"]["acceleration"]["standing_start_shift_profile_time"]
    with pytest.raises(StageError, match="one of standing_start_shift_profile_time, standing_start_shift_drive"):
        parse_model_parameters(doc, network=synthetic_network())


def test_an_upshift_requested_while_the_last_re_engages_starts_at_its_own_request():
    """Two upshifts, v = 10 t: the clutch opens at 1.0 s (gear change 1.02 s), re-engages linearly to
    0.99 at 1.10 s and opens again from there (gear change 1.12 s, never closed in between), closed
    from 1.2 s on. The first request is the last closed sample (1.0 s, 10 m/s), the second the
    clutch's largest engagement between the two gear changes (1.10 s, 11 m/s): speeds increasing."""
    from carparam.stages.acceleration import standing_start_shifts

    t = np.arange(0.0, 2.0 + DT / 2, DT)
    clutch = np.ones_like(t)
    first = (t > 1.0 + DT / 2) & (t < 1.02)
    rising = (t >= 1.02) & (t <= 1.10 + DT / 2)
    second = (t > 1.10 + DT / 2) & (t < 1.2 - DT / 2)
    clutch[first] = 0.0
    clutch[rising] = 0.99 * (t[rising] - 1.02) / 0.08
    clutch[second] = 0.0
    gear = np.where(t < 1.02, 1.0, np.where(t < 1.12, 2.0, 3.0))
    full_w, full_t = np.array([0.0, 200.0]), np.array([1000.0, 1000.0])
    s = standing_start_shifts(t, 10.0 * t, 50.0 + 10.0 * t, 1000.0 * clutch, gear, clutch, full_w, full_t)
    assert_allclose(s.speed_m_s, [10.0, 11.0], atol=0.011)


def test_model_shifts_at_the_standing_starts_measured_speeds():
    """From standstill with the standing start's upshift speeds the model's traction cut starts at
    those speeds (the speed stops rising there), not where its rim speed reaches the engine stage's
    shift wheel speed; a rolling start keeps the engine stage's."""

    def model(launch=None):
        p = dataclasses.replace(synthetic_parameters(), shift_time_s=0.05, launch=launch)
        return DoubleTrackModel(p, ModelOptions())

    def cut_start(r):
        """Speed where the first coast begins (the acceleration turns negative) [m/s]."""
        k = int(np.nonzero(r.ax_m_s2[2:] < 0)[0][0]) + 2
        return float(r.speed_m_s[k - 1])

    own = LaunchPhase(time_s=0.5, speed_m_s=6.0, distance_m=1.4, shift_speed_m_s=(24.0,))
    run = solve_acceleration(model(own), start_speed_m_s=0.0)
    base = solve_acceleration(model(LaunchPhase(0.5, 6.0, 1.4)), start_speed_m_s=0.0)
    assert abs(cut_start(run) - 24.0) < 0.05
    assert cut_start(base) > 25.0  # the first shift wheel speed 100 rad/s x 0.3 m, slip included
    rolling = solve_acceleration(model(own), start_speed_m_s=6.0)
    assert_allclose(rolling.time_s, solve_acceleration(model(), start_speed_m_s=6.0).time_s, atol=0)


def test_standing_start_slip_bins_by_speed_and_leaves_out_the_upshifts():
    """v = 10 t; the slip is 0.08 until the launch clutch locks (1.0 s), 0.06 after it, and 0.5 while an
    upshift's clutch is open (2.0-2.1 s): from the launch end (0.5 s) the bins of 0.5 m/s hold 0.08
    below 10 m/s and 0.06 above it, the upshift left out; the launch's own slipping clutch counts."""
    from carparam.stages.acceleration import standing_start_slip

    t = np.arange(0.0, 3.0 + DT / 2, DT)
    v = 10.0 * t
    shift = (t > 2.0) & (t < 2.1)
    clutch = np.where(t < 1.0, 0.5, np.where(shift, 0.2, 1.0))
    slip = np.where(t < 1.0, 0.08, np.where(shift, 0.5, 0.06))
    speeds, slips = standing_start_slip(t, v, slip, clutch, (t >= 1.0).astype(float), 0.5)
    assert speeds[0] >= 5.0 and np.all(np.diff(speeds) > 0)
    assert_allclose(slips[speeds < 9.9], 0.08, atol=0)
    assert_allclose(slips[speeds > 10.1], 0.06, atol=0)
    assert not np.any((speeds > 20.0) & (speeds < 21.0))  # the upshift's interruption


def test_standing_start_slip_is_the_target_where_the_engine_limits():
    """v = 10 t, clutch closed from the launch end (0.5 s): below 10 m/s the traction control holds the
    torque at 90 % of the traction curve at slip 0.06, above it the car delivers the full curve
    (99.5 %) at slip 0.03, what the engine's torque needs: those bins hold the slip target 0.08 (the
    most the controller allows), the others the measured 0.06; without the torque fraction every bin
    is the measured slip."""
    from carparam.stages.acceleration import standing_start_slip

    t = np.arange(0.0, 3.0 + DT / 2, DT)
    v = 10.0 * t
    engine = v >= 10.0
    slip = np.where(engine, 0.03, 0.06)
    fraction = np.where(engine, 0.995, 0.90)
    closed, locked = np.ones_like(t), (t >= 0.5).astype(float)
    speeds, slips = standing_start_slip(t, v, slip, closed, locked, 0.5, torque_fraction=fraction, slip_target=0.08)
    assert_allclose(slips[speeds < 9.9], 0.06, atol=0)
    assert_allclose(slips[speeds > 10.1], 0.08, atol=0)
    _, measured = standing_start_slip(t, v, slip, closed, locked, 0.5)
    assert_allclose(measured[speeds > 10.1], 0.03, atol=0)
    with pytest.raises(ValueError, match="torque_fraction and slip_target go together"):
        standing_start_slip(t, v, slip, closed, locked, 0.5, torque_fraction=fraction)


def test_model_standing_start_holds_the_measured_slip_profile():
    """From standstill with the standing start's slip against speed the driven tyres are capped at
    that slip (here 0.05, below the constant cap 0.08), a rolling start at the constant cap."""
    from carparam.model import limit_acceleration

    launch = LaunchPhase(0.5, 6.0, 1.4, (), (5.0, 60.0), (0.05, 0.05))
    m = DoubleTrackModel(
        dataclasses.replace(synthetic_parameters(), launch=launch), ModelOptions(drive_slip_limit=0.08)
    )
    v = np.array([8.0, 12.0])
    _, capped = limit_acceleration(m.with_options(drive_slip_profile=((5.0, 60.0), (0.05, 0.05))), v, 0.0)
    _, const = limit_acceleration(m, v, 0.0)
    assert_allclose(capped.drive_slip_ratio, 0.05, atol=1e-3)
    assert_allclose(const.drive_slip_ratio, 0.08, atol=1e-3)
    standing = solve_acceleration(m, start_speed_m_s=0.0)
    rolling_cap = solve_acceleration(
        m.with_options(drive_slip_profile=((5.0, 60.0), (0.05, 0.05))), start_speed_m_s=6.0
    )
    k = np.searchsorted(standing.speed_m_s, 10.0)
    assert_allclose(
        standing.ax_m_s2[k], np.interp(standing.speed_m_s[k], rolling_cap.speed_m_s, rolling_cap.ax_m_s2), rtol=1e-3
    )


def test_below_the_clutch_lockup_the_slipping_clutch_drives_the_standing_start():
    """A power-limited synthetic car (mu 3, no aero, no rolling resistance, no wheel slip), engine
    inertia 0.05 kg m2 through first gear 9:1 (45 kg at the wheel), wheel torque rising 900 -> 1800 N m
    over 5..65 rad/s; the launch clutch locks at 15 m/s (50 rad/s, 1575 N m): below it the engine is
    held at its lock-up speed, so at 8 m/s a = 1575 / 0.3 / 600 (torque held, no engine inertia)
    where the locked driveline gives T(26.7 rad/s) / 0.3 / 645; above it both are the locked
    driveline's. A lock-up inside the measured launch (below its end's 3 m/s) changes nothing; a
    speed not above 0 is refused."""
    doc = synthetic_doc(mu=3.0)
    w = np.linspace(5.0, 300.0, 60)
    torque = np.interp(w, [5.0, 65.0], [900.0, 1800.0])
    doc["stages"]["traction"]["wheel_torque"]["value"] = torque.tolist()
    doc["stages"]["traction"]["wheel_speed"]["value"] = w.tolist()
    doc["stages"]["engine"].update(
        {
            "engine_inertia": {"value": 0.05, "unit": "kg.m2"},
            "gear_ratios": {"value": [3.0, 2.0, 1.5], "unit": "1"},
            "final_drive": {"value": 3.0, "unit": "1"},
            "primary_ratio": {"value": 1.0, "unit": "1"},
        }
    )
    launch = {"launch_time": (0.5, "s"), "launch_speed": (3.0, "m/s"), "launch_distance": (0.75, "m")}
    doc["stages"]["acceleration"] = {k: {"value": v, "unit": u} for k, (v, u) in launch.items()}
    options = ModelOptions(aero=False, rolling_resistance=0.0, wheel_slip=False, loaded_radius=False)
    net = synthetic_network()
    locked = solve_acceleration(DoubleTrackModel(parse_model_parameters(doc, network=net), options))
    doc["stages"]["acceleration"]["standing_start_lockup_speed"] = {"value": 15.0, "unit": "m/s"}
    slipping = solve_acceleration(DoubleTrackModel(parse_model_parameters(doc, network=net), options))
    mass, m_engine = 600.0, 0.05 * 9.0**2 / R_ROLL**2

    def ax_at(run, v):
        k = int(np.searchsorted(run.speed_m_s, v))
        return float(run.ax_m_s2[k])

    t_lock = float(np.interp(15.0 / R_ROLL, w, torque))
    assert_allclose(ax_at(slipping, 8.0), t_lock / R_ROLL / mass, rtol=2e-3)
    assert_allclose(
        ax_at(locked, 8.0), float(np.interp(8.0 / R_ROLL, w, torque)) / R_ROLL / (mass + m_engine), rtol=2e-3
    )
    assert_allclose(ax_at(slipping, 20.0), ax_at(locked, 20.0), rtol=1e-9)
    doc["stages"]["acceleration"]["standing_start_lockup_speed"] = {"value": 2.0, "unit": "m/s"}
    inside = solve_acceleration(DoubleTrackModel(parse_model_parameters(doc, network=net), options))
    assert_allclose(inside.time_to_speed(20.0), locked.time_to_speed(20.0), rtol=1e-12)
    doc["stages"]["acceleration"]["standing_start_lockup_speed"] = {"value": 0.0, "unit": "m/s"}
    with pytest.raises(StageError, match=r"standing_start_lockup_speed = 0\.0 m/s; expected > 0"):
        parse_model_parameters(doc, network=net)


def test_standing_start_load_transfer_recovers_a_known_lever_and_downforce():
    """dFz_r = k a + c v^2 built with k = m h / L (m 673 kg, h 0.29 m, L 2.88 m) and c 1.2 N s2/m2: the
    fit from 0.5 s after the launch end to the first upshift, 0.5 s after the lock-up left out,
    returns k; the pitch transients there (another load law) do not enter it."""
    from carparam.stages.acceleration import standing_start_load_transfer

    t = np.arange(0.0, 3.0 + DT / 2, DT)
    v = 2.0 + 10.0 * t - 0.8 * t**2  # the acceleration falls as the speed grows: a and v^2 are separable
    a = 10.0 - 1.6 * t
    k_true = 673.0 * 0.29 / 2.88
    fz = 3750.0 + k_true * a + 1.2 * v**2
    fz[(t > 0.4) & (t < 0.9)] += 300.0 * np.sin(40.0 * t[(t > 0.4) & (t < 0.9)])  # the launch's pitch transient
    fz[(t >= 1.5) & (t < 2.0)] -= 200.0  # the lock-up's
    fz[t > 2.5] -= 500.0  # the upshift
    fz[0] = 3750.0
    k = standing_start_load_transfer(t, v, fz, a, launch_time_s=0.4, end_time_s=2.5, lockup_time_s=1.5)
    assert_allclose(k, k_true, rtol=1e-9)
    # the transients left in: another k (the test can fail)
    assert abs(standing_start_load_transfer(t, v, fz, a, 0.4, 2.5, None, settle_s=0.0) - k_true) > 1.0
    with pytest.raises(StageError, match=r"expected at least 20"):
        standing_start_load_transfer(t, v, fz, a, launch_time_s=1.99, end_time_s=2.5)
    with pytest.raises(StageError, match=r"singular fit"):
        standing_start_load_transfer(t, v, fz, 0.0 * a, launch_time_s=0.4, end_time_s=2.5)


def test_the_load_transfer_fit_ends_where_the_first_upshift_begins():
    """The earliest of the clutch opening after the lock-up (1.80 s), the gear change (1.82 s) and the
    measured request; the launch clutch's slip before the lock-up (clutch 0.4) is not an upshift."""
    from carparam.stages.acceleration import _first_upshift_time

    t = np.arange(0.0, 3.0 + DT / 2, DT)
    clutch = np.where(t < 1.0, 0.4, np.where((t >= 1.8) & (t < 1.9), 0.0, 1.0))
    sig = {"time": t, "clutch": clutch, "clutch_locked": (t >= 1.0).astype(float), "gear": 1.0 + (t >= 1.82)}
    assert _first_upshift_time(sig, []) == pytest.approx(1.8, abs=DT / 2)
    assert _first_upshift_time({"time": t, "gear": sig["gear"]}, [(2.5, 2.8)]) == pytest.approx(1.82, abs=DT / 2)
    assert _first_upshift_time({"time": t}, [(2.5, 2.8)]) == 2.5
    assert _first_upshift_time({"time": t}, []) == pytest.approx(3.0)


def test_model_drive_transfer_acts_at_the_measured_height_and_braking_at_the_cog():
    """Rear-axle load gained between two accelerations at the same speed: m dax h / L with the measured
    height in drive (h = 1.1 x the CoG height), the CoG height under braking."""
    p = synthetic_parameters()
    h = 1.1 * p.cog_height_m
    opts = ModelOptions(ride_height=False, aero=False)
    base = DoubleTrackModel(p, opts)
    meas = DoubleTrackModel(dataclasses.replace(p, drive_transfer_height_m=h), opts)
    v = np.array([20.0, 20.0])
    for mdl, lever, ax in (
        (meas, h, (2.0, 8.0)),
        (base, p.cog_height_m, (2.0, 8.0)),
        (meas, p.cog_height_m, (-8.0, -2.0)),
    ):
        st = mdl.state(v, np.array(ax), 0.0)
        rear = st.fz[2] + st.fz[3]
        assert_allclose(rear[1] - rear[0], p.mass_kg * 6.0 * lever / p.wheelbase_m, rtol=1e-9)


def test_workbook_load_transfer_is_read_as_a_height_and_checked():
    net = synthetic_network()
    doc = synthetic_doc()
    m = doc["stages"]["static"]["total_mass"]["value"]
    p0 = parse_model_parameters(doc, network=net)
    L = p0.wheelbase_m
    assert p0.drive_transfer_height_m is None
    assert any("pitch transfer in drive acts at the CoG height" in a for a in p0.assumptions)
    doc["stages"]["acceleration"] = {"standing_start_load_transfer": {"value": m * 0.3 / L, "unit": "kg"}}
    h = parse_model_parameters(doc, network=net).drive_transfer_height_m
    assert h is not None
    assert_allclose(h, 0.3, rtol=1e-12)
    doc["stages"]["acceleration"]["standing_start_load_transfer"]["value"] = -5.0
    with pytest.raises(StageError, match=r"standing_start_load_transfer = -5\.0 kg .*expected a height between 0"):
        parse_model_parameters(doc, network=net)
