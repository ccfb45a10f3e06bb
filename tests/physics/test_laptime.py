"""Track readers and the quasi-steady lap against closed-form answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from synthetic_car import synthetic_parameters

from carparam.errors import InputFileError
from carparam.laptime.layout import CARPARAM_PARK, centre_line_csv, layout_segments
from carparam.laptime.qss import simulate_lap, straight_line_speeds
from carparam.laptime.track import parse_track, read_track, write_curvature_csv
from carparam.model import DoubleTrackModel, ModelOptions, build_envelope, solve_acceleration, solve_max_lateral


@pytest.fixture(scope="module")
def car():
    return DoubleTrackModel(synthetic_parameters(), ModelOptions())


@pytest.fixture(scope="module")
def envelope(car):
    return build_envelope(car, n_speeds=40, n_directions=36)


def circle_csv(radius, n=400, centre=(0.0, 0.0)):
    th = 2 * np.pi * np.arange(n) / n
    rows = [f"{centre[0] + radius * math.cos(t):.6f},{centre[1] + radius * math.sin(t):.6f},5,5" for t in th]
    return "# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n"


# --- closed-form laps -------------------------------------------------------------------------------
def test_spline_curvature_of_a_sampled_circle_is_one_over_r():
    track = parse_track(circle_csv(120.0), smoothing_m=0.0)
    assert_allclose(track.kappa_1pm, 1 / 120.0, rtol=5e-4)
    assert_allclose(track.length_m, 2 * math.pi * 120.0, rtol=1e-4)


def test_constant_radius_circle_runs_at_the_fixed_point(car, envelope):
    radius = 120.0
    length = 2 * math.pi * radius
    text = "s_m,kappa_1pm\n" + "\n".join(f"{x:.9f},{1 / radius:.12f}" for x in np.linspace(0, length, 9))
    track = parse_track(text, name="circle")
    lap = simulate_lap(envelope, track)
    # v = sqrt(R ay_max(v)), solved on the model itself (not the envelope table)
    from scipy.optimize import brentq

    v_star = brentq(lambda v: v - math.sqrt(radius * solve_max_lateral(car, [v]).ay_max_m_s2[0]), 5.0, 80.0, xtol=1e-10)
    assert_allclose(lap.speed_m_s, v_star, rtol=2e-3)
    assert_allclose(lap.lap_time_s, length / v_star, rtol=2e-3)
    assert_allclose(sum(lap.sector_times_s), lap.lap_time_s, rtol=1e-12)
    assert_allclose(lap.ax_m_s2, 0.0, atol=1e-9)


def test_envelope_speeds_crowd_towards_the_top_speed(envelope):
    from carparam.model.solvers import envelope_speeds

    # 20 uniform speeds 5..24 m/s (1 m/s apart), then 24 - 1/2, 24 - 1/4, 24 - 1/8 before the top speed
    v = envelope_speeds(5.0, 24.0, 20, 3)
    assert_allclose(v, np.r_[np.arange(5.0, 24.0), 23.5, 23.75, 23.875, 24.0], rtol=0, atol=1e-12)
    assert_allclose(envelope_speeds(5.0, 24.0, 20, 0), np.linspace(5.0, 24.0, 20))
    # the lap's envelope: 40 uniform speeds and 6 towards the top, where the drive left falls to 0
    assert len(envelope.speed_m_s) == 46 and np.all(np.diff(envelope.speed_m_s) > 0)
    assert envelope.ax_m_s2[-1, 0] < 1e-6 < envelope.ax_m_s2[-2, 0]


def test_straight_from_standstill_equals_the_acceleration_solve(car, envelope):
    s, v = straight_line_speeds(envelope, 800.0, spacing_m=0.5)
    run = solve_acceleration(car, end_speed_m_s=0.99 * envelope.top_speed_m_s)
    v_ref = np.interp(s, run.distance_m, run.speed_m_s)
    # below the envelope's lowest speed (5 m/s) its first row is held; the run stops at 99 % of the top speed
    keep = (s > 20.0) & (s < run.distance_m[-1])
    assert_allclose(v[keep], v_ref[keep], rtol=5e-3)


def test_flying_lap_closes_and_stays_inside_the_envelope(car, envelope):
    track = read_track("data/tracks/carparam_park.csv")
    lap = simulate_lap(envelope, track, shift_speed_m_s=[30.0, 60.0])
    assert lap.speed_m_s.max() <= envelope.top_speed_m_s + 1e-9
    assert np.all(lap.speed_m_s <= lap.speed_limit_m_s + 1e-9)
    assert np.all(np.abs(lap.ay_m_s2) <= envelope.ay_max(lap.speed_m_s) * (1 + 1e-6))
    assert set(np.unique(lap.gear)) <= {1, 2, 3}
    assert_allclose(sum(lap.sector_times_s), lap.lap_time_s, rtol=1e-12)


def test_curvature_file_gives_the_same_lap(envelope):
    track = read_track("data/tracks/carparam_park.csv")
    again = parse_track(write_curvature_csv(track), name="again")
    assert_allclose(again.length_m, track.length_m, rtol=1e-7)
    assert_allclose(simulate_lap(envelope, again).lap_time_s, simulate_lap(envelope, track).lap_time_s, rtol=1e-3)


# --- the shipped circuit ----------------------------------------------------------------------------
def test_shipped_circuit_is_the_documented_layout(repo_root):
    text = (repo_root / "data/tracks/carparam_park.csv").read_text()
    assert text == centre_line_csv(CARPARAM_PARK)
    segs = layout_segments(CARPARAM_PARK)
    length = sum(s[1] if s[0] == "straight" else s[1] * math.radians(abs(s[2])) for s in segs)
    track = parse_track(text, smoothing_m=0.0)
    assert_allclose(track.length_m, length, rtol=2e-3)
    # total heading change of a closed anticlockwise circuit: +2 pi
    assert_allclose(np.sum(track.kappa_1pm) * track.spacing_m, 2 * math.pi, rtol=1e-3)


def test_smoothing_is_an_option_that_changes_the_curvature():
    text = centre_line_csv(CARPARAM_PARK)
    sharp = parse_track(text, smoothing_m=0.0)
    smooth = parse_track(text, smoothing_m=2.0)
    assert smooth.smoothing_m == 2.0
    # a smoother line: less total variation of curvature, and a shorter one (corners cut)
    assert np.abs(np.diff(smooth.kappa_1pm)).sum() < 0.8 * np.abs(np.diff(sharp.kappa_1pm)).sum()
    assert smooth.length_m < sharp.length_m


# --- bad input ----------------------------------------------------------------------------------
def test_missing_columns():
    with pytest.raises(InputFileError, match=r"lack \['w_tr_right_m', 'w_tr_left_m'\]"):
        parse_track("x_m,y_m\n0,0\n1,0\n1,1\n0,1\n")
    with pytest.raises(InputFileError, match=r"columns \['a', 'b'\]; expected x_m,y_m"):
        parse_track("a,b\n0,0\n")


def test_nan_is_an_error():
    text = circle_csv(50.0, n=50).replace("\n", "\nnan,1.0,5,5\n", 1)
    with pytest.raises(InputFileError, match=r"^track:2: NaN or non-finite value in x_m = nan; expected numbers"):
        parse_track(text)


def test_duplicate_points():
    lines = circle_csv(50.0, n=60).splitlines()
    lines.insert(11, lines[10])
    with pytest.raises(InputFileError, match=r"^track:12: duplicate points: lines 11 and 12"):
        parse_track("\n".join(lines))


def test_open_line():
    th = np.linspace(0, 1.5 * np.pi, 100)
    text = "x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(f"{50 * math.cos(t)},{50 * math.sin(t)},5,5" for t in th)
    with pytest.raises(InputFileError, match=r"open line: the gap from the last point back to the first is 70\.7 m"):
        parse_track(text)
    with pytest.raises(InputFileError, match=r"open line: the curvature turns the heading by 270\.0 deg"):
        parse_track("s_m,kappa_1pm\n0,0.02\n100,0.02\n200,0.02\n235.619449,0.02\n")


def test_self_intersecting_line():
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False) + 0.01
    x, y = 100 * np.sin(t), 50 * np.sin(2 * t)  # a figure of eight
    text = "x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(f"{a},{b},5,5" for a, b in zip(x, y))
    with pytest.raises(InputFileError, match=r"the line crosses itself: segment at s = \d+\.\d m crosses"):
        parse_track(text)


def test_corner_tighter_than_the_car_can_turn(envelope):
    # a 1 m radius circle: at 5 m/s (the envelope's lowest speed) the car needs about 1.5 m
    n = 60
    s = np.linspace(0, 2 * np.pi, n + 1)
    text = "s_m,kappa_1pm\n" + "\n".join(f"{x:.6f},1.0" for x in s)
    track = parse_track(text, name="tiny", spacing_m=0.1)
    with pytest.raises(
        InputFileError,
        match=r"tiny:2: corner at s = 0\.0 m of radius 1\.00 m is tighter than the car "
        r"can turn at any speed: at the envelope's lowest speed 5\.0 m/s",
    ):
        simulate_lap(envelope, track)
