"""Racing lines: the circle's fixed point on every line, minimum time vs minimum curvature, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq
from synthetic_car import T_F, synthetic_parameters

from carparam.errors import InputFileError
from carparam.laptime import min_time
from carparam.laptime.layout import HAIRPINS, centre_line_csv
from carparam.laptime.qss import simulate_lap
from carparam.laptime.racing_line import LINE_METHODS, compute_racing_line, default_line_margin_m
from carparam.laptime.track import parse_track
from carparam.model import DoubleTrackModel, ModelOptions, build_envelope, solve_max_lateral

#: a short circuit with a 15 m hairpin, 30 m corners both ways and a 50 m one, 12 m wide


@pytest.fixture(scope="module")
def car():
    return DoubleTrackModel(synthetic_parameters(), ModelOptions())


@pytest.fixture(scope="module")
def envelope(car):
    return build_envelope(car, n_speeds=20, n_directions=36)


def circle_csv(radius, half_width, n=200):
    th = 2 * np.pi * np.arange(n) / n
    rows = [f"{radius * math.cos(t):.6f},{radius * math.sin(t):.6f},{half_width},{half_width}" for t in th]
    return "# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n"


def test_default_margin_is_half_the_car_track_plus_safety():
    assert_allclose(default_line_margin_m(synthetic_parameters(), safety_m=0.3), T_F / 2 + 0.3)


@pytest.mark.parametrize("method", LINE_METHODS)
def test_circle_runs_at_the_fixed_point_on_every_line(method, car, envelope):
    radius, half_width, margin = 60.0, 4.0, 1.3
    track = parse_track(circle_csv(radius, half_width), name="circle", spacing_m=1.0)
    line = compute_racing_line(track, method, margin_m=margin, envelope=envelope)
    # anticlockwise: the least curved line runs along the outer (right) edge; the quickest along the
    # inner one (at the cornering limit the lap time 2 pi R / sqrt(R ay_max) grows with R)
    room = half_width - margin
    r_line = {"centre": radius, "min-curvature": radius + room, "min-time": radius - room}[method]
    assert_allclose(line.track.length_m, 2 * math.pi * r_line, rtol=1e-3)
    lap = simulate_lap(envelope, line.track)
    v_star = brentq(lambda v: v - math.sqrt(r_line * solve_max_lateral(car, [v]).ay_max_m_s2[0]), 5.0, 80.0)
    assert_allclose(lap.speed_m_s, v_star, rtol=3e-3)
    assert_allclose(line.offset_m, radius - r_line, atol=0.02)
    if method == "min-time":
        # IPOPT converges here, its own lap time is the QSS lap's on its line, and the line search keeps it
        assert line.stats["ipopt_status"] == "Solve_Succeeded"
        assert_allclose(line.stats["qss_lap_time_s"], line.stats["ocp_qss_lap_time_s"], rtol=1e-6)
        assert_allclose(line.stats["ocp_lap_time_s"], lap.lap_time_s, rtol=1e-3)


def test_min_curvature_and_min_time_beat_the_centre_line(envelope):
    track = parse_track(centre_line_csv(HAIRPINS, step_m=5.0), name="hairpins")
    margin = 1.3
    laps = {}
    for method in LINE_METHODS:
        line = compute_racing_line(track, method, margin_m=margin, envelope=envelope)
        assert np.all(line.offset_m <= 6.0 - margin + 1e-6) and np.all(line.offset_m >= -(6.0 - margin) - 1e-6)
        laps[method] = simulate_lap(envelope, line.track).lap_time_s
        if method == "min-time":
            assert line.stats["converged"], line.stats["ipopt_status"]
            ocp_line_lap = line.stats["ocp_qss_lap_time_s"]
    assert laps["min-curvature"] < 0.97 * laps["centre"]
    assert laps["min-time"] <= laps["min-curvature"]
    # the optimiser's own line, before the line search, laps faster than the min-curvature line
    assert ocp_line_lap < laps["min-curvature"] - 0.05
    mc = compute_racing_line(track, "min-curvature", margin_m=margin)
    assert np.sum(mc.track.kappa_1pm**2) < 0.8 * np.sum(track.kappa_1pm**2)
    assert 0 < mc.max_offset_m <= 6.0 - margin + 1e-6


def test_min_time_that_stops_early_is_reported_and_never_slower(envelope, monkeypatch):
    monkeypatch.setitem(min_time.MIN_TIME_DEFAULTS, "max_iter", 3)
    track = parse_track(centre_line_csv(HAIRPINS, step_m=5.0), name="hairpins")
    line = compute_racing_line(track, "min-time", margin_m=1.3, envelope=envelope)
    mc = compute_racing_line(track, "min-curvature", margin_m=1.3)
    assert line.stats["converged"] is False
    assert line.stats["ipopt_status"] == "Maximum_Iterations_Exceeded"
    assert "IPOPT Maximum_Iterations_Exceeded" in line.stats["kept"]
    # the published line is the line search's pick among the start and blends with the last iterates, said so
    laps = line.stats["line_search_lap_times_s"]
    lap = simulate_lap(envelope, line.track).lap_time_s
    assert_allclose(lap, laps[line.stats["line_search"]], rtol=1e-12)
    assert_allclose(laps["min-curvature"], simulate_lap(envelope, mc.track).lap_time_s, rtol=1e-12)
    assert {"optimiser 1", "stage-1 1", "optimiser 0.5"} <= set(laps)
    assert lap == min(laps.values()) <= laps["min-curvature"]
    assert_allclose(line.stats["gain_over_min_curvature_s"], laps["min-curvature"] - lap, rtol=1e-12)
    if line.stats["line_search"] == "min-curvature":
        assert line.stats["kept"].startswith("min-curvature line: no blend with the optimiser's lines was faster")
        assert_allclose(line.offset_m, mc.offset_m)


def test_margin_wider_than_the_track_somewhere_names_the_distance():
    lines = centre_line_csv(HAIRPINS, step_m=5.0, half_width_m=6.0).splitlines()
    row = lines[41].split(",")
    lines[41] = ",".join(row[:2] + ["1.000", "1.000"])
    track = parse_track("\n".join(lines) + "\n", name="narrow")
    with pytest.raises(
        InputFileError,
        match=r"narrow: line margin 1\.30 m on each side is wider than the track at s = 192\.1 m \(2\.01 m wide: right 1\.01 m, left 1\.01 m\); expected a margin <= 1\.01 m",
    ):
        compute_racing_line(track, "min-curvature", margin_m=1.3)
    with pytest.raises(
        InputFileError, match=r"narrow: the track is narrower than the car: 2\.01 m wide at s = 192\.1 m"
    ):
        compute_racing_line(track, "min-curvature", margin_m=0.5, car_width_m=3.0)


def test_a_track_without_widths_takes_only_the_centre_line():
    text = "s_m,kappa_1pm\n" + "\n".join(f"{x:.9f},{1 / 50.0:.12f}" for x in np.linspace(0, 2 * math.pi * 50, 9))
    track = parse_track(text, name="curvature-only")
    assert compute_racing_line(track, "centre", margin_m=1.0).max_offset_m == 0.0
    with pytest.raises(
        InputFileError,
        match=r"curvature-only: the track has no widths \(no columns w_tr_right_m, w_tr_left_m.*; line 'min-curvature' needs",
    ):
        compute_racing_line(track, "min-curvature", margin_m=1.0)
    with pytest.raises(ValueError, match=r"line method 'fastest'; expected one of centre, min-curvature, min-time"):
        compute_racing_line(track, "fastest", margin_m=1.0)


def test_lateral_share_inverts_a_table_row():
    # a row falling linearly, ax(f) = ax0 (1 - f): the largest f reaching u ax0 is 1 - u
    u = np.linspace(0.0, 1.0, 11)
    assert_allclose(min_time.lateral_share(np.linspace(8.0, 0.0, 41), u), (1.0 - u) ** 2, atol=1e-12)
    # an elliptic row on 41 nodes: exact at the nodes, the chord between them
    f = np.linspace(0.0, 1.0, 41)
    row = 5.0 * np.sqrt(1.0 - f**2)
    assert_allclose(min_time.lateral_share(row, row / 5.0), f**2, atol=1e-12)
    # a row that still reaches 3 m/s2 at f = 1 (braking at the cornering limit): share 1 up to u = 0.3
    assert_allclose(min_time.lateral_share(np.linspace(10.0, 3.0, 41), [0.0, 0.3, 0.65]), [1.0, 1.0, 0.25])


def test_min_time_envelope_is_the_qss_tables(envelope):
    from carparam.laptime.qss import LapTables

    tab = min_time.table_envelope(envelope)
    fns = min_time.envelope_functions(tab)
    t = LapTables.from_envelope(envelope)
    # the tables reach the top speed: they end below the first speed with less than 0.5 m/s2 of drive left
    k = int(np.argmax(t.ax_drive_m_s2[:, 0] < 0.5))
    assert t.ax_drive_m_s2[k - 1, 0] >= 0.5 and tab.speed_m_s[-1] == t.speed_m_s[k - 1]
    assert tab.speed_m_s[-1] > 0.998 * envelope.top_speed_m_s
    # the interpolants pass through the QSS tables at their speeds and, between them, through the
    # tables' linear interpolation at the problem's added speeds
    assert_allclose([float(fns[0](v)) for v in tab.speed_m_s], np.interp(tab.speed_m_s, t.speed_m_s, t.ay_max_m_s2))
    assert_allclose([float(fns[2](v)) for v in t.speed_m_s[:k]], t.ax_brake_m_s2[:k].max(axis=1), rtol=1e-9)
    inner = slice(len(min_time._USAGE_BELOW), len(tab.usage) - len(min_time._USAGE_ABOVE))
    for v in (t.speed_m_s[0], t.speed_m_s[k // 2], t.speed_m_s[k - 1]):
        i = int(np.argmin(np.abs(tab.speed_m_s - v)))
        got = [float(fns[3]([v, u])) for u in tab.usage[inner]]
        assert_allclose(
            got,
            min_time.lateral_share(t.ax_drive_m_s2[int(np.argmin(np.abs(t.speed_m_s - v)))], tab.usage[inner]),
            atol=1e-9,
        )
        assert_allclose(got, tab.lateral_drive[i, inner], atol=1e-9)


def test_min_time_envelope_between_the_nodes_is_within_the_documented_bounds(envelope):
    # between the nodes: the boundary distance to the QSS region, both ways, up to the tables' top
    err = min_time.envelope_error(envelope, min_time.table_envelope(envelope))
    assert err["tighter_m_s2"] < 0.6 and err["looser_m_s2"] < 3.6
    assert err["speed_range_m_s"][1] > 0.998 * envelope.top_speed_m_s


@pytest.mark.slow
def test_min_time_is_never_slower_than_min_curvature_on_the_shipped_circuit(envelope):
    from carparam.laptime.track import read_track

    track = read_track("data/tracks/carparam_park.csv")
    mt = compute_racing_line(track, "min-time", margin_m=1.3, envelope=envelope)
    mc = compute_racing_line(track, "min-curvature", margin_m=1.3)
    lap_mt = simulate_lap(envelope, mt.track).lap_time_s
    lap_mc = simulate_lap(envelope, mc.track).lap_time_s
    assert lap_mt <= lap_mc
    assert_allclose(lap_mt, mt.stats["qss_lap_time_s"], rtol=1e-12)
    assert_allclose(mt.stats["gain_over_min_curvature_s"], lap_mc - lap_mt, rtol=1e-9, atol=1e-12)
    left, right = track.width_left_m, track.width_right_m
    assert left is not None and right is not None
    assert np.all(mt.offset_m <= left - 1.3 + 1e-6) and np.all(mt.offset_m >= -(right - 1.3) - 1e-6)
