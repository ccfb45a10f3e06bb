"""The driven lap (carparam.laptime.driven_lap): the reference vehicle FMU closed loop on known paths, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from manoeuvre_runs import run_case

from carparam.errors import InputFileError, StageError
from carparam.laptime.driven_lap import (
    DriverLostPath,
    DriverOptions,
    SteerMap,
    circle_path,
    corners,
    drive_path,
    drive_path_isolated,
    straight_path,
    target_profile,
)
from carparam.manoeuvres.analysis import analyse_acceleration, analyse_cornering
from carparam.manoeuvres.cases import acceleration_case, cornering_case
from carparam.stages.reference_manoeuvres import ManoeuvreOptions

CORNER_SPEED = 100.0 / 3.6  # [m/s]


@pytest.fixture(scope="module")
def setup(reference_car_built):
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car

    car = load_car(reference_car_built)
    exp = car.experiments["vehicle_dynamics"]
    mapping = read_experiment_mapping(exp["mapping"])
    options = ManoeuvreOptions.from_dict(car.stage_options("reference_manoeuvres"))
    sv = {
        "driveline_mode": 1.0,
        "speed_control": 0.0,
        "steer_mode": 0.0,
        "rack_ratio": options.rack_ratio_m_per_rad,
        "brake_bias_front": 0.6,
        "tc_slip_target": options.traction_control_slip_target,
        "downshift_enabled": 1.0,
    }
    return str(exp["fmu"]), mapping, options, sv


def _reference(fmu, mapping, case):
    return run_case(fmu, mapping, case)


@pytest.fixture(scope="module")
def cornering(setup):
    """The reference manoeuvre's steady-cornering limit at 100 km/h and its steer map."""
    fmu, mapping, options, _ = setup
    point = analyse_cornering(
        _reference(fmu, mapping, cornering_case(mapping, options, CORNER_SPEED)), options, CORNER_SPEED, 2.88
    )
    steer_map = SteerMap.from_table(np.full(len(point.ay_m_s2), CORNER_SPEED), point.ay_m_s2, point.steering_wheel_rad)
    return point, steer_map


def test_circle_settles_at_the_vehicles_own_steady_cornering_limit(setup, cornering):
    fmu, mapping, _, sv = setup
    point, steer_map = cornering
    radius = CORNER_SPEED**2 / point.ay_max_m_s2  # the limit of this radius is 100 km/h
    path = circle_path(radius, 1.05 * CORNER_SPEED)  # a target 5 % too fast: the driver must lower it
    lap = drive_path(
        fmu, mapping, path, DriverOptions(laps=3), start_values=sv, brake_pressure_max_pa=120e5, steer_map=steer_map
    )
    assert lap.retries > 0 and len(lap.lowered) == 1 and lap.lowered[0][2] < 1.0
    v = float(np.mean(lap.speed_m_s))
    # the speed it holds on the circle is the speed of its own steady-cornering limit (within 1 % in ay)
    assert v**2 / radius == pytest.approx(point.ay_max_m_s2, rel=0.01)
    assert np.max(np.abs(lap.path_error_m)) < 1.0
    assert lap.metrics["real_time_factor"] > 0


def test_straight_equals_the_reference_standing_start(setup):
    fmu, mapping, options, sv = setup
    ref = analyse_acceleration(_reference(fmu, mapping, acceleration_case(mapping, options)), options)
    target = np.full(801, 100.0)
    target[0] = 0.0  # standstill: launch control, then the target is never reached (full throttle)
    lap = drive_path(
        fmu, mapping, straight_path(800.0, target), DriverOptions(), start_values=sv, brake_pressure_max_pa=120e5
    )
    s = np.linspace(20.0, 780.0, 39)
    driven = np.interp(s, lap.s_m, lap.speed_m_s)
    standing = np.interp(s, ref.distance_m, ref.speed_m_s)
    np.testing.assert_allclose(driven, standing, rtol=2e-3)
    t_ref = np.interp(780.0, ref.distance_m, ref.time_s)
    assert np.interp(780.0, lap.s_m, lap.time_s) == pytest.approx(t_ref, rel=2e-3)


