"""Engine analysis: wheel-torque envelope with exact shift crossings (carparam.stages.engine)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from numpy.testing import assert_allclose

from carparam.errors import InputFileError, VehicleParameterError
from carparam.stages.engine import full_throttle_curve, plot_wheel_torque_per_gear, wheel_torque_envelope

RPM = np.pi / 30.0


def linear_case(n_points=41):
    """Engine torque T(n) = a + b n [N m, rpm] on 1000..9000 rpm, two gears."""
    a, b = 500.0, -0.04
    n = np.linspace(1000.0, 9000.0, n_points)
    return a, b, n, a + b * n


def test_two_linear_gears_cross_at_closed_form():
    # f_i(w) = (a + b n_i) r_i F eta, n_i = w r_i F / RPM (F = final x primary). f_1 = f_2 gives
    # a r1 + b r1^2 F w / RPM = a r2 + b r2^2 F w / RPM  =>  w* = -a RPM / (b F (r1 + r2)).
    a, b, n, t = linear_case()
    r1, r2, fd, prim, eta = 3.0, 2.0, 2.5, 1.2, 0.9
    F = fd * prim
    w_star = -a * RPM / (b * F * (r1 + r2))
    res = wheel_torque_envelope(n, t, [r1, r2], fd, prim, eta)
    assert res.shift_crossed.tolist() == [True]
    assert_allclose(res.shift_wheel_speed[0], w_star, rtol=1e-6)
    # engine speed of gear 1 at the shift: n* = w* r1 F / RPM = -a r1 / (b (r1 + r2)) = 7500 rpm
    assert_allclose(res.shift_engine_speed[0], -a * r1 / (b * (r1 + r2)), rtol=1e-6)
    assert_allclose(res.shift_engine_speed[0], 7500.0, rtol=1e-6)
    # torque there: T(7500) r1 F eta = 200 * 3 * 3 * 0.9
    assert_allclose(res.torque_at(w_star), 200.0 * r1 * F * eta, rtol=1e-9)


def test_crossing_between_map_points_is_exact_not_grid():
    # few map points: the crossing falls inside a segment; a grid search would miss it
    a, b, n, t = linear_case(n_points=5)
    res = wheel_torque_envelope(n, t, [3.0, 2.0], 3.0)
    assert_allclose(res.shift_wheel_speed[0], -a * RPM / (b * 3.0 * 5.0), rtol=1e-9)


def test_curves_that_never_cross_shift_at_last_map_speed():
    # rising torque: gear 1 always above gear 2 where both exist
    n = np.linspace(1000.0, 8000.0, 15)
    t = 200.0 + 0.02 * n
    res = wheel_torque_envelope(n, t, [2.5, 1.8], 3.0, efficiency=0.95)
    assert res.shift_crossed.tolist() == [False]
    assert_allclose(res.shift_engine_speed[0], 8000.0)
    w_s = 8000.0 * RPM / (2.5 * 3.0)
    assert_allclose(res.shift_wheel_speed[0], w_s)
    # the envelope holds the shift speed twice: gear 1's end value, then gear 2's value (jump down)
    # 1e-9 above it, so that the wheel speeds stay strictly increasing (what the model reads)
    k = np.flatnonzero(np.isclose(res.wheel_speed, w_s))
    assert k.size == 2
    assert res.wheel_speed[k[0]] == w_s
    assert res.wheel_speed[k[1]] == pytest.approx(w_s * (1.0 + 1e-9), rel=1e-12)
    assert np.all(np.diff(res.wheel_speed) > 0)
    assert_allclose(res.wheel_torque[k[0]], t[-1] * 2.5 * 3.0 * 0.95)
    n2 = w_s * 1.8 * 3.0 / RPM
    assert_allclose(res.wheel_torque[k[1]], (200.0 + 0.02 * n2) * 1.8 * 3.0 * 0.95)
    assert res.gear[k].tolist() == [1, 2]


def reference_like_curve():
    n = np.linspace(1000.0, 8500.0, 2000)
    t = np.interp(n, [1000, 3000, 6000, 7000, 8000, 8500], [215, 308, 420, 382, 334, 298])
    return n, t


def test_envelope_continuous_at_each_shift_and_equals_max_over_gears():
    n, t = reference_like_curve()
    ratios = [2.92, 2.17, 1.76, 1.49, 1.30, 1.16]
    res = wheel_torque_envelope(n, t, ratios, 3.08, 1.0, 0.92)
    assert res.shift_crossed.all()
    for i, w in enumerate(res.shift_wheel_speed):
        lower = np.interp(w, res.gear_wheel_speed[i], res.gear_wheel_torque[i])
        upper = np.interp(w, res.gear_wheel_speed[i + 1], res.gear_wheel_torque[i + 1])
        assert_allclose(lower, upper, rtol=1e-9)
        assert_allclose(res.torque_at(w), lower, rtol=1e-9)
        assert_allclose(res.shift_engine_speed[i], w * ratios[i] * 3.08 / RPM, rtol=1e-12)
    assert np.all(np.diff(res.wheel_speed) >= 0)
    # independent check (OpenVEHICLE's way): the envelope is the max over gears on a fine grid
    grid = np.linspace(res.wheel_speed[0], res.wheel_speed[-1], 5001)
    per_gear = np.where(
        (grid >= res.gear_wheel_speed[:, :1]) & (grid <= res.gear_wheel_speed[:, -1:]),
        np.array([np.interp(grid, w, q) for w, q in zip(res.gear_wheel_speed, res.gear_wheel_torque)]),
        -np.inf,
    )
    assert_allclose(res.torque_at(grid), per_gear.max(axis=0), rtol=1e-9)
    # wheel torque and speed per gear follow the formulas
    assert_allclose(res.gear_wheel_torque[2], t * 1.76 * 3.08 * 0.92)
    assert_allclose(res.gear_wheel_speed[2], n * RPM / (1.76 * 3.08))


def test_eight_gears_on_2000_points_gives_increasing_shifts():
    n, t = reference_like_curve()
    ratios = np.geomspace(3.2, 1.0, 8)
    res = wheel_torque_envelope(n, t, ratios, 3.0)
    assert res.shift_wheel_speed.size == 7 and np.all(np.diff(res.shift_wheel_speed) > 0)
    assert res.gear_wheel_torque.shape == (8, 2000)
    assert res.gear.min() == 1 and res.gear.max() == 8


def test_full_throttle_curve_takes_column_or_interpolates():
    speed = np.array([1000.0, 4000.0, 8000.0])
    thr = np.array([0.0, 0.5, 1.0])
    tmap = np.array([[-20.0, 100.0, 200.0], [-30.0, 200.0, 400.0], [-40.0, 150.0, 300.0]])
    c = full_throttle_curve(speed, thr, tmap)
    assert_allclose(c.engine_torque_nm, [200.0, 400.0, 300.0])
    c2 = full_throttle_curve(speed, [0.0, 0.5, 1.2], tmap)  # full throttle between 0.5 and 1.2
    assert_allclose(c2.engine_torque_nm, tmap[:, 1] + (tmap[:, 2] - tmap[:, 1]) * (0.5 / 0.7))


@pytest.mark.parametrize(
    "speed, tmap, match",
    [
        ([1000.0, 1000.0, 3000.0], None, "engine map speed not strictly increasing.*speed\\[0\\] = 1000 rpm"),
        ([1000.0, 3000.0, 2000.0], None, "not strictly increasing"),
        ([1000.0, 2000.0, 3000.0], [[0, 100], [0, np.nan], [0, 200]], r"torque\[1, 1\] = nan N m.*2000 rpm"),
    ],
)
def test_bad_engine_map(speed, tmap, match):
    tmap = np.array([[0, 100], [0, 150], [0, 200]], dtype=float) if tmap is None else np.array(tmap, dtype=float)
    with pytest.raises(InputFileError, match=match):
        full_throttle_curve(speed, [0.0, 1.0], tmap)


def test_full_throttle_outside_throttle_range():
    with pytest.raises(InputFileError, match="does not contain full throttle 1"):
        full_throttle_curve([1000.0, 2000.0], [0.0, 0.8], np.ones((2, 2)))


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        (dict(engine_speed_rpm=[1000, 900, 3000]), InputFileError, "engine map speed not strictly increasing"),
        (dict(engine_torque_nm=[100, np.nan, 120]), InputFileError, r"torque\[1\] = nan N m"),
        (dict(gear_ratios=[3.0]), VehicleParameterError, "1 gear\\(s\\) given; expected at least 2"),
        (dict(gear_ratios=[3.0, 2.0, 2.0]), VehicleParameterError, "not strictly decreasing: gear 2 = 2, gear 3 = 2"),
        (dict(gear_ratios=[2.0, 3.0]), VehicleParameterError, "not strictly decreasing"),
        (dict(final_drive=0.0), VehicleParameterError, "final drive = 0; expected a finite number > 0"),
        (dict(final_drive=-3.0), VehicleParameterError, "final drive = -3"),
        (dict(efficiency=1.2), VehicleParameterError, "efficiency = 1.2"),
        (dict(gear_ratios=[9.0, 1.0]), VehicleParameterError, "do not overlap"),
    ],
)
def test_bad_envelope_inputs(kwargs, err, match):
    args = dict(
        engine_speed_rpm=[1000.0, 2000.0, 3000.0],
        engine_torque_nm=[100.0, 120.0, 110.0],
        gear_ratios=[3.0, 2.0],
        final_drive=3.0,
    )
    args.update(kwargs)
    with pytest.raises(err, match=match):
        wheel_torque_envelope(**args)
    assert issubclass(err, ValueError)


def test_plot_writes_file(tmp_path):
    n, t = reference_like_curve()
    res = wheel_torque_envelope(n, t, [2.92, 2.17, 1.76], 3.08)
    out = plot_wheel_torque_per_gear(res, tmp_path / "torque.png")
    assert out.exists() and out.stat().st_size > 10_000
