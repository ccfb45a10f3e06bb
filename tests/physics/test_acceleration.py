"""Acceleration experiment: post-processing (carparam.stages.acceleration) and the reference-car FMU."""

import shutil

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from numpy.testing import assert_allclose

from carparam.errors import InputFileError, StageError
from carparam.stages.acceleration import (
    DEFAULTS,
    AccelerationLog,
    acceleration_log_from_signals,
    compare_to_envelope,
    extract_wheel_torque_curve,
    plot_experiment_curve,
)


def true_torque(w):
    return 3000.0 - 8.0 * w + 0.01 * w**2


def synthetic_log(shift_times=(3.0, 6.0), dip_s=0.08, dt=1e-3, t_end=9.0):
    """Wheel speed rising linearly, smooth torque, clutch dips with torque spikes inside them."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    w = 50.0 + 20.0 * t
    tq = true_torque(w)
    clutch = np.ones_like(t)
    gear = np.ones_like(t)
    for k, ts in enumerate(shift_times):
        dip = (t >= ts) & (t < ts + dip_s)
        clutch[dip] = 0.0
        tq[dip] = 0.0  # torque interruption
        spike = (t >= ts + dip_s) & (t < ts + dip_s + 0.03)
        tq[spike] = 2.0 * true_torque(w[spike])  # re-engagement spike (inside the margin)
        gear[t >= ts + dip_s / 2] = k + 2
    tq[t < 0.2] *= 0.5  # start transient
    return t, w, tq, clutch, gear


def test_spikes_removed_and_counts_known():
    t, w, tq, clutch, gear = synthetic_log()
    log = AccelerationLog(t, w, tq, clutch, gear)
    res = extract_wheel_torque_curve(log, margin_before_s=0.01, margin_after_s=0.05, start_transient_s=0.3)
    # window k: [ts - 0.01, ts + 0.079 + 0.05] on a 1 ms grid (the dip's last sample is ts + 0.079)
    expected = [int(np.sum((t >= ts - 0.01 - 1e-12) & (t <= ts + 0.079 + 0.05 + 1e-12))) for ts in (3.0, 6.0)]
    assert expected == [140, 140]
    assert res.points_removed_per_shift.tolist() == expected
    assert res.points_removed_start == int(np.sum(t < 0.3 - 1e-12))
    assert res.points_removed_total == sum(expected) + res.points_removed_start
    assert_allclose(res.shift_windows, [[2.99, 3.129], [5.99, 6.129]], atol=1e-9)
    kept = ~res.filled
    assert_allclose(res.wheel_torque[kept], true_torque(res.wheel_speed[kept]), rtol=1e-6)
    # where the shift removed samples, the curve is interpolated (flagged), no spike survives
    assert res.filled.sum() > 0
    assert res.wheel_torque.max() <= true_torque(res.wheel_speed).max() + 1e-9
    assert_allclose(res.wheel_torque, true_torque(res.wheel_speed), rtol=2e-3)
    assert np.all(np.diff(res.wheel_speed) > 0)
    assert_allclose(np.diff(res.wheel_speed), DEFAULTS["speed_step_rad_s"])
    assert set(res.gear[kept]) == {1, 2, 3}


def test_upper_envelope_where_segments_overlap_in_speed():
    # the car slows during the shift: the next segment starts below the previous segment's end
    t = np.arange(0.0, 4.0, 1e-3)
    w = np.where(t < 2.0, 100.0 + 10.0 * t, 118.0 + 10.0 * (t - 2.0))  # 120 -> 118 rad/s step back
    tq = np.where(t < 2.0, 1000.0, 900.0)
    clutch = np.where((t >= 2.0) & (t < 2.05), 0.0, 1.0)
    res = extract_wheel_torque_curve(
        AccelerationLog(t, w, tq, clutch), margin_before_s=0.0, margin_after_s=0.0, start_transient_s=0.0, n_points=301
    )
    assert res.wheel_speed.size == 301
    over = (res.wheel_speed > 118.6) & (res.wheel_speed < 119.9)
    assert_allclose(res.wheel_torque[over], 1000.0)  # the higher curve wins
    assert_allclose(res.wheel_torque[res.wheel_speed > 121.0], 900.0)


def test_mapping_and_errors():
    t, w, tq, clutch, gear = synthetic_log()
    signals = {"t": t, "omega": w, "tau": tq, "cl": clutch}
    log = acceleration_log_from_signals(
        signals, {"time": "t", "wheel_speed": "omega", "wheel_torque": "tau", "clutch": "cl"}
    )
    assert log.gear is None
    with pytest.raises(InputFileError, match="mapping key 'clutch' missing"):
        acceleration_log_from_signals(signals, {"time": "t", "wheel_speed": "omega", "wheel_torque": "tau"})
    with pytest.raises(InputFileError, match="mapping key 'clutch' -> column 'clutch' not in the log"):
        acceleration_log_from_signals({"time": t, "wheel_speed": w, "wheel_torque": tq})
    with pytest.raises(StageError, match="clutch never below 0.99.*reaches no shift"):
        extract_wheel_torque_curve(AccelerationLog(t, w, tq, np.ones_like(t)))
    with pytest.raises(InputFileError, match="margin_after_s = -1"):
        extract_wheel_torque_curve(AccelerationLog(t, w, tq, clutch), margin_after_s=-1.0)
    with pytest.raises(InputFileError, match="wheel_torque_nm has 3 samples"):
        AccelerationLog(t, w, tq[:3], clutch)


def test_plot(tmp_path):
    t, w, tq, clutch, gear = synthetic_log()
    log = AccelerationLog(t, w, tq, clutch, gear)
    res = extract_wheel_torque_curve(log)
    assert plot_experiment_curve(log, res, tmp_path / "exp.png").stat().st_size > 10_000


# ---- the reference car's acceleration FMU ------------------------------------------------------

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not found: cannot build the FMU")


@pytest.fixture(scope="module")
def reference_envelope():
    from carparam.stages.engine import full_throttle_curve, wheel_torque_envelope
    from refcar.acceleration import REFERENCE, reference_engine_map

    curve = full_throttle_curve(*reference_engine_map())
    return wheel_torque_envelope(
        curve.engine_speed_rpm,
        curve.engine_torque_nm,
        REFERENCE["gear_ratios"],
        REFERENCE["final_drive"],
        REFERENCE["primary_ratio"],
        REFERENCE["driveline_efficiency"],
    )


@pytest.fixture(scope="module")
def reference_fmus(tmp_path_factory, reference_envelope):
    pytest.importorskip("refcar.fmubuild")
    from refcar.acceleration import build_reference_fmu

    folder = tmp_path_factory.mktemp("acceleration_fmu")
    up = reference_envelope.shift_engine_speed  # shift at the ideal points (see docs/acceleration.md)
    return {
        hyb: build_reference_fmu(folder / f"acceleration_{hyb}.fmu", hybrid_enabled=hyb, upshift_engine_speed_rpm=up)
        for hyb in (False, True)
    }


def run(path, v0):
    from carparam.fmu.simulate import simulate_fmu
    from refcar.acceleration import SIGNAL_MAPPING

    out = [v for k, v in SIGNAL_MAPPING.items() if k != "time"] + ["slip_ratio"]
    return simulate_fmu(
        str(path),
        start_values={"vehicle_speed_start": v0},
        stop_time=20.0,
        step_size=1e-3,
        output_interval=1e-3,
        output=out,
    )


@needs_gcc
def test_fmu_validates(reference_fmus):
    from fmpy.validation import validate_fmu

    for path in reference_fmus.values():
        assert validate_fmu(str(path)) == []


@needs_gcc
def test_combustion_experiment_matches_envelope_within_3_percent(reference_fmus, reference_envelope):
    from refcar.acceleration import SIGNAL_MAPPING

    r = run(reference_fmus[False], 35.0)
    log = acceleration_log_from_signals(r, SIGNAL_MAPPING)
    res = extract_wheel_torque_curve(log)
    assert res.n_shifts == 4  # 2-3 right after the start, then 3-4, 4-5, 5-6
    assert np.all(np.diff(r["gear"]) >= 0) and r["gear"][-1] == 6
    cmp = compare_to_envelope(res, reference_envelope)
    assert cmp.n_points > 80
    assert cmp.max_abs_relative_difference < 0.03
    assert cmp.mean_relative_difference < 0  # engine inertia and tyre slip only take torque away
    # top speed: drag-limited in 6th, near 8400 rpm (~ 253 km/h)
    assert 68.0 < r["vehicle_speed"][-1] < 72.0
    # physical identity: with the clutch locked, wheel speed = engine speed / overall ratio
    locked = (r["clutch_engagement"] == 1.0) & (r["time"] > 6.0)
    ratio = np.array([2.92, 2.17, 1.76, 1.49, 1.30, 1.16])[r["gear"][locked].astype(int) - 1] * 3.08
    assert_allclose(r["engine_speed"][locked] * np.pi / 30 / ratio, r["wheel_speed"][locked], rtol=1e-6)


@needs_gcc
def test_hybrid_experiment_above_envelope_by_motor_torque(reference_fmus, reference_envelope):
    from refcar.acceleration import SIGNAL_MAPPING

    r = run(reference_fmus[True], 45.0)
    log = acceleration_log_from_signals(r, SIGNAL_MAPPING)
    res = extract_wheel_torque_curve(log)
    cmp = compare_to_envelope(res, reference_envelope)
    assert np.all(cmp.relative_difference > 0.3)
    # the excess is the motor's torque at the wheels (120 kW / wheel speed, capped at 800 N m)
    kept = res.kept
    motor = np.interp(cmp.wheel_speed, log.wheel_speed_rad_s[kept], r["motor_torque_wheel"][kept])
    assert_allclose(motor, np.minimum(800.0, 120e3 / cmp.wheel_speed), rtol=1e-3)
    assert_allclose(cmp.difference_nm, motor, rtol=0.06)


@needs_gcc
def test_close_upshift_speeds_shift_one_gear_at_a_time(tmp_path):
    """Fifth gear's upshift speed 3 % above where the 4->5 shift at 8300 rpm puts the engaged gear
    (8300 x 1.30 / 1.49 = 7242 rpm), 850 rpm below the engine's speed at that shift: with a clutch of
    600 N m the engine still flares above it when the close ramp ends (before, the car shifted into
    sixth 81 ms after fifth, at 191.4 km/h), but the car stays in fifth until the fifth gear's own
    engine speed, overall ratio x driven-wheel speed, reaches its upshift speed, as the vehicle FMU
    shifts on a locked clutch: every gear is engaged, one at a time, none for less than a whole shift
    sequence."""
    pytest.importorskip("refcar.fmubuild")
    from refcar.acceleration import REFERENCE, build_reference_fmu

    ratios = np.array(REFERENCE["gear_ratios"])
    up = [8300.0, 8300.0, 8300.0, 8300.0, 1.03 * 8300.0 * ratios[4] / ratios[3]]
    fmu = build_reference_fmu(tmp_path / "close.fmu", upshift_engine_speed_rpm=up, clutch_capacity=600.0)
    r = run(fmu, 20.0)
    gear, t, v = r["gear"], r["time"], r["vehicle_speed"]
    changes = np.nonzero(np.diff(gear) != 0)[0] + 1
    assert gear[0] == 1 and list(gear[changes]) == [2, 3, 4, 5, 6]  # one gear up each time
    sequence = REFERENCE["shift_open_time_s"] + REFERENCE["shift_gap_time_s"] + REFERENCE["shift_close_time_s"]
    assert np.all(np.diff(t[changes]) > sequence)
    # the 5->6 request (the last sample in fifth with the clutch closed): fifth's engine speed at its upshift speed
    n5 = ratios[4] * REFERENCE["final_drive"] * REFERENCE["primary_ratio"]
    request = np.nonzero((gear == 5) & (r["clutch_engagement"] >= 1.0))[0][-1]
    assert n5 * r["wheel_speed"][request] * 30.0 / np.pi == pytest.approx(up[4], abs=10.0)
    # ... about 3 % faster than the 4->5 shift (the wheels' slip apart)
    assert v[changes[4]] / v[changes[3]] == pytest.approx(1.03, abs=0.01)