def test_lowering_a_corner_brakes_earlier_and_leaves_the_rest(setup):
    path = circle_path(50.0, 20.0)
    assert corners(path) == [(0, len(path.s_m))]
    line = straight_path(600.0, 60.0)
    kappa = np.where((line.s_m > 300) & (line.s_m < 400), 1 / 80.0, 0.0)
    v = np.where((line.s_m > 300) & (line.s_m < 400), 25.0, 60.0)
    bent = type(line)(line.name, line.s_m, line.x_m, line.y_m, line.heading_rad, kappa, v, line.ax_m_s2, 600.0, False)
    bent = bent.with_speed(np.minimum(v, np.sqrt(25.0**2 + 2 * 10.0 * np.abs(line.s_m - 350.0).clip(50.0) - 1000.0)))
    (a, b) = corners(bent)[0]
    low = target_profile(bent, {0: 0.9})
    np.testing.assert_allclose(low.speed_m_s[a + 5 : b - 5], 0.9 * bent.speed_m_s[a + 5 : b - 5])
    assert np.all(low.speed_m_s <= bent.speed_m_s + 1e-12)
    assert low.speed_m_s[0] == bent.speed_m_s[0] and low.speed_m_s[-1] == bent.speed_m_s[-1]
    first_lower = int(np.argmax(low.speed_m_s < bent.speed_m_s - 1e-9))
    assert first_lower < a  # the braking into the lowered corner starts before it


def test_driver_that_loses_the_path_is_stopped_with_distance_and_error(setup, cornering):
    fmu, mapping, _, sv = setup
    point, steer_map = cornering
    radius = CORNER_SPEED**2 / point.ay_max_m_s2
    opts = DriverOptions(lower_target=False, laps=2)
    with pytest.raises(
        DriverLostPath, match=r"at s = \d+\.\d m along the lap .*the driver lost the path: path error [+-]1\.\d\d m"
    ):
        drive_path(
            fmu,
            mapping,
            circle_path(radius, 1.1 * CORNER_SPEED),
            opts,
            start_values=sv,
            brake_pressure_max_pa=120e5,
            steer_map=steer_map,
        )


def test_track_the_vehicle_cannot_follow_at_any_speed(setup):
    fmu, mapping, _, sv = setup
    # tighter than the steering's lock allows at any speed
    opts = DriverOptions(speed_step=0.1, speed_factor_min=0.5, laps=2)
    with pytest.raises(
        StageError, match=r"at s = \d+\.\d m along the lap .*cannot follow the track at any speed tried"
    ):
        drive_path_isolated(fmu, mapping, circle_path(4.0, 8.0), opts, start_values=sv, brake_pressure_max_pa=120e5)


def test_mapping_without_the_position_signals(setup, tmp_path):
    fmu, mapping, _, sv = setup
    from dataclasses import replace

    bad = replace(mapping, signals={k: v for k, v in mapping.signals.items() if k != "yaw_angle"})
    with pytest.raises(InputFileError, match=r"\[signals\] yaw_angle missing; the driven lap reads them every step"):
        drive_path(fmu, bad, circle_path(50.0, 10.0), DriverOptions(), start_values=sv, brake_pressure_max_pa=120e5)


GT_CORNER_SPEED = 180.0 / 3.6  # [m/s] the fastest steady cornering limit gt-ref holds its speed to
GT_WEAVE_SPEED = 220.0 / 3.6  # [m/s] near its top speed (the steer map holds its 180 km/h block)


