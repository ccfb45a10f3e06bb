"""Lap options and numerics against hand answers: standing start, grip scale, banking, slope, energy, finiteness."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq
from synthetic_car import MASS, synthetic_parameters

from carparam.errors import InputFileError, StageError
from carparam.laptime.energy import lap_energy
from carparam.laptime.envelope import grip_scaled_model
from carparam.laptime.outputs import check_finite
from carparam.laptime.qss import LapTables, simulate_lap, speed_limit
from carparam.laptime.track import parse_track
from carparam.model import (
    DoubleTrackModel,
    G,
    GGVEnvelope,
    ModelOptions,
    build_envelope,
    solve_acceleration,
    solve_max_lateral,
)


@pytest.fixture(scope="module")
def flat_car():
    """Point mass, no aero: ay_max = mu g (less the ellipse's share for rolling resistance), ax constant."""
    return DoubleTrackModel(synthetic_parameters(), ModelOptions.point_mass(aero=False))


@pytest.fixture(scope="module")
def flat_envelope(flat_car):
    return build_envelope(flat_car, n_speeds=30, n_directions=36)


def stadium_csv(straight=2000.0, radius=150.0, n_per=400, z=None, banking=None) -> str:
    """A closed stadium as distance/curvature: straight, left half circle, straight, left half circle."""
    arc = math.pi * radius
    marks = [0.0, straight, straight + arc, 2 * straight + arc, 2 * straight + 2 * arc]
    # each segment's own curvature up to 1 um before the next one starts (a step, not a ramp)
    parts = [np.linspace(a, b - 1e-6, n_per) for a, b in zip(marks[:-1], marks[1:])]
    s = np.concatenate([*parts, [marks[-1]]])
    kappa = np.concatenate([np.full(n_per, k) for k in (0.0, 1 / radius, 0.0, 1 / radius)] + [[0.0]])
    cols, extra = ["s_m", "kappa_1pm"], []
    if z is not None:
        cols.append("z_m")
        extra.append(z(s))
    if banking is not None:
        cols.append("banking_rad")
        extra.append(banking(s))
    rows = [",".join(f"{v:.10g}" for v in row) for row in zip(s, kappa, *extra)]
    return ",".join(cols) + "\n" + "\n".join(rows) + "\n"


def circle_curvature_csv(radius, banking=None) -> str:
    length = 2 * math.pi * radius
    s = np.linspace(0, length, 9)
    extra = "" if banking is None else ",banking_rad"
    rows = [f"{x:.9f},{1 / radius:.12f}" + ("" if banking is None else f",{banking}") for x in s]
    return f"s_m,kappa_1pm{extra}\n" + "\n".join(rows) + "\n"


def _constant_drive_speed(env) -> float:
    """Highest envelope speed up to which the full-drive ax is its low-speed value [m/s]."""
    ax = env.ax_m_s2[:, 0]
    return float(env.speed_m_s[int(np.argmax(ax < ax[0] - 1e-9)) - 1])


# --- standing start --------------------------------------------------------------------------------
def test_standing_start_on_a_long_straight_equals_the_acceleration_run(flat_car, flat_envelope):
    track = parse_track(stadium_csv(), name="stadium", spacing_m=0.5)
    lap = simulate_lap(flat_envelope, track, standing_start=True)
    flying = simulate_lap(flat_envelope, track)
    run = solve_acceleration(flat_car, end_speed_m_s=0.99 * flat_envelope.top_speed_m_s)
    assert lap.speed_m_s[0] == 0.0 and lap.lap_time_s > flying.lap_time_s
    # up to the envelope's last speed with the full low-speed drive (above it the drive falls to 0 at
    # the top speed), long before the first corner's braking point: the time at each distance is the
    # acceleration run's
    keep = (lap.s_m > 5.0) & (lap.speed_m_s < _constant_drive_speed(flat_envelope)) & (lap.s_m < 1000.0)
    t_run = np.interp(lap.s_m[keep], run.distance_m, run.time_s)
    # constant ax (flat torque, no aero): t = sqrt(2 s / a) by hand as well
    a = flat_envelope.ax_m_s2[0, 0]
    assert_allclose(t_run, np.sqrt(2 * lap.s_m[keep] / a), rtol=2e-3)
    assert_allclose(lap.time_s[keep], t_run, rtol=2e-3)


# --- grip scale ---------------------------------------------------------------------------------------
def test_grip_scale_on_a_circle_moves_the_corner_speed_to_the_fixed_point(flat_car):
    radius = 80.0
    track = parse_track(circle_curvature_csv(radius), name="circle")
    speeds = {}
    for scale in (1.0, 0.9):
        car = grip_scaled_model(flat_car, scale)
        env = build_envelope(car, n_speeds=30, n_directions=36)
        lap = simulate_lap(env, track)
        v_star = brentq(lambda v, c=car: v - math.sqrt(radius * solve_max_lateral(c, [v]).ay_max_m_s2[0]), 5.0, 80.0)
        assert_allclose(lap.speed_m_s, v_star, rtol=2e-3)
        speeds[scale] = float(lap.speed_m_s.mean())
    # a grip-limited corner without aero: v = sqrt(mu g R), so 0.9 grip is sqrt(0.9) of the speed
    assert_allclose(speeds[0.9] / speeds[1.0], math.sqrt(0.9), rtol=1e-3)


def test_grip_scale_leaves_the_engine_limit_alone(flat_car):
    # with downforce, at 60-70 m/s the rear tyres hold more than the traction curve's 1800 N.m / 0.3 m
    aero_car = DoubleTrackModel(synthetic_parameters(), ModelOptions.point_mass())
    e1 = build_envelope(aero_car, speeds_m_s=[60.0, 70.0], n_directions=8)
    e2 = build_envelope(grip_scaled_model(aero_car, 0.8), speeds_m_s=[60.0, 70.0], n_directions=8)
    drag = (6000.0 - MASS * e1.ax_m_s2[:, 0]) / MASS
    assert np.all(drag > 0)  # the drive is 6000 N less drag and rolling: engine-limited
    assert_allclose(e2.ax_m_s2[:, 0], e1.ax_m_s2[:, 0], rtol=1e-9)  # unchanged by the grip
    # lateral, no aero: tyre-limited, scaled with the friction
    f1 = build_envelope(flat_car, speeds_m_s=[20.0, 40.0], n_directions=8)
    f2 = build_envelope(grip_scaled_model(flat_car, 0.8), speeds_m_s=[20.0, 40.0], n_directions=8)
    assert_allclose(f2.ay_m_s2[:, 2], 0.8 * f1.ay_m_s2[:, 2], rtol=1e-3)


def test_per_sector_grip_slows_only_its_sector(flat_envelope, flat_car):
    track = parse_track(stadium_csv(), name="stadium")
    wet = build_envelope(grip_scaled_model(flat_car, 0.8), n_speeds=30, n_directions=36)
    b = (track.length_m / 2,)
    dry = simulate_lap(flat_envelope, track, sectors_m=b)
    mixed = simulate_lap(flat_envelope, track, sectors_m=b, sector_envelopes=[flat_envelope, wet])
    # the second half circle lies in sector 2: its speed drops by sqrt(0.8); the first half circle's holds
    first_arc = (track.s_m > 2100) & (track.s_m < 2400)
    second_arc = track.s_m > track.length_m - 300
    assert_allclose(mixed.speed_m_s[first_arc], dry.speed_m_s[first_arc], rtol=1e-9)
    assert_allclose(mixed.speed_m_s[second_arc] / dry.speed_m_s[second_arc], math.sqrt(0.8), rtol=2e-3)
    with pytest.raises(StageError, match="1 sector envelopes for 2 sectors"):
        simulate_lap(flat_envelope, track, sectors_m=b, sector_envelopes=[wet])


# --- banking and slope --------------------------------------------------------------------------------
@pytest.mark.parametrize("bank_deg", [10.0, -8.0])
def test_banked_circle_runs_at_the_classic_banked_curve_speed(flat_envelope, bank_deg):
    radius, phi = 100.0, math.radians(bank_deg)
    track = parse_track(circle_curvature_csv(radius, banking=phi), name="banked")
    lap = simulate_lap(flat_envelope, track)
    mu = float(flat_envelope.ay_max(40.0)) / G  # flat-road grip (no aero: the same at every speed)
    # Coulomb friction on a banked curve: v^2 = R g (sin b + mu cos b) / (cos b - mu sin b)
    v_hand = math.sqrt(radius * G * (math.sin(phi) + mu * math.cos(phi)) / (math.cos(phi) - mu * math.sin(phi)))
    assert_allclose(lap.speed_m_s, v_hand, rtol=1e-4)


def test_slope_takes_g_sin_theta_off_the_acceleration(flat_envelope):
    grade, straight = 0.05, 2000.0
    radius = 150.0
    arc = math.pi * radius

    def climb(s):  # up the first straight, level on the arcs, down the second straight
        up = np.clip(s, 0.0, straight) * grade
        down = np.clip(s - (straight + arc), 0.0, straight) * grade
        return up - down

    flat = simulate_lap(flat_envelope, parse_track(stadium_csv(), name="flat"), standing_start=True)
    hill = simulate_lap(flat_envelope, parse_track(stadium_csv(z=climb), name="hill"), standing_start=True)
    # on the climb, at speeds where the flat car's drive ax is constant (below the rev limit's approach)
    keep = (flat.s_m > 20.0) & (flat.s_m < 600.0) & (flat.speed_m_s < _constant_drive_speed(flat_envelope))
    s = flat.s_m[keep]
    # constant ax on the flat: d(v_flat^2 - v_hill^2)/ds = 2 g sin(theta) along the climb
    sin_t = math.sin(math.atan(grade))
    gap = flat.speed_m_s[keep] ** 2 - hill.speed_m_s[keep] ** 2
    assert_allclose(gap - gap[0], 2 * G * sin_t * (s - s[0]), rtol=1e-6, atol=1e-6)


def test_a_slope_the_car_cannot_climb_is_an_error_naming_the_point(flat_envelope):
    def wall(s):  # a 300 % ramp from s = 50 m to 350 m, and back down on the other straight
        return np.clip(s - 50.0, 0.0, 300.0) * 3.0 - np.clip(s - 2600.0, 0.0, 300.0) * 3.0

    track = parse_track(stadium_csv(z=wall), name="wall")
    with pytest.raises(StageError, match=r"wall: the lap's speed at s = 1\d\d\.\d m is 0\.0 m/s"):
        simulate_lap(flat_envelope, track, standing_start=True)


# --- numerics: no inf, no NaN ----------------------------------------------------------------------------
def _falling_envelope():
    """A hand-made envelope whose ay_max falls linearly to 0 at the top speed (the double track at v_max)."""
    v = np.linspace(5.0, 85.0, 17)
    th = 2 * np.pi * np.arange(36) / 36
    ay_top = 20.0 * (85.0 - v) / 80.0
    ax = np.outer(np.full_like(v, 8.0), np.cos(th))
    ay = np.outer(ay_top, np.sin(th))
    return GGVEnvelope(v, th, ax, ay, 85.0)


def test_near_straight_where_ay_max_reaches_zero_has_its_exact_speed():
    env = _falling_envelope()
    tables = LapTables.from_envelope(env)
    kappa = np.array([1e-12, 1e-9, 1e-6, 1e-3])
    got = speed_limit(tables, kappa)
    # by hand: 20 (85 - v) / 80 = v^2 kappa, i.e. kappa v^2 + v / 4 - 85 / 4 = 0
    want = (-0.25 + np.sqrt(0.0625 + 4 * kappa * 85 / 4)) / (2 * kappa)
    want = np.where(kappa < 1e-8, 85.0 - 4 * 85.0**2 * kappa, want)  # series where the formula itself cancels
    assert np.all(np.isfinite(got)) and np.all(got > 0)
    assert_allclose(got, np.minimum(want, 85.0), rtol=1e-9)


def test_a_lap_on_such_an_envelope_publishes_finite_numbers():
    env = _falling_envelope()
    n = 400
    s = np.linspace(0, 2 * math.pi * 2000.0, n)
    track = parse_track(
        "s_m,kappa_1pm\n" + "\n".join(f"{x:.6f},{1 / 2000.0:.12f}" for x in s), name="big", spacing_m=5.0
    )
    lap = simulate_lap(env, track)
    assert math.isfinite(lap.lap_time_s) and all(math.isfinite(t) for t in lap.sector_times_s)
    assert np.all(np.isfinite(lap.speed_m_s)) and np.all(lap.speed_m_s > 0)


def test_check_finite_names_the_entry():
    with pytest.raises(StageError, match=r"summary\.sector_times\[1\] = nan; expected a finite number"):
        check_finite({"lap_time": 1.0, "sector_times": [1.0, float("nan")]})
    with pytest.raises(StageError, match=r"summary\.energy\.traction_work = inf"):
        check_finite({"energy": {"traction_work": float("inf")}})


# --- energy ---------------------------------------------------------------------------------------------
def test_energy_of_a_constant_speed_circle_is_the_rolling_resistance_work(flat_car, flat_envelope):
    radius = 80.0
    track = parse_track(circle_curvature_csv(radius), name="circle")
    lap = simulate_lap(flat_envelope, track)
    e = lap_energy(flat_car, lap, drivetrain_efficiency=0.9)
    # no aero, constant speed: the driveline delivers c_rr m g per metre (flat 0.012 rolling coefficient)
    w_hand = 0.012 * MASS * G * track.length_m
    assert_allclose(e.driveline_work_j, w_hand, rtol=1e-6)
    assert e.engine_energy_j is not None
    assert_allclose(e.engine_energy_j, w_hand / 0.9, rtol=1e-6)
    assert e.braking_work_j == 0.0
    assert "no fuel-consumption map" in e.fuel_note


def test_energy_of_a_standing_start_is_at_least_the_kinetic_energy(flat_car, flat_envelope):
    track = parse_track(stadium_csv(), name="stadium")
    lap = simulate_lap(flat_envelope, track, standing_start=True)
    e = lap_energy(flat_car, lap)
    # work in = rolling losses + braking; at least the kinetic energy at the top of the first straight
    assert e.driveline_work_j > 0.5 * MASS * lap.speed_m_s.max() ** 2
    assert e.braking_work_j > 0 and e.engine_energy_j is None


# --- track file errors --------------------------------------------------------------------------------
def test_decimal_comma_file_gets_a_hint():
    text = "x_m;y_m;w_tr_right_m;w_tr_left_m\n12,5;3,0;5,0;5,0\n"
    with pytest.raises(InputFileError, match=r"^t\.csv:1: header .*it looks like decimal commas: write numbers with"):
        parse_track(text, where="t.csv")
    text = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n12,5;3,0;5,0;5,0\n"
    with pytest.raises(InputFileError, match=r"^t\.csv:2: 5 fields in .*it looks like decimal commas"):
        parse_track(text, where="t.csv")


def test_row_errors_name_the_line_as_an_editor_counts_it():
    text = "# my circuit\n\n# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,5,5\n\n100,0,5,5\n100,abc,5,5\n"
    with pytest.raises(InputFileError, match=r"^t\.csv:7: '100,abc,5,5'; expected numbers$"):
        parse_track(text, where="t.csv")
    text = "s_m,kappa_1pm\n# comment\n0,0.01\n10,0.01\n10,0.01\n20,0.01\n"
    with pytest.raises(InputFileError, match=r"^t\.csv:5: s_m not strictly increasing at lines 4-5"):
        parse_track(text, where="t.csv")


def test_corner_too_tight_names_the_file_line_and_radius_as_read(tmp_path, flat_envelope):
    # a centre line around a 1 m radius, 0.1 m apart: the car needs about 1.7 m at 5 m/s; the message gives
    # the curvature estimate's radius and the one the file's points lie on
    f = tmp_path / "tiny.csv"
    th = 2 * np.pi * np.arange(63) / 63
    rows = [f"{math.cos(t):.6f},{math.sin(t):.6f},2,2" for t in th]
    f.write_text("# a roundabout\n# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n")
    from carparam.laptime.track import read_track

    with pytest.raises(InputFileError) as err:
        simulate_lap(flat_envelope, read_track(f, spacing_m=0.1))
    assert re.match(
        rf"^{re.escape(str(f))}:(\d+): corner at s = \d+\.\d m of radius \d+\.\d\d m is tighter than the car can turn .*"
        r"; the file's points there \(line \1\) lie on a circle of radius 1\.00 m$",
        str(err.value),
    ), str(err.value)
    assert err.value.line is not None and 3 <= err.value.line <= 65


def test_banking_in_degrees_is_refused():
    with pytest.raises(InputFileError, match=r"^t\.csv:2: banking_rad = 12\.0; expected a cross slope in radians"):
        parse_track(circle_curvature_csv(50.0, banking=12.0), where="t.csv")


def test_elevation_of_a_centre_line_file_is_read_along_the_distance():
    radius, n = 200.0, 360
    th = 2 * np.pi * np.arange(n) / n
    rows = [f"{radius * math.cos(t):.6f},{radius * math.sin(t):.6f},5,5,{10 * math.sin(t):.6f}" for t in th]
    track = parse_track("# x_m,y_m,w_tr_right_m,w_tr_left_m,z_m\n" + "\n".join(rows), name="hill")
    phase = track.s_m / track.length_m * 2 * np.pi
    assert track.elevation_m is not None
    assert_allclose(track.elevation_m, 10 * np.sin(phase), atol=1e-3)
    # slope: dz/ds = 10 cos(phase) / R; z is linear between the file's points h = 3.5 m apart, so the
    # slope is the chord's, within z'' h / 2 = 10 / R^2 x 1.75 m = 4.4e-4 of the tangent's
    assert_allclose(np.tan(track.slope_rad), 10 * np.cos(phase) / radius, atol=4.4e-4)
    assert track.banking_rad is None


def test_a_non_finite_trace_value_is_an_error_naming_the_point(flat_envelope, tmp_path):
    from dataclasses import replace

    from carparam.laptime.outputs import write_lap_outputs

    track = parse_track(circle_curvature_csv(80.0), name="circle")
    lap = simulate_lap(flat_envelope, track)
    ax = lap.ax_m_s2.copy()
    ax[7] = np.nan
    with pytest.raises(StageError, match=rf"circle: ax at s = {lap.s_m[7]:.1f} m is nan; expected a finite number"):
        write_lap_outputs(replace(lap, ax_m_s2=ax), track, flat_envelope, tmp_path)
    assert not (tmp_path / "laptime" / "circle" / "lap.csv").exists()


def test_lap_csv_carries_the_road_shape(flat_envelope, tmp_path):
    from carparam.laptime.outputs import write_lap_outputs

    track = parse_track(circle_curvature_csv(100.0, banking=0.1), name="banked")
    write_lap_outputs(simulate_lap(flat_envelope, track), track, flat_envelope, tmp_path)
    data = np.genfromtxt(tmp_path / "laptime" / "banked" / "lap.csv", delimiter=",", names=True)
    names = data.dtype.names or ()
    assert names[-1] == "banking_rad" and "z_m" not in names
    assert_allclose(data["banking_rad"], 0.1)
