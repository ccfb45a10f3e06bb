"""Upshifts on the QSS lap (carparam.laptime.qss.Upshifts): the forward pass against closed-form runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_laptime import circle_csv

from carparam.errors import StageError
from carparam.laptime.qss import LapTables, Upshifts, simulate_on_tables
from carparam.laptime.track import parse_track

A_DRIVE = 5.0  # [m/s2] the table's drive acceleration at every speed and lateral fraction
V_SHIFT = 30.0  # [m/s] the upshift's request
C_COAST = 1.0  # [m/s2] coasting deceleration (drag, rolling) during a cut


@pytest.fixture(scope="module")
def track():
    """A 300 m circle: with an ay capacity of 1e4 m/s2 its lateral demand changes nothing."""
    return parse_track(circle_csv(300.0, n=600), smoothing_m=0.0)


def _tables():
    v = np.linspace(0.0, 200.0, 21)
    ones = np.ones((len(v), 41))
    return LapTables(v, np.full(len(v), 1e4), A_DRIVE * ones, 30.0 * ones, 200.0)


def _upshifts(loss_time_s=0.0, profile=None):
    grid = np.linspace(0.0, 200.0, 21)
    return Upshifts((V_SHIFT,), (loss_time_s,), (profile,), grid, np.full(len(grid), -C_COAST))


def _standing_lap_time(track, upshifts=None) -> float:
    which = np.zeros(len(track.s_m), dtype=int)
    return simulate_on_tables([_tables()], which, track, standing_start=True, upshifts=upshifts).lap_time_s


def _remaining_time(v_from: float, distance_m: float) -> float:
    """Time to cover ``distance_m`` from ``v_from`` at A_DRIVE [s]."""
    return (-v_from + math.sqrt(v_from**2 + 2.0 * A_DRIVE * distance_m)) / A_DRIVE


def test_a_cut_coasts_for_its_loss_time_then_drives_on(track):
    """Standing start at constant drive a: the upshift at v_s coasts at -c for T, then drives again:
    t = v_s / a + T + t_rest(v_s - c T, D - v_s^2 / (2 a) - (v_s T - c T^2 / 2))."""
    loss = 0.2  # [s]
    d = track.length_m
    assert _standing_lap_time(track) == pytest.approx(math.sqrt(2.0 * d / A_DRIVE), rel=1e-6)
    s_shift = V_SHIFT**2 / (2.0 * A_DRIVE)
    d_coast = V_SHIFT * loss - 0.5 * C_COAST * loss**2
    expected = V_SHIFT / A_DRIVE + loss + _remaining_time(V_SHIFT - C_COAST * loss, d - s_shift - d_coast)
    # the request comes at the end of the step that reaches v_s (1 m grid): within 1 ms of the closed form
    assert _standing_lap_time(track, _upshifts(loss)) == pytest.approx(expected, abs=1e-3)


def test_a_profile_drives_its_fraction_of_the_acceleration_at_the_request(track):
    """A profile keeping half the drive for 0.4 s: a / 2 over 0.4 s from v_s, then a again."""
    tau = 0.4  # [s]
    d = track.length_m
    profile = (np.array([0.0, tau]), np.array([0.5, 0.5]))
    s_shift = V_SHIFT**2 / (2.0 * A_DRIVE)
    v1 = V_SHIFT + 0.5 * A_DRIVE * tau
    d1 = V_SHIFT * tau + 0.25 * A_DRIVE * tau**2
    expected = V_SHIFT / A_DRIVE + tau + _remaining_time(v1, d - s_shift - d1)
    assert _standing_lap_time(track, _upshifts(profile=profile)) == pytest.approx(expected, abs=1e-3)


def test_upshifts_need_one_loss_time_and_profile_per_speed():
    grid = np.linspace(0.0, 100.0, 5)
    with pytest.raises(StageError, match=r"upshifts: 2 speeds \[30.0, 20.0\] m/s.*expected increasing speeds"):
        Upshifts((30.0, 20.0), (0.1, 0.1), (None, None), grid, -np.ones(5))
    with pytest.raises(StageError, match=r"1 loss times and 2 profiles"):
        Upshifts((20.0, 30.0), (0.1,), (None, None), grid, -np.ones(5))


def test_from_model_puts_the_upshifts_where_the_acceleration_solve_does():
    """Without a standing start in the workbook: where the driven wheels' rim speed v (1 + slip(v))
    reaches each shift wheel speed x R, the acceleration solve's speeds on its 600-speed grid (within
    0.05 m/s), each cut for the shift time; the coast is drag and rolling resistance (< 0)."""
    from synthetic_car import synthetic_parameters

    from carparam.model import DoubleTrackModel, ModelOptions
    from carparam.model.solvers import drive_acceleration_table, top_speed, upshift_speeds

    model = DoubleTrackModel(synthetic_parameters(), ModelOptions(drive_slip_limit=0.08))
    assert model.params.launch is None and len(model.params.shift_wheel_speed_rad_s) > 0
    grid = np.linspace(0.0, top_speed(model), 600)
    fine = upshift_speeds(model, grid, drive_acceleration_table(model, grid, None)[1], None)[0]
    up = Upshifts.from_model(model)
    np.testing.assert_allclose(up.speed_m_s, fine, atol=0.05)
    rim = model.params.shift_wheel_speed_rad_s * model.params.rolling_radius_rear_m
    assert np.all(np.asarray(up.speed_m_s) < rim)  # the wheels slip: the car is slower than its rim
    assert up.loss_time_s == (model.params.shift_time_s or 0.0,) * len(rim) and up.profiles == (None,) * len(rim)
    assert np.all(up.coast_ax_m_s2[1:] < 0.0)