@pytest.fixture(scope="module")
def gt_setup(repo_root):
    """gt-ref's vehicle FMU (built if stale), start values and its steer map at 180 km/h."""
    import fcntl
    import os

    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car
    from refcar.build import build_car_fmus

    folder = repo_root / "data" / "cars" / "gt-ref"
    if os.environ.get("CARPARAM_FMUS_BUILT") != "1":
        (folder / "fmus").mkdir(exist_ok=True)
        with open(folder / "fmus" / ".build.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            build_car_fmus(folder, only=["vehicle_dynamics"])
    car = load_car(folder)
    exp = car.experiments["vehicle_dynamics"]
    mapping = read_experiment_mapping(exp["mapping"])
    options = ManoeuvreOptions.from_dict(car.stage_options("reference_manoeuvres"))
    sv = {
        "driveline_mode": 1.0,
        "speed_control": 0.0,
        "steer_mode": 0.0,
        "rack_ratio": options.rack_ratio_m_per_rad,
        "brake_bias_front": car.stage_options("braking")["brake_bias_front"],
        "tc_slip_target": options.traction_control_slip_target,
        "downshift_enabled": 1.0,
    }
    fmu = str(exp["fmu"])
    point = analyse_cornering(
        _reference(fmu, mapping, cornering_case(mapping, options, GT_CORNER_SPEED)), options, GT_CORNER_SPEED, 2.65
    )
    steer_map = SteerMap.from_table(
        np.full(len(point.ay_m_s2), GT_CORNER_SPEED), point.ay_m_s2, point.steering_wheel_rad
    )
    return fmu, mapping, sv, steer_map


def _lane_change(length_m: float, speed_m_s: float, offset_m: float, start_m: float, over_m: float):
    """An open straight with one smooth sideways step of ``offset_m`` from ``start_m`` over ``over_m``."""
    from carparam.laptime.driven_lap import DrivenPath, _heading

    p = straight_path(length_m, speed_m_s)
    u = np.clip((p.s_m - start_m) / over_m, 0.0, 1.0)
    y = offset_m * 0.5 * (1.0 - np.cos(2.0 * np.pi * u))
    h = _heading(p.x_m, y, False)
    return DrivenPath("lane change", p.s_m, p.x_m, y, h, np.gradient(h, p.s_m), p.speed_m_s, p.ax_m_s2, length_m, False)


def test_the_gt_settles_on_the_line_after_a_lane_change_near_its_top_speed(gt_setup):
    """gt-ref at 220 km/h after a 0.3 m lane change: with the pursuit from the pose the vehicle reaches
    in its response lag (prediction_time_s) or with the yaw-rate damping it settles on the line; from
    its present pose without yaw-rate damping it weaves."""
    fmu, mapping, sv, steer_map = gt_setup
    path = _lane_change(1400.0, GT_WEAVE_SPEED, 0.3, 100.0, 60.0)
    late = {}
    for tp, k_r in ((0.0, 0.0), (DriverOptions().prediction_time_s, 0.0), (0.0, 1.0), (0.1, 1.0)):
        lap = drive_path(
            fmu,
            mapping,
            path,
            DriverOptions(lower_target=False, prediction_time_s=tp, yaw_rate_gain=k_r),
            start_values=sv,
            brake_pressure_max_pa=120e5,
            steer_map=steer_map,
        )
        late[tp, k_r] = float(np.max(np.abs(lap.path_error_m[lap.time_s > 12.0])))
    assert DriverOptions().prediction_time_s == 0.1 and DriverOptions().yaw_rate_gain == 1.0
    assert late[0.1, 0.0] < 0.01  # settled: under 1 cm from 12 s on (measured 0.7 mm; the step ends at 2.6 s)
    assert late[0.0, 0.0] > 0.05  # the present pose's pursuit keeps weaving (measured 0.11 m)
    assert late[0.0, 1.0] < 0.01  # the yaw-rate damping alone settles it
    assert late[0.1, 1.0] < 0.01  # the defaults


def test_laps_fanned_out_on_the_pool_equal_the_laps_driven_here(setup, cornering):
    """drive_paths: one lap per pool worker, the same laps as drive_path in this process; a lap that
    loses the path raises its own error type with its distance."""
    from carparam.fmu.pool import FmuPool
    from carparam.laptime.driven_lap import drive_paths

    fmu, mapping, _, sv = setup
    point, steer_map = cornering
    common = dict(fmu_path=fmu, mapping=mapping, start_values=sv, brake_pressure_max_pa=120e5, steer_map=steer_map)
    jobs = [
        dict(common, path=straight_path(300.0, 40.0), options=DriverOptions()),
        dict(common, path=circle_path(60.0, 20.0), options=DriverOptions()),
    ]
    with FmuPool(2) as pool:
        fanned = drive_paths(jobs, pool)
        here = [drive_path(**job) for job in jobs]
        for a, b in zip(fanned, here):
            assert a.lap_time_s == b.lap_time_s and np.array_equal(a.speed_m_s, b.speed_m_s)
        radius = CORNER_SPEED**2 / point.ay_max_m_s2
        lost = dict(
            common, path=circle_path(radius, 1.1 * CORNER_SPEED), options=DriverOptions(lower_target=False, laps=2)
        )
        with pytest.raises(DriverLostPath, match=r"at s = \d+\.\d m along the lap .*the driver lost the path"):
            drive_paths([jobs[0], lost], pool)


def test_tight_hairpin_circle_far_below_the_steer_maps_speed_is_held_on_the_line(setup, cornering):
    """A 15 m circle at 8 m/s (ay = 8^2 / 15 = 4.3 m/s2, a quarter of the car's grip) with the map at 100 km/h.

    The geometric steer there is L / R = 4.6 x the map's at 100 km/h for the same ay (R = 180 m):
    the driver holds the line within the path-error limit without lowering, at the target speed.
    """
    fmu, mapping, _, sv = setup
    _, steer_map = cornering
    radius, v_target = 15.0, 8.0
    opts = DriverOptions(lower_target=False, laps=2)
    lap = drive_path(
        fmu,
        mapping,
        circle_path(radius, v_target),
        opts,
        start_values=sv,
        brake_pressure_max_pa=120e5,
        steer_map=steer_map,
    )
    assert lap.retries == 0 and lap.lowered == ()
    assert np.max(np.abs(lap.path_error_m)) < 0.5 * opts.path_error_limit_m
    assert float(np.mean(lap.speed_m_s)) == pytest.approx(v_target, rel=0.01)


def test_steer_map_adds_the_kinematic_steer_outside_its_speeds():
    # one block at 20 m/s: sw = 0.1 rad at 4 m/s2 (its limit), K = L / g_sw = 30 rad m
    m = SteerMap.from_table([20.0, 20.0], [2.0, 4.0], [0.05, 0.1], kinematic_rad_m=30.0)
    assert m.steering_wheel(20.0, 2.0) == pytest.approx(0.05)  # at the block's speed its own angle
    # at 10 m/s the same 2 m/s2 is a 50 m corner, not 200 m: + 30 x 2 x (1/100 - 1/400) = 0.45 rad
    assert m.steering_wheel(10.0, 2.0) == pytest.approx(0.05 + 0.45)
    assert m.steering_wheel(10.0, -2.0) == pytest.approx(-0.5)
    # at the limit: 0.1 + 30 x 4 x (1/100 - 1/400) = 1.0 rad; beyond the limit ay it is held
    assert m.limit_steering_wheel(10.0) == pytest.approx(1.0)
    assert m.steering_wheel(10.0, 6.0) == pytest.approx(1.0)
    # above the block: 30 x 2 x (1/1600 - 1/400) = -0.1125 rad less geometric steer
    assert m.steering_wheel(40.0, 2.0) == pytest.approx(0.05 - 0.1125)
    plain = SteerMap.from_table([20.0, 20.0], [2.0, 4.0], [0.05, 0.1])
    assert plain.steering_wheel(10.0, 2.0) == pytest.approx(0.05)  # K = 0: the block held
    # between two blocks the map is the blocks' linear interpolation with or without K
    two = SteerMap.from_table(
        [20.0, 20.0, 40.0, 40.0], [2.0, 4.0, 2.0, 4.0], [0.05, 0.1, 0.02, 0.04], kinematic_rad_m=30.0
    )
    assert two.steering_wheel(30.0, 2.0) == pytest.approx(0.035)
    assert two.limit_steering_wheel(30.0) == pytest.approx(0.07)


def test_steer_map_limit_body_slip_is_the_body_slip_at_each_speeds_largest_ay():
    speed = [20.0, 20.0, 20.0, 40.0, 40.0]
    ay = [4.0, 12.0, 8.0, 6.0, 14.0]
    sw = [0.02, 0.06, 0.04, 0.01, 0.03]
    beta = [-0.01, -0.05, -0.03, -0.02, -0.09]
    m = SteerMap.from_table(speed, ay, sw, beta)
    assert m.limit_body_slip(20.0) == pytest.approx(0.05)
    assert m.limit_body_slip(30.0) == pytest.approx(0.07)  # halfway between 0.05 and 0.09
    assert m.limit_body_slip(50.0) == pytest.approx(0.09)  # held beyond the fastest block
    assert SteerMap.from_table(speed, ay, sw).limit_body_slip(30.0) == float("inf")


def test_throttle_holds_while_the_body_slip_is_past_the_steady_limit():
    """Below the target speed the speed PI opens the throttle; past the steer map's steady-limit body
    slip it holds the last throttle (and its integral), below the limit again it opens."""
    from carparam.laptime.driven_lap import SIGNALS, _Driver

    v_target, v = 30.0, 29.6  # [m/s]
    path = straight_path(500.0, v_target)
    steer_map = SteerMap.from_table([v_target] * 2, [5.0, 10.0], [0.05, 0.1], [-0.02, -0.05])
    opts = DriverOptions(throttle_hold=True)
    drv = _Driver(path, opts, 2.6, 0.1, 120e5, 0.01, None, steer_map)
    y = [0.0] * len(SIGNALS)
    y[3] = y[5] = v

    def throttle(beta: float) -> float:
        y[8] = beta
        return drv.control(y, 100.0, False)[0]

    first = throttle(-0.03)  # inside the limit: P on the 0.4 m/s error (the integral starts at 0)
    assert first == pytest.approx(opts.speed_kp_per_m_s * 0.4)
    integral = drv.state[1]
    y[3] = y[5] = v - 0.2  # slower still: the PI alone would open further
    assert [throttle(-0.08) for _ in range(5)] == [first] * 5
    assert drv.state[1] == integral
    assert throttle(-0.03) > first + 0.1  # back inside the limit: 0.6 m/s error
    off = _Driver(path, opts.model_copy(update={"throttle_hold": False}), 2.6, 0.1, 120e5, 0.01, None, steer_map)
    y[8] = -0.08
    assert off.control(y, 100.0, False)[0] == pytest.approx(opts.speed_kp_per_m_s * 0.6)


def test_speed_integral_holds_on_the_rev_limiter():
    """Below the target at the rev limit the speed integral stays (the limiter, not the throttle, holds
    the speed); below the limit it grows by K_i,v (v_t - v) dt per step."""
    from carparam.laptime.driven_lap import SIGNALS, _Driver

    v_target, v, limit = 69.85, 69.75, 890.0  # [m/s], [m/s], [rad/s]
    opts = DriverOptions()
    drv = _Driver(straight_path(500.0, v_target), opts, 2.6, 0.1, 120e5, 0.01, None, None, (len(SIGNALS), limit))
    y = [0.0] * (len(SIGNALS) + 1)
    y[3] = y[5] = v
    y[-1] = limit + 2.0  # engine speed on the limiter
    throttles = [drv.control(y, 100.0, False)[0] for _ in range(50)]
    assert drv.state[1] == 0.0
    assert throttles == [pytest.approx(opts.speed_kp_per_m_s * (v_target - v))] * 50
    y[-1] = limit - 50.0
    for _ in range(50):
        drv.control(y, 100.0, False)
    assert drv.state[1] == pytest.approx(50 * opts.speed_ki_per_m * (v_target - v) * 0.01)


def test_steer_map_limit_rear_slip_is_the_rear_axles_slip_at_each_speeds_largest_ay():
    """|beta + x_r a / v^2| at each block's largest steady ay (tan form), linear between the speeds."""
    import math

    m = SteerMap.from_table(
        [20.0, 20.0, 40.0, 40.0], [4.0, 12.0, 6.0, 14.0], [0.02, 0.06, 0.01, 0.03], [0.01, -0.02, -0.02, -0.06]
    )
    x_r = -1.5  # [m] rear axle behind the CoG
    at20 = abs(math.atan(math.tan(-0.02) + x_r * 12.0 / 20.0**2))  # 0.0649 rad
    at40 = abs(math.atan(math.tan(-0.06) + x_r * 14.0 / 40.0**2))  # 0.0731 rad
    assert m.limit_rear_slip(20.0, x_r) == pytest.approx(at20)
    assert m.limit_rear_slip(30.0, x_r) == pytest.approx(0.5 * (at20 + at40))
    assert m.limit_body_slip(20.0) == pytest.approx(0.02)  # |signed body slip| at the limit
    assert SteerMap.from_table([20.0], [5.0], [0.05]).limit_rear_slip(20.0, x_r) == float("inf")


def _driver_signals(v, yaw_rate=0.0, vy=0.0):
    from carparam.laptime.driven_lap import SIGNALS

    y = [0.0] * len(SIGNALS)
    y[3], y[4], y[5], y[21] = v, vy, v, yaw_rate
    assert SIGNALS[21] == "yaw_rate"
    return y


def test_rear_axle_sliding_beyond_its_steady_limit_counter_steers_and_cuts_the_throttle():
    """Rear-axle slip angle atan((v_y + x_r r) / v_x) beyond the steady limit's: the steer moves by
    rear_slip_steer_gain x the excess / g_sw (towards the slide), the throttle by rear_slip_throttle_gain."""
    import math

    from carparam.laptime.driven_lap import _Driver

    v, x_r, g_sw = 30.0, -1.5, 0.1  # [m/s], [m], [1]
    steer_map = SteerMap.from_table([v] * 2, [5.0, 10.0], [0.05, 0.1], [-0.01, -0.03])
    lim = abs(math.atan(math.tan(-0.03) + x_r * 10.0 / v**2))
    opts = DriverOptions(yaw_rate_gain=0.0, rear_slip_throttle_gain=5.0)
    off = opts.model_copy(update={"rear_slip_steer_gain": 0.0, "rear_slip_throttle_gain": 0.0})
    path = straight_path(500.0, v + 1.0)  # below the target: the throttle opens

    def driver(o):
        return _Driver(path, o, 2.6, g_sw, 120e5, 0.01, None, steer_map, None, x_r)

    # rear axle at lim - 0.01 rad / lim + 0.02 rad (slip angle negative: a left-hand turn's)
    y_in = _driver_signals(v, vy=v * math.tan(-(lim - 0.01)))
    y_out = _driver_signals(v, vy=v * math.tan(-(lim + 0.02)))
    assert driver(opts).rear_slip_excess(y_in, v) == 0.0
    assert driver(opts).rear_slip_excess(y_out, v) == pytest.approx(-0.02, abs=1e-9)
    assert driver(opts).control(y_in, 100.0, False) == driver(off).control(y_in, 100.0, False)
    sliding, plain = driver(opts), driver(off)
    thr_out, _, sw_out = sliding.control(y_out, 100.0, False)
    thr_off, _, sw_off = plain.control(y_out, 100.0, False)
    assert sw_out - sw_off == pytest.approx(opts.rear_slip_steer_gain * -0.02 / g_sw, rel=1e-6)  # to the right
    assert thr_out == pytest.approx(thr_off * (1.0 - 5.0 * 0.02), rel=1e-6)
    assert sliding.state[1] == 0.0 < plain.state[1]  # the speed integral holds while the throttle is cut


def test_yaw_rate_term_is_the_filtered_gain_times_the_yaw_rate_error_of_the_path():
    """On a straight a yaw rate r gives the curvature -K_r r / v, through the first-order filter:
    after n steps K_r r / v (1 - (1 - dt / T)^n); the steer moves by L x that / g_sw."""
    from carparam.laptime.driven_lap import _Driver

    v, r, L, g_sw, dt = 40.0, 0.02, 2.6, 0.1, 0.01  # [m/s], [rad/s], [m], [1], [s]
    opts = DriverOptions(preview_time_s=5.0)  # a far pursuit point: its correction is small
    off = opts.model_copy(update={"yaw_rate_gain": 0.0})
    path = straight_path(2000.0, v)
    damped = _Driver(path, opts, L, g_sw, 120e5, dt, None, None)
    plain = _Driver(path, off, L, g_sw, 120e5, dt, None, None)
    y = _driver_signals(v, yaw_rate=r)
    for _ in range(10):
        sw_d = damped.control(y, 100.0, False)[2]
        sw_p = plain.control(y, 100.0, False)[2]
    a = dt / opts.yaw_rate_filter_time_s
    expected = -opts.yaw_rate_gain * r / v * (1.0 - (1.0 - a) ** 10)
    assert damped.state[6] == pytest.approx(expected, rel=1e-9)
    assert sw_d - sw_p == pytest.approx(L * expected / g_sw, rel=1e-6)  # turning left too fast: steer right


def test_speed_loop_feeds_forward_the_deceleration_ahead_and_tracks_the_nearer_target_speed():
    """A straight braking at 5 m/s2 from 200 m, then 10 m/s2 from 300 m (a_brake = 10 m/s2): the brake is
    (a_t(s + v T_lon) / a_brake + K_p (v - v_t(s + v T_fb))) p_max, hand values at 250 m."""
    from carparam.laptime.driven_lap import _Driver

    s_m = np.linspace(0.0, 500.0, 501)
    v2 = np.where(s_m < 200.0, 40.0**2, 40.0**2 - 2.0 * 5.0 * (s_m - 200.0))
    v2 = np.where(s_m < 300.0, v2, 40.0**2 - 2.0 * 5.0 * 100.0 - 2.0 * 10.0 * (s_m - 300.0))
    path = straight_path(500.0, np.sqrt(np.maximum(v2, 1.0)))

    def v_target(x):  # [m/s] the target speed, linear between the grid points as the driver reads it
        return float(np.interp(x, path.s_m, path.speed_m_s))

    opts = DriverOptions()
    assert opts.speed_feedback_preview_time_s < opts.speed_preview_time_s
    p_max, s = 120e5, 250.0
    v = 40.0
    for _ in range(50):  # the speed that is the target's at s + v T_fb
        v = v_target(s + v * opts.speed_feedback_preview_time_s)

    def brake(speed):
        drv = _Driver(path, opts, 2.6, 0.1, p_max, 0.01, None, None)
        y = [0.0] * 22
        y[3] = y[5] = speed
        return drv.control(y, s, False)[1]

    assert s + v * opts.speed_preview_time_s < 300.0  # the feed-forward point is in the 5 m/s2 zone
    assert brake(v) == pytest.approx(0.5 * p_max, rel=1e-6)  # on target: the feed-forward alone
    fast = v + 0.4  # [m/s]
    ev_fast = v_target(s + fast * opts.speed_feedback_preview_time_s) - fast  # about -0.40 m/s
    assert brake(fast) == pytest.approx((0.5 - opts.speed_kp_per_m_s * ev_fast) * p_max, rel=1e-6)
    # at the target speed of the feed-forward's point the car is slower than the nearer target: less brake
    v_lon = v
    for _ in range(50):
        v_lon = v_target(s + v_lon * opts.speed_preview_time_s)
    ev = v_target(s + v_lon * opts.speed_feedback_preview_time_s) - v_lon
    assert ev > 0.1
    assert brake(v_lon) == pytest.approx((0.5 - opts.speed_kp_per_m_s * ev) * p_max, rel=1e-6)
