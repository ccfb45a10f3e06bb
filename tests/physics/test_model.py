"""The simplified double-track model against hand calculations on a synthetic car."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from synthetic_car import (
    BRAKE_T,
    K_ARB,
    K_HEAVE,
    K_SPRING,
    K_TYRE,
    MASS,
    MR_ARB,
    MU,
    R_ROLL,
    T_F,
    T_R,
    TORQUE,
    W_F,
    W_R,
    A,
    G,
    H,
    L,
    synthetic_doc,
    synthetic_network,
    synthetic_parameters,
)

from carparam.errors import StageError
from carparam.model import (
    MODEL_KEYS,
    DoubleTrackModel,
    ModelOptions,
    build_envelope,
    limit_acceleration,
    solve_acceleration,
    solve_braking,
    solve_max_lateral,
)
from carparam.model.solvers import bracketed_root

NO_AERO = dict(aero=False, rolling_resistance=0.0, steer_projection=False, body_slip_frame=False)
#: wheels without slip and without tyre deflection under load (the hand formulas' rigid wheel)
RIGID = dict(wheel_slip=False, loaded_radius=False)


def model(doc=None, network=None, **opts):
    return DoubleTrackModel(synthetic_parameters(doc, network=network), ModelOptions(**opts))


# --- lateral limit --------------------------------------------------------------------------------
def test_no_aero_no_load_transfer_ay_max_is_mu_g():
    m = model(synthetic_doc(d1=0.2), load_transfer=False, **NO_AERO)
    lat = solve_max_lateral(m, [10.0, 30.0, 60.0])
    assert_allclose(lat.ay_max_m_s2, MU * G, rtol=1e-7)


def test_load_transfer_alone_leaves_mu_g_for_a_load_insensitive_tyre():
    m = model(synthetic_doc(d1=0.0), **NO_AERO)
    lat = solve_max_lateral(m, [20.0, 50.0])
    assert_allclose(lat.ay_max_m_s2, MU * G, rtol=1e-7)
    # ... while the loads do move: outer minus inner front = 2 lambda_f m ay h / t_f
    assert np.all(lat.fz_n[0] - lat.fz_n[1] > 500.0)


def _roll_stiffness(axle, t):
    k_susp = K_SPRING[axle] * t**2 / 2 + K_ARB[axle] * (t / MR_ARB[axle]) ** 2
    k_tyre = K_TYRE * t**2 / 2
    return 1.0 / (1.0 / k_susp + 1.0 / k_tyre)


def test_load_sensitivity_with_lateral_transfer_matches_the_quadratic():
    d1 = 0.25
    m = model(synthetic_doc(d1=d1), **NO_AERO)
    kf, kr = _roll_stiffness("front", T_F), _roll_stiffness("rear", T_R)
    roots = []
    for lam, t, w, arm in ((kf / (kf + kr), T_F, W_F, L - A), (kr / (kf + kr), T_R, W_R, A)):
        # m ay arm / L = 2 mu W - 2 d1 dW^2 / W, dW = lam m ay h / t
        c2 = 2 * d1 * (lam * MASS * H / t) ** 2 / w
        c1 = MASS * arm / L
        c0 = 2 * MU * w
        roots.append((-c1 + math.sqrt(c1**2 + 4 * c2 * c0)) / (2 * c2))
    lat = solve_max_lateral(m, [25.0])
    assert lat.ay_max_m_s2[0] < MU * G
    assert_allclose(lat.ay_max_m_s2[0], min(roots), rtol=1e-7)


def test_roll_centres_split_geometric_and_elastic_transfer():
    doc = synthetic_doc()
    doc["stages"]["suspension"].update(
        {
            "roll_centre_height_front": {"value": 0.03, "unit": "m"},
            "roll_centre_height_rear": {"value": 0.06, "unit": "m"},
        }
    )
    m = model(doc, **NO_AERO)
    ay = 10.0
    st = m.state(30.0, 0.0, ay)
    kf, kr = _roll_stiffness("front", T_F), _roll_stiffness("rear", T_R)
    h_axis = 0.03 + (0.06 - 0.03) * A / L
    elastic = MASS * ay * (H - h_axis)
    dw_f = kf / (kf + kr) * elastic / T_F + MASS * ay * (L - A) / L * 0.03 / T_F
    dw_r = kr / (kf + kr) * elastic / T_R + MASS * ay * A / L * 0.06 / T_R
    assert_allclose((st.fz[0] - st.fz[1]) / 2, dw_f, rtol=1e-12)
    assert_allclose((st.fz[2] - st.fz[3]) / 2, dw_r, rtol=1e-12)
    assert_allclose(st.roll_rad, elastic / (kf + kr), rtol=1e-12)
    # the total is m ay h whatever the roll centres
    assert_allclose(dw_f * T_F + dw_r * T_R, MASS * ay * H, rtol=1e-12)


def test_point_mass_without_aero_is_mu_g():
    m = DoubleTrackModel(
        synthetic_parameters(synthetic_doc(d1=0.2)), ModelOptions.point_mass(aero=False, rolling_resistance=0.0)
    )
    assert_allclose(solve_max_lateral(m, [15.0]).ay_max_m_s2, MU * G, rtol=1e-7)


def test_downforce_raises_ay_max_and_steer_drag_lowers_it():
    base = solve_max_lateral(model(**NO_AERO), [60.0]).ay_max_m_s2[0]
    aero = solve_max_lateral(model(rolling_resistance=0.0), [60.0]).ay_max_m_s2[0]
    # downforce q (Czf + Czr) adds at most mu q Cz / m
    q = 0.5 * 1.2 * 60.0**2
    assert base < aero < MU * (MASS * G + q * 2.8) / MASS
    assert aero > base + 0.5 * MU * q * 2.8 / MASS


# --- load transfer and yaw balance of the steady turn (issue 12) ------------------------------------
def test_drag_pitch_moves_drag_times_cog_height_over_wheelbase_to_the_rear():
    on = model(rolling_resistance=0.0, ride_height=False).state(50.0, 0.0, 0.0)
    off = model(rolling_resistance=0.0, ride_height=False, drag_pitch=False).state(50.0, 0.0, 0.0)
    q = 0.5 * 1.2 * 50.0**2
    d_pitch = q * 1.0 * H / L  # Cx 1.0 m2 acting at the CoG height
    assert_allclose(off.fz[0] + off.fz[1], 2 * W_F + q * 1.2, rtol=1e-12)
    assert_allclose(on.fz[0] + on.fz[1], 2 * W_F + q * 1.2 - d_pitch, rtol=1e-12)
    assert_allclose(on.fz[2] + on.fz[3], 2 * W_R + q * 1.6 + d_pitch, rtol=1e-12)


def test_body_slip_gives_the_turn_a_body_x_part_that_loads_the_rear_and_the_drive():
    opts = dict(aero=False, rolling_resistance=0.0, steer_projection=False, iterations=40)
    v, ay = 40.0, 12.0
    on = model(**opts).state(v, 0.0, ay)
    off = model(body_slip_frame=False, **opts).state(v, 0.0, ay)
    beta = float(on.beta_rad)
    assert beta > 0.005  # the rear slides out at speed: nose into the turn
    ax_body = ay * math.sin(beta)
    assert_allclose(on.fz[2] + on.fz[3] - (off.fz[2] + off.fz[3]), MASS * ax_body * H / L, rtol=1e-6)
    assert_allclose(on.fx_rear_n, MASS * ax_body, rtol=1e-6)  # the tyres push the car: induced drag
    assert_allclose(off.fx_rear_n, 0.0, atol=1e-9)


def test_track_yaw_moment_of_the_steered_wheels_is_in_the_yaw_balance():
    p = synthetic_parameters(synthetic_doc(d1=0.2))
    m = DoubleTrackModel(p, ModelOptions(aero=False, rolling_resistance=0.0, iterations=40))
    v, ay = 12.0, 9.0  # a tight turn: large steer
    st = m.state(v, 0.0, ay)
    delta = float(st.delta_rad)
    assert delta > 0.1
    cap = [p.tyre_front.mu_y(st.fz[k]) * st.fz[k] for k in (0, 1)]
    fy_o, fy_i = (st.fy_front_n * c / (cap[0] + cap[1]) for c in cap)  # split by peak capacity
    # yaw about the CoG and lateral force balance, by hand from the state's forces
    yaw = A * st.fy_front_n * math.cos(delta) - (L - A) * st.fy_rear_n - T_F / 2 * (fy_o - fy_i) * math.sin(delta)
    assert_allclose(yaw, 0.0, atol=1e-9 * MASS * ay * L)
    assert_allclose(st.fy_front_n * math.cos(delta) + st.fy_rear_n, MASS * ay, rtol=1e-12)
    # the moment resists the turn: more front force than the single-track balance asks for
    single = m.with_options(track_yaw=False).state(v, 0.0, ay)
    assert st.fy_front_n > single.fy_front_n * 1.005


def test_a_driving_rear_axle_needs_the_slip_angle_of_the_lateral_curve_the_ellipse_leaves():
    from scipy.optimize import brentq

    p = synthetic_parameters()
    opts = ModelOptions(aero=False, rolling_resistance=0.0, steer_projection=False, iterations=60)
    v, ax, ay = 40.0, 3.0, 9.0  # accelerating out of a turn: the rear tyres drive and corner
    per_wheel = DoubleTrackModel(p, opts).state(v, ax, ay)
    pure = DoubleTrackModel(p, dataclasses.replace(opts, combined_slip_angle=False)).state(v, ax, ay)
    per_axle = DoubleTrackModel(p, dataclasses.replace(opts, wheel_lateral_split=False)).state(v, ax, ay)
    t = p.tyre_rear

    def shape(a):  # the rear tyre's simple Magic Formula shape (B at the static load: no fy_B1)
        x = t.fy_B * a
        return math.sin(t.fy_C * math.atan(x - t.fy_E * (x - math.atan(x))))

    peak = brentq(lambda a: math.cos(t.fy_C * math.atan(t.fy_B * a)), 1e-6, 1.0)  # E = 0: dF/da = 0

    def rear_slip_angle(st, how):
        fz = (float(st.fz[2]), float(st.fz[3]))
        fx = float(st.fx_rear_n)
        if how == "per wheel":  # each wheel half the drive (open differential), its own ellipse
            cap = sum(t.mu_y(f) * f * math.sqrt(1.0 - (0.5 * fx / (t.mu_x(f) * f)) ** 2) for f in fz)
            target = float(st.fy_rear_n) / cap
        else:
            uy = float(st.fy_rear_n) / sum(t.mu_y(f) * f for f in fz)
            ux = fx / sum(t.mu_x(f) * f for f in fz) if how == "per axle" else 0.0
            target = uy / math.sqrt(1.0 - ux**2)
        return brentq(lambda a: shape(a) - target * shape(peak), 0.0, peak)

    assert float(per_wheel.fx_rear_n) > 0.3 * MASS * ax  # the drive force is a real share of the ellipse
    b = L - A
    for st, how in ((per_wheel, "per wheel"), (pure, "pure"), (per_axle, "per axle")):
        alpha_r = float(st.beta_rad) + b * ay / v**2  # beta = alpha_r - b ay / v^2
        assert alpha_r == pytest.approx(rear_slip_angle(st, how), rel=2e-4)
    assert float(per_wheel.beta_rad) > float(pure.beta_rad) + 1e-3  # the driving tyre slides more
    # the lightly loaded inner wheel's half of the drive takes more of its ellipse than the axle's mean
    assert float(per_wheel.beta_rad) > float(per_axle.beta_rad) + 1e-4


def test_open_differential_inner_wheel_gives_its_side_force_to_the_outer_one():
    p = synthetic_parameters()
    opts = ModelOptions(aero=False, rolling_resistance=0.0, steer_projection=False, iterations=60)
    m = DoubleTrackModel(p, opts)
    v, theta = 40.0, math.atan2(10.0, 3.0)  # driving out of a turn, ax : ay = 3 : 10
    rho, st = limit_acceleration(m, v, theta, traction_limit=False)  # grip, not the engine
    t = p.tyre_rear

    def hand_usage(st):
        """Largest usage of the per-wheel ellipses: each rear wheel half the drive, one slip angle."""
        fo, fi = float(st.fz[2]), float(st.fz[3])
        ux = [0.5 * float(st.fx_rear_n) / (t.mu_x(f) * f) for f in (fo, fi)]
        cap = [t.mu_y(f) * f * math.sqrt(max(1.0 - u**2, 0.0)) for f, u in zip((fo, fi), ux)]
        front = float(st.fy_front_n) / sum(p.tyre_front.mu_y(float(f)) * float(f) for f in st.fz[:2])
        return max(float(st.fy_rear_n) / sum(cap), front, *ux), ux

    usage, ux = hand_usage(st)
    # the limit is where the hand ellipse is touched (to the fixed point's convergence in 60 passes)
    assert usage == pytest.approx(1.0, abs=2e-5)
    assert ux[1] > 0.5  # ... with the inner wheel's half of the drive a large share of its ellipse
    # the old split (both rear wheels at the axle's lateral usage, the inner wheel's drive room what
    # that leaves) binds on the inner wheel earlier: a lower limit in the same direction
    old = DoubleTrackModel(p, dataclasses.replace(opts, wheel_lateral_split=False))
    rho_old, _ = limit_acceleration(old, v, theta, traction_limit=False)
    assert float(rho_old) < float(rho) - 0.05


def test_wheels_peaking_at_their_own_slip_angles_give_the_axle_less_than_their_peaks():
    from scipy.optimize import minimize_scalar

    doc = synthetic_doc()
    doc["stages"]["tyre"]["fy_B1_front"] = {"value": -6.0, "unit": "1/rad"}  # B 15 -> 9 at twice the load
    doc["stages"]["tyre"]["fy_D0_rear"]["value"] *= 1.3  # a grippier rear: the front sets the limit
    p = synthetic_parameters(doc)
    v = 30.0
    opts: dict = dict(NO_AERO, **RIGID)
    results = {}
    for split in (True, False):
        m = DoubleTrackModel(p, ModelOptions(wheel_peak_slip=split, **opts))
        ay = float(solve_max_lateral(m, [v]).ay_max_m_s2[0])
        results[split] = ay, m.state(v, 0.0, ay)
    t = p.tyre_front

    def axle_force(alpha, fz):  # both front wheels at one slip angle, each with the B of its load
        total = 0.0
        for f in fz:
            x = float(t.lateral_b(f)) * alpha
            total += float(t.mu_y(f)) * f * math.sin(t.fy_C * math.atan(x - t.fy_E * (x - math.atan(x))))
        return total

    ay, st = results[True]
    fz = (float(st.fz[0]), float(st.fz[1]))
    best = minimize_scalar(lambda a: -axle_force(a, fz), bounds=(0.01, 0.3), method="bounded", options={"xatol": 1e-9})
    peaks = sum(float(t.mu_y(f)) * f for f in fz)
    assert float(st.fy_front_n) == pytest.approx(-best.fun, rel=2e-5)  # the limit: the front at its one-angle maximum
    assert -best.fun < 0.995 * peaks  # ... which is below the sum of the two peaks
    ay_sum, st_sum = results[False]
    assert float(st_sum.fy_front_n) == pytest.approx(
        sum(float(t.mu_y(float(f))) * float(f) for f in st_sum.fz[:2]), rel=1e-7
    )
    assert ay < ay_sum


def test_aero_side_forces_at_the_axles_raise_each_axle_limit_by_their_share():
    cyf, cyr = -0.3, -0.1  # map axes: q Cy to the right at a positive yaw, so -q Cy into this turn
    net = synthetic_network(cx=0.0, czf=0.0, czr=0.0, side=(cyf, cyr, 0.0))
    p = synthetic_parameters(synthetic_doc(d1=0.0), network=net)
    opts: dict = dict(rolling_resistance=0.0, steer_projection=False, body_slip_frame=False)
    v = 50.0
    q = 0.5 * 1.2 * v**2
    sf, sr = -q * cyf, -q * cyr
    lat = solve_max_lateral(DoubleTrackModel(p, ModelOptions(**opts)), [v])
    # axle totals from the yaw balance: front tyres m ay b / L - S_f against 2 mu W_f = mu m g b / L
    b = L - A
    front_limit = MU * G + sf * L / (MASS * b)
    rear_limit = MU * G + sr * L / (MASS * A)
    assert_allclose(lat.ay_max_m_s2[0], min(front_limit, rear_limit), rtol=1e-7)
    st = DoubleTrackModel(p, ModelOptions(**opts)).state(v, 0.0, 12.0)
    assert_allclose(float(st.fy_front_n + st.fy_rear_n) + sf + sr, MASS * 12.0, rtol=1e-12)
    off = solve_max_lateral(DoubleTrackModel(p, ModelOptions(aero_side=False, **opts)), [v])
    assert_allclose(off.ay_max_m_s2[0], MU * G, rtol=1e-7)


def test_aero_side_force_follows_the_yaw_the_turn_meets_the_air_at():
    base = synthetic_network(cx=0.0, czf=0.0, czr=0.0, side=(0.0, 0.0, 0.0))
    k = 1.6  # map axes: Cyf = k yaw [m2/rad], as the reference map's (the car's yaw negative, nose in)
    w = np.zeros((6, 5))
    w[3, 2] = k * base.input_scale[2]  # the network's inputs are scaled: yaw / scale
    net = dataclasses.replace(base, weights=(w,))
    p = synthetic_parameters(synthetic_doc(d1=0.0), network=net)
    m = DoubleTrackModel(p, ModelOptions(rolling_resistance=0.0, steer_projection=False, iterations=60))
    v, ay = 50.0, 12.0
    st = m.state(v, 0.0, ay)
    beta = float(st.beta_rad)
    assert beta > 0.01  # nose into the turn at speed
    q = 0.5 * 1.2 * v**2
    side = q * k * beta  # -q Cyf at the map's yaw -beta: towards the turn's centre
    assert_allclose(float(st.fy_front_n + st.fy_rear_n), MASS * ay - side, rtol=1e-6)


def test_aero_rolling_moment_adds_to_the_elastic_transfer():
    cmx = -0.2  # map axes: -q Cmx in the sense of the turn's own moment
    net = synthetic_network(cx=0.0, czf=0.0, czr=0.0, side=(0.0, 0.0, cmx))
    m = model(network=net, rolling_resistance=0.0, steer_projection=False, body_slip_frame=False)
    v, ay = 40.0, 10.0
    mx = -0.5 * 1.2 * v**2 * cmx
    st = m.state(v, 0.0, ay)
    kf, kr = _roll_stiffness("front", T_F), _roll_stiffness("rear", T_R)
    moment = MASS * ay * H + mx  # roll centres at ground level
    assert_allclose((st.fz[0] - st.fz[1]) / 2, kf / (kf + kr) * moment / T_F, rtol=1e-12)
    assert_allclose((st.fz[2] - st.fz[3]) / 2, kr / (kf + kr) * moment / T_R, rtol=1e-12)
    assert_allclose(st.roll_rad, moment / (kf + kr), rtol=1e-12)


def test_lateral_b_load_sensitivity_scales_the_slip_angle_of_a_usage():
    doc = synthetic_doc()
    for axle in ("front", "rear"):
        doc["stages"]["tyre"][f"fy_B1_{axle}"] = {"value": -5.0, "unit": "1/rad"}
    p = synthetic_parameters(doc)
    m = DoubleTrackModel(p)
    assert not any("fy_B1" in a for a in p.assumptions)
    fz = 2.0 * W_F  # dfz = 1: B = 15 - 5 = 10 1/rad
    alpha = float(m._slip_angle(0, 0.8, fz))

    def shape(b, a):  # the synthetic tyre: C 1.5, E 0
        return math.sin(1.5 * math.atan(b * a))

    # usage = shape / peak of the shape, peak at B a = tan(pi / 3) for C 1.5, E 0
    assert shape(10.0, alpha) / shape(10.0, math.tan(math.pi / 3) / 10.0) == pytest.approx(0.8, rel=1e-4)
    # no B1: the static load's shape
    assert float(m._slip_angle(0, 0.8)) == pytest.approx(alpha * 10.0 / 15.0, rel=1e-12)
    assert any("fy_B1_front" in a for a in synthetic_parameters().assumptions)


def test_rolling_resistance_is_the_tir_moment_over_the_loaded_radius():
    doc = synthetic_doc()
    q1, q3, vref = 0.011, 0.002, 16.7
    for axle in ("front", "rear"):
        doc["stages"]["tyre"].update(
            {
                f"rolling_resistance_qsy1_{axle}": {"value": q1, "unit": "1"},
                f"rolling_resistance_qsy3_{axle}": {"value": q3, "unit": "1"},
                f"rolling_resistance_qsy4_{axle}": {"value": 0.0, "unit": "1"},
                f"longitudinal_reference_speed_{axle}": {"value": vref, "unit": "m/s"},
            }
        )
    p = synthetic_parameters(doc)
    assert not any("rolling resistance a flat" in a for a in p.assumptions)
    v = 30.0
    m = DoubleTrackModel(p, ModelOptions(aero=False, steer_projection=False))
    st = m.state(v, 0.0, 0.0)
    r0 = doc["stages"]["tyre"]["unloaded_radius_front"]["value"]

    def wheel(fz):  # My = R0 Fz (QSY1 + QSY3 v / LONGVL) at the contact, over R_l = R0 - Fz / Cz
        return r0 * fz * (q1 + q3 * v / vref) / (r0 - fz / K_TYRE)

    # constant speed, straight: the rear tyres push against the front wheels' rolling resistance
    # (the driven wheels' own moment comes through the driveline)
    assert_allclose(st.fx_rear_n, 2 * wheel(W_F), rtol=1e-12)
    # a flat coefficient overrides it; a workbook without the law says what it assumes
    flat = DoubleTrackModel(p, ModelOptions(aero=False, steer_projection=False, rolling_resistance=0.02))
    assert_allclose(flat.state(v, 0.0, 0.0).fx_rear_n, 0.02 * 2 * W_F, rtol=1e-12)
    assert any("rolling resistance a flat" in a for a in synthetic_parameters().assumptions)
    # half of the law is refused, naming what is missing
    del doc["stages"]["tyre"]["longitudinal_reference_speed_rear"]
    with pytest.raises(StageError, match=r"but not longitudinal_reference_speed_rear; expected all four"):
        synthetic_parameters(doc)


# --- vertical equilibrium -------------------------------------------------------------------------
def test_ride_heights_from_downforce_through_heave_corner_and_tyre_rates():
    m = model(rolling_resistance=0.0)
    st = m.state(50.0, 0.0, 0.0)
    q = 0.5 * 1.2 * 50.0**2
    # the drag (Cx 1.0 at the CoG height H) moves D H / L from the front to the rear axle
    d_pitch = q * 1.0 * H / L
    for axle, dfz, rh0, got in (
        ("front", q * 1.2 - d_pitch, 0.03, st.ride_height_front),
        ("rear", q * 1.6 + d_pitch, 0.05, st.ride_height_rear),
    ):
        k_axle = 2 * (K_SPRING[axle] + 2 * K_HEAVE[axle])  # corner springs + heave spring, MR 1
        drop = dfz / k_axle + dfz / (2 * K_TYRE)
        assert_allclose(got, rh0 - drop, rtol=1e-9)
    assert_allclose(st.fz.sum(), MASS * G + q * 2.8, rtol=1e-12)
    assert_allclose(st.drag_n, q * 1.0)


def test_ride_heights_are_read_at_their_reference_points_between_the_axles():
    # reference points 0.3 m behind the front axle and 0.3 m ahead of the rear one (L = 3 m): the
    # rigid body's drop there is 0.9 / 0.1 of the drops at the two axles (hand formula as above)
    doc = synthetic_doc()
    for axle, x in (("front", 0.3), ("rear", 2.7)):
        doc["stages"]["static"][f"ride_height_x_{axle}"] = {"value": x, "unit": "m"}
    st = model(doc, rolling_resistance=0.0, ride_height_points=True).state(50.0, 0.0, 0.0)
    q = 0.5 * 1.2 * 50.0**2
    d_pitch = q * 1.0 * H / L
    drop = {}
    for axle, dfz in (("front", q * 1.2 - d_pitch), ("rear", q * 1.6 + d_pitch)):
        drop[axle] = dfz / (2 * (K_SPRING[axle] + 2 * K_HEAVE[axle])) + dfz / (2 * K_TYRE)
    assert_allclose(st.ride_height_front, 0.03 - (0.9 * drop["front"] + 0.1 * drop["rear"]), rtol=1e-9)
    assert_allclose(st.ride_height_rear, 0.05 - (0.1 * drop["front"] + 0.9 * drop["rear"]), rtol=1e-9)
    # the default reads them where the workbook has them
    auto = model(doc, rolling_resistance=0.0).state(50.0, 0.0, 0.0)
    assert_allclose(auto.ride_height_front, st.ride_height_front, rtol=1e-12)
    # the option off: the ride heights move with the axles, points or not
    off = model(doc, rolling_resistance=0.0, ride_height_points=False).state(50.0, 0.0, 0.0)
    assert_allclose(off.ride_height_front, 0.03 - drop["front"], rtol=1e-9)
    assert_allclose(off.ride_height_rear, 0.05 - drop["rear"], rtol=1e-9)
    # a workbook without the points says so (the default then reads at the axles), and cannot run
    # the option switched on
    assert any("ride-height reference points" in a for a in synthetic_parameters().assumptions)
    plain = model(rolling_resistance=0.0).state(50.0, 0.0, 0.0)
    assert_allclose(plain.ride_height_front, 0.03 - drop["front"], rtol=1e-9)
    with pytest.raises(ValueError, match=r"ride_height_points needs stages\.static\.ride_height_x_front"):
        model(ride_height_points=True)


def test_ride_height_reference_point_far_outside_the_wheelbase_is_refused():
    doc = synthetic_doc()
    for axle, x in (("front", 0.3), ("rear", 7.0)):
        doc["stages"]["static"][f"ride_height_x_{axle}"] = {"value": x, "unit": "m"}
    with pytest.raises(StageError, match=r"stages\.static\.ride_height_x_rear = 7\.0 m; expected a reference point"):
        synthetic_parameters(doc)


def test_spring_uses_the_motion_ratio_the_workbook_pairs_it_with():
    doc = synthetic_doc()
    doc["stages"]["suspension"]["spring_motion_ratio_front"] = {"value": 0.8, "unit": "1"}
    p = synthetic_parameters(doc)
    assert_allclose(p.suspension_front.wheel_rates(0.01)[0], K_SPRING["front"] / 0.8**2)
    assert_allclose(p.suspension_rear.wheel_rates(0.01)[0], K_SPRING["rear"])  # corner-damper MR 1
    assert any("rear corner spring through the corner-damper MR" in a for a in p.assumptions)


def test_torsion_bar_spring_uses_the_torsion_bar_motion_ratio():
    doc = synthetic_doc()
    doc["stages"]["suspension"]["spring_rate_front"] = {"value": 810.0, "unit": "N.m/rad"}
    p = synthetic_parameters(doc)
    kw, _, _ = p.suspension_front.wheel_rates(0.0)
    assert_allclose(kw, 810.0 / 0.09**2)


# --- straight line ------------------------------------------------------------------------------
def test_acceleration_power_limited_is_constant_force_over_mass():
    m = model(synthetic_doc(mu=3.0), **NO_AERO, **RIGID)
    run = solve_acceleration(m, end_speed_m_s=60.0)
    ax = TORQUE / R_ROLL / MASS
    assert_allclose(run.time_to_speed(100 / 3.6), 100 / 3.6 / ax, rtol=1e-6)
    assert_allclose(run.top_speed_m_s, 300.0 * R_ROLL, rtol=1e-6)  # end of the traction curve


def test_acceleration_grip_limited_with_load_transfer():
    m = model(synthetic_doc(mu=1.5), **NO_AERO)
    # m ax = mu (2 W_r + m ax h / L)
    ax = MU * 2 * W_R / (MASS - MU * MASS * H / L)
    assert ax * MASS < TORQUE / R_ROLL
    rho, _ = limit_acceleration(m, [10.0, 40.0], 0.0)
    assert_allclose(rho, ax, rtol=1e-7)
    run = solve_acceleration(m, end_speed_m_s=50.0)
    assert_allclose(run.time_to_speed(40.0), 40.0 / ax, rtol=1e-6)


def test_acceleration_with_drag_matches_the_tanh_solution():
    net = synthetic_network(cx=1.0, czf=0.0, czr=0.0)
    m = model(synthetic_doc(mu=4.0), network=net, rolling_resistance=0.0, **RIGID)
    F, k = TORQUE / R_ROLL, 0.5 * 1.2 * 1.0
    for v in (20.0, 50.0, 70.0):
        t = MASS / math.sqrt(F * k) * math.atanh(v * math.sqrt(k / F))
        assert_allclose(solve_acceleration(m, end_speed_m_s=75.0).time_to_speed(v), t, rtol=2e-4)


def test_shift_time_interrupts_traction():
    doc = synthetic_doc(mu=3.0)
    doc["stages"]["engine"]["shift_time"] = {"value": 0.1, "unit": "s"}
    fast = solve_acceleration(model(synthetic_doc(mu=3.0), **NO_AERO), end_speed_m_s=80.0)
    slow = solve_acceleration(model(doc, **NO_AERO), end_speed_m_s=80.0)
    # two upshifts below 80 m/s (100 and 200 rad/s x 0.3 m), no drag: each costs exactly its time
    assert_allclose(slow.time_to_speed(75.0) - fast.time_to_speed(75.0), 0.2, atol=0.011)


def test_rotating_inertia_adds_its_equivalent_mass():
    doc = synthetic_doc(mu=3.0)
    doc["stages"]["static"].update(
        {f"wheel_spin_inertia_{a}": {"value": 0.9, "unit": "kg.m2"} for a in ("front", "rear")}
    )
    doc["stages"]["engine"].update(
        {
            "engine_inertia": {"value": 0.05, "unit": "kg.m2"},
            "gear_ratios": {"value": [3.0, 2.0, 1.5], "unit": "1"},
            "final_drive": {"value": 3.0, "unit": "1"},
            "primary_ratio": {"value": 1.0, "unit": "1"},
        }
    )
    m = model(doc, **NO_AERO, **RIGID)
    wheels = 4 * 0.9 / R_ROLL**2
    engine_1st = 0.05 * 9.0**2 / R_ROLL**2  # first gear below 100 rad/s x 0.3 m = 30 m/s
    run = solve_acceleration(m, end_speed_m_s=29.0)
    assert_allclose(run.time_to_speed(25.0), 25.0 * (MASS + wheels + engine_1st) / (TORQUE / R_ROLL), rtol=1e-6)
    half = solve_braking(m, 50.0, 10.0, pressure_pa=6e6)  # braking: the wheels only
    assert_allclose(half.ax_m_s2, -(BRAKE_T["front"] + BRAKE_T["rear"]) / R_ROLL / 2 / (MASS + wheels), rtol=1e-7)


def test_braking_brake_limited_and_abs_limited():
    m = model(synthetic_doc(mu=3.0), **NO_AERO)
    half = solve_braking(m, 50.0, 10.0, pressure_pa=6e6)
    a = (BRAKE_T["front"] + BRAKE_T["rear"]) / R_ROLL / 2 / MASS
    assert_allclose(half.ax_m_s2, -a, rtol=1e-7)
    assert_allclose(half.distance_between(50.0, 10.0), (50**2 - 10**2) / (2 * a), rtol=1e-6)
    full = solve_braking(m, 50.0, 10.0)
    # rear exceeds its grip and is held at its peak: m a = T_f / r + mu (2 W_r - m a h / L)
    a_full = (BRAKE_T["front"] / R_ROLL + 3.0 * 2 * W_R) / (MASS + 3.0 * MASS * H / L)
    assert_allclose(full.ax_m_s2, -a_full, rtol=1e-7)


# --- envelope -----------------------------------------------------------------------------------
def test_envelope_is_symmetric_and_meets_the_other_solvers():
    m = model()
    env = build_envelope(m, n_speeds=5, n_directions=36)
    n = len(env.direction_rad)
    mirror = (n - np.arange(n)) % n
    assert_allclose(env.ay_m_s2, -env.ay_m_s2[:, mirror], atol=1e-9)
    assert_allclose(env.ax_m_s2, env.ax_m_s2[:, mirror], atol=1e-9)
    lat = solve_max_lateral(m, env.speed_m_s)
    assert_allclose(env.ay_max(env.speed_m_s), lat.ay_max_m_s2, rtol=1e-9)
    rho, _ = limit_acceleration(m, env.speed_m_s, 0.0)
    assert_allclose(env.ax_m_s2[:, 0], rho, rtol=1e-9)
    # combined demands sit inside the pure ones
    k45 = n // 8
    assert np.all(env.ay_m_s2[:, k45] < env.ay_m_s2[:, n // 4] + 1e-9)


# --- bad input ----------------------------------------------------------------------------------
def test_missing_parameter_names_stage_key_and_experiment():
    doc = synthetic_doc()
    del doc["stages"]["suspension"]["spring_rate_front"]
    with pytest.raises(
        StageError,
        match=r"stages\.suspension\.spring_rate_front missing \(produced by suspension "
        r"stage \(vehicle XML front springs",
    ):
        synthetic_parameters(doc)


def test_missing_stage_lists_every_key():
    doc = synthetic_doc()
    del doc["stages"]["braking"]
    with pytest.raises(
        StageError, match=r"(?s)3 problems:.*max_brake_torque_front missing \(produced by braking stage"
    ):
        synthetic_parameters(doc)


def test_wrong_unit_is_an_error():
    doc = synthetic_doc()
    doc["stages"]["static"]["cog_height"] = {"value": 300.0, "unit": "mm"}
    with pytest.raises(StageError, match=r"stages\.static\.cog_height has unit 'mm'; expected 'm'"):
        synthetic_parameters(doc)


def test_network_ride_height_range_must_hold_the_workbook_ride_heights():
    import dataclasses

    base = synthetic_network()
    lo = base.input_min.copy()
    lo[0] = 0.04  # front domain starts above the static 30 mm
    bad = dataclasses.replace(base, input_min=lo)
    with pytest.raises(
        StageError,
        match=r"front_ride_height range \[40\.0, 80\.0\] mm does not contain the "
        r"workbook's static ride_height_front = 30\.0 mm",
    ):
        synthetic_parameters(network=bad)


def test_network_with_other_inputs_is_an_error():
    import dataclasses

    bad = dataclasses.replace(synthetic_network(), input_names=("a", "b", "c", "d", "e"))
    with pytest.raises(StageError, match=r"inputs \['a', 'b', 'c', 'd', 'e'\]; expected \['front_ride_height'"):
        synthetic_parameters(network=bad)


def test_old_tyre_key_names_are_accepted():
    doc = synthetic_doc(d1=0.1)
    old = copy.deepcopy(doc)
    tyre = old["stages"]["tyre"]
    for key in list(tyre):
        parts = key.split("_")
        if parts[0] in ("fx", "fy"):
            tyre[f"{parts[2]}_{parts[0]}_{parts[1]}"] = tyre.pop(key)
    tyre["front_wheel_load_n"] = tyre.pop("wheel_load_front")
    a, b = synthetic_parameters(old), synthetic_parameters(doc)
    assert (a.tyre_front, a.tyre_rear) == (b.tyre_front, b.tyre_rear)
    assert a.tyre_front.fy_D1 == -0.1 and a.tyre_front.fx_D1 == -0.1  # |D| = |D0| - 0.1 (Fz - Fz_ref) / Fz_ref


def test_every_key_names_an_experiment_and_si_unit():
    for row in MODEL_KEYS:
        assert row.experiment and row.units


def test_read_from_an_output_folder_takes_the_traction_sheet_and_network_file(tmp_path):
    import json

    from openpyxl import Workbook

    from carparam.model import read_model_parameters

    doc = synthetic_doc()
    traction = doc["stages"].pop("traction")
    doc["stages"]["aero"]["network"]["value"] = "artefacts/aero_training/aero_nn__abc.json"
    (tmp_path / "parameters.json").write_text(json.dumps(doc))
    (tmp_path / "artefacts" / "aero_training").mkdir(parents=True)
    synthetic_network(cx=0.9).save(tmp_path / "artefacts" / "aero_training" / "aero_nn__abc.json")
    wb = Workbook()
    ws = wb.active
    ws.title = "traction"
    ws.append(["method", "wheel_speed [rad/s]", "wheel_torque [N.m]"])
    for k, (w, t) in enumerate(zip(traction["wheel_speed"]["value"], traction["wheel_torque"]["value"])):
        ws.append(["engine" if k == 0 else None, w, t * 0.5])
    wb.save(tmp_path / "parameters.xlsx")
    p = read_model_parameters(tmp_path)
    assert_allclose(p.traction_wheel_torque_nm, TORQUE * 0.5)
    assert_allclose(p.aero.evaluate([0.03, 0.05, 0, 0, 0])[0], 0.9)
    with pytest.raises(StageError, match=r"stages\.traction\.wheel_speed missing"):
        (tmp_path / "parameters.xlsx").unlink()
        read_model_parameters(tmp_path)


# --- the limit search ---------------------------------------------------------------------------
def test_bracketed_root_finds_a_known_root_superlinearly_within_the_bracket_tolerance():
    roots = np.array([2.0 ** (1 / 3), 3.0 ** (1 / 3), 0.5])
    calls = []

    def f(idx, x):  # the points' own constants, whatever subset is still active
        calls.append(len(idx))
        return x**3 - np.array([2.0, 3.0, 0.125])[idx]

    lo, hi = np.zeros(3), np.full(3, 80.0)
    tol = 80.0 / 2**36
    lo, hi = bracketed_root(f, lo, hi, f(np.arange(3), lo), f(np.arange(3), hi), tol)
    assert np.all(lo <= roots) and np.all(roots <= hi) and np.all(hi - lo <= tol)
    # bisection needs 36 evaluations for this bracket; the cubic is smooth: far fewer (2 were the ends)
    assert len(calls) - 2 <= 20


def test_bracketed_root_on_a_step_is_never_slower_than_bisection_plus_one():
    # usage jumping at the limit (a lifted wheel: infinite beyond it)
    def f(idx, x):
        return np.where(x <= 1.234567, -0.5, np.inf)

    calls = []

    def g(idx, x):
        calls.append(1)
        return f(idx, x)

    tol = 80.0 / 2**36
    lo, hi = bracketed_root(g, np.zeros(1), np.full(1, 80.0), np.array([-0.5]), np.array([np.inf]), tol)
    assert lo[0] <= 1.234567 < hi[0] and hi[0] - lo[0] <= tol
    assert len(calls) <= 36 + 1


def test_limit_of_a_point_does_not_depend_on_its_batch():
    m = model()
    v = np.array([15.0, 35.0, 60.0])
    th = np.array([0.3, np.pi / 2, 2.8])
    rho, _ = limit_acceleration(m, v, th)
    for k in range(3):
        one, _ = limit_acceleration(m, v[k : k + 1], th[k : k + 1])
        assert one[0] == rho[k]
