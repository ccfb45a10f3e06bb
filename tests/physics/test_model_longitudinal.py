"""Straight-line drive of the simplified model: wheel slip, loaded radius, driven inertia, traction
control and the shift loss, against hand calculations on the synthetic car."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq
from synthetic_car import (
    K_TYRE,
    MASS,
    R_ROLL,
    TORQUE,
    W_R,
    H,
    L,
    synthetic_doc,
    synthetic_network,
    synthetic_parameters,
)

from carparam.errors import StageError
from carparam.model import DoubleTrackModel, ModelOptions, limit_acceleration, parse_model_parameters
from carparam.stages.acceleration import AccelerationLog, extract_wheel_torque_curve, shift_loss_times

# the synthetic car's longitudinal Magic Formula (synthetic_doc): B 12, C 1.5, E 0
B_X, C_X = 12.0, 1.5
NO_AERO = dict(aero=False, rolling_resistance=0.0, steer_projection=False)


def model(doc=None, network=None, **opts):
    return DoubleTrackModel(synthetic_parameters(doc, network=network), ModelOptions(**opts))


def shape(kappa):
    """sin(C atan(B kappa)) (E = 0), written out here independently of the model."""
    return math.sin(C_X * math.atan(B_X * kappa))


def test_drive_slip_ratio_inverts_the_magic_formula_up_to_its_peak():
    m = model(**NO_AERO)
    k_peak = math.tan(math.pi / (2 * C_X)) / B_X  # C atan(B k) = pi/2
    assert_allclose(m.params.tyre_rear.peak_slip_ratio(), k_peak, atol=1e-4)
    for u in (0.1, 0.5, 0.9, 0.999):
        k = brentq(lambda x, u=u: shape(x) - u, 0.0, k_peak)
        assert_allclose(m.drive_slip_ratio(u), k, rtol=2e-3)
    assert_allclose(m.drive_slip_ratio(1.0), k_peak, rtol=1e-3)


def test_power_limited_drive_reads_the_curve_at_the_slipping_wheel_speed():
    # a falling traction curve T(w) = T0 (1 - w / 600): the slip raises the wheel speed, the torque drops
    doc = synthetic_doc(mu=1.5)
    w = np.linspace(5.0, 300.0, 60)
    doc["stages"]["traction"]["wheel_speed"]["value"] = [float(x) for x in w]
    doc["stages"]["traction"]["wheel_torque"]["value"] = [float(1500.0 * (1 - x / 600.0)) for x in w]
    m = model(doc, **NO_AERO, loaded_radius=False)
    v = 40.0
    # m ax = F; F / 2 per rear wheel at load W_R + m ax h / (2 L); kappa from the MF; F = T(v (1 + kappa) / R) / R
    mu = 1.5

    def residual(ax):
        fz = W_R + MASS * ax * H / L / 2
        kappa = brentq(lambda x: shape(x) - MASS * ax / 2 / (mu * fz), 0.0, math.tan(math.pi / (2 * C_X)) / B_X)
        return MASS * ax - 1500.0 * (1 - v * (1 + kappa) / R_ROLL / 600.0) / R_ROLL

    no_slip = 1500.0 * (1 - v / R_ROLL / 600.0) / R_ROLL / MASS  # the slip only lowers it
    ax = brentq(residual, 0.5, no_slip)
    rho, st = limit_acceleration(m, [v], 0.0)
    assert_allclose(rho[0], ax, rtol=1e-6)
    assert st.power_usage[0] == pytest.approx(1.0, abs=1e-6)
    rigid, _ = limit_acceleration(m.with_options(wheel_slip=False), [v], 0.0)
    assert rigid[0] > rho[0] * 1.005  # the slip costs torque on a falling curve


def test_loaded_radius_shrinks_with_the_downforce():
    # no drag, rear downforce: the driven tyres deflect by dFz / k_t per wheel, the lever shortens
    net = synthetic_network(cx=0.0, czf=0.0, czr=2.0)
    m = model(synthetic_doc(mu=4.0), network=net, rolling_resistance=0.0, wheel_slip=False, load_transfer=False)
    v = 50.0
    dfz_wheel = 0.5 * 1.2 * v**2 * 2.0 / 2
    r_l = R_ROLL - dfz_wheel / K_TYRE
    rho, _ = limit_acceleration(m, [v], 0.0)
    assert_allclose(rho[0], TORQUE / r_l / MASS, rtol=1e-6)
    static, _ = limit_acceleration(m.with_options(loaded_radius=False), [v], 0.0)
    assert_allclose(static[0], TORQUE / R_ROLL / MASS, rtol=1e-6)


def test_driven_inertia_loads_the_engine_not_the_driven_tyres():
    doc = synthetic_doc(mu=1.5)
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
    m = model(doc, **NO_AERO, wheel_slip=False, loaded_radius=False)
    # grip-limited: the rear tyres push the body and the front wheels' spin only,
    # (m + 2 I_f / R^2) ax = mu (2 W_r + m ax h / L)
    m_front = 2 * 0.9 / R_ROLL**2
    ax = 1.5 * 2 * W_R / (MASS + m_front - 1.5 * MASS * H / L)
    rho, st = limit_acceleration(m, [10.0], 0.0)
    assert_allclose(rho[0], ax, rtol=1e-7)
    assert_allclose(st.fx_rear_n[0], (MASS + m_front) * ax, rtol=1e-7)
    # the engine must deliver the whole rotating mass's share too (first gear, 9:1)
    m_all = m_front + 2 * 0.9 / R_ROLL**2 + 0.05 * 9.0**2 / R_ROLL**2
    assert_allclose(st.power_usage[0], (MASS + m_all) * ax / (TORQUE / R_ROLL), rtol=1e-7)


def test_traction_control_caps_the_driven_tyres_at_its_slip():
    m = model(synthetic_doc(mu=1.5), **NO_AERO, wheel_slip=False, loaded_radius=False, drive_slip_limit=0.08)
    k_peak = math.tan(math.pi / (2 * C_X)) / B_X
    frac = shape(0.08) / shape(k_peak)
    ax = frac * 1.5 * 2 * W_R / (MASS - frac * 1.5 * MASS * H / L)
    rho, _ = limit_acceleration(m, [10.0], 0.0)
    assert_allclose(rho[0], ax, rtol=1e-6)
    above_peak = m.with_options(drive_slip_limit=0.5)  # a cap above the peak slip leaves the peak
    assert above_peak.drive_grip_fraction == 1.0
    with pytest.raises(ValueError, match="drive_slip_limit"):
        ModelOptions(drive_slip_limit=1.5)


def test_the_driven_tyres_longitudinal_b_follows_their_load():
    """fx_B1: B(Fz) = 12 + 3 (Fz - Fz_ref) / Fz_ref; the shape is a function of B kappa, so the slip at a
    force scales with 12 / B(Fz) and the slip cap leaves sin(C atan(B(Fz) kappa_cap)) of the peak."""
    doc = synthetic_doc(mu=1.5)
    doc["stages"]["tyre"]["fx_B1_rear"] = {"value": 3.0, "unit": "1"}
    m = model(doc, **NO_AERO, drive_slip_limit=0.08)
    fz_ref = m.params.tyre_rear.reference_load_n
    for fz in (0.8 * fz_ref, fz_ref, 1.5 * fz_ref):
        b = B_X + 3.0 * (fz - fz_ref) / fz_ref
        k = brentq(lambda x: shape(x) - 0.5, 0.0, 0.1) * B_X / b
        assert_allclose(m.drive_slip_ratio(0.5, fz), k, rtol=2e-3)
        assert_allclose(m.drive_grip_fraction_at(fz), math.sin(C_X * math.atan(b * 0.08)), rtol=1e-7)
    static_b = m.with_options(longitudinal_b_load=False)
    assert_allclose(static_b.drive_grip_fraction_at(1.5 * fz_ref), shape(0.08), rtol=1e-7)
    assert not any("rear longitudinal B independent" in a for a in m.params.assumptions)
    assert any("rear longitudinal B independent of load" in a for a in model(**NO_AERO).params.assumptions)


def test_shift_loss_time_is_the_integral_of_the_lost_torque_share():
    # flat 1000 N m; at each upshift 20 ms at 0, 40 ms linear ramp back, then a 50 ms triangle 20 % above
    dt = 1e-3
    t = np.arange(0.0, 3.0 + dt / 2, dt)
    w = 50.0 + 40.0 * t
    torque = np.full_like(t, 1000.0)
    clutch = np.ones_like(t)
    for t0 in (1.0, 2.0):
        gap = (t >= t0) & (t < t0 + 0.02)
        ramp = (t >= t0 + 0.02) & (t < t0 + 0.06)
        over = (t >= t0 + 0.06) & (t < t0 + 0.11)
        torque[gap] = 0.0
        torque[ramp] = 1000.0 * (t[ramp] - t0 - 0.02) / 0.04
        torque[over] = 1000.0 * (1 + 0.2 * (1 - np.abs(t[over] - t0 - 0.085) / 0.025))
        clutch[gap | ramp] = 0.5
    log = AccelerationLog(t, w, torque, clutch)
    curve = extract_wheel_torque_curve(log)
    assert curve.n_shifts == 2
    # lost: 0.02 s + half the ramp 0.02 s; won back: the triangle 0.2 x 0.05 / 2 = 0.005 s; the step
    # into the gap falls between two samples, a one-sample ramp for the trapezoid: + dt / 2
    assert_allclose(shift_loss_times(log, curve), [0.035 + dt / 2] * 2, atol=1e-6)


def _doc_with_shift(**engine_accel):
    doc = synthetic_doc(mu=3.0)
    if "shift_time" in engine_accel:
        doc["stages"]["engine"]["shift_time"] = {"value": engine_accel["shift_time"], "unit": "s"}
    if "shift_loss_time" in engine_accel:
        doc["stages"]["acceleration"] = {"shift_loss_time": {"value": engine_accel["shift_loss_time"], "unit": "s"}}
    return doc


def test_the_measured_shift_loss_replaces_the_xml_shift_time():
    net = synthetic_network()
    p = parse_model_parameters(_doc_with_shift(shift_time=0.06, shift_loss_time=0.038), network=net)
    assert p.shift_time_s == 0.038
    p = parse_model_parameters(_doc_with_shift(shift_time=0.06), network=net)
    assert p.shift_time_s == 0.06
    assert any("whole shift time" in a for a in p.assumptions)
    with pytest.raises(StageError, match=r"stages\.acceleration\.shift_loss_time = -0\.01 s; expected >= 0"):
        parse_model_parameters(_doc_with_shift(shift_time=0.06, shift_loss_time=-0.01), network=net)


def test_experiment_traction_curve_is_completed_with_the_hybrid_motor_below_its_first_speed():
    from carparam.powertrain.traction import traction_curve
    from carparam.results import Curve, StageResult

    def curve_result(stage, w, t):
        return StageResult(stage, curves={"wheel_torque": Curve("wheel_speed", w, "rad/s", t, "N.m", "t", "s")})

    engine = curve_result("engine", [50.0, 100.0, 150.0, 200.0], [2000.0, 1500.0, 1000.0, 800.0])
    experiment = curve_result("acceleration", [160.0, 200.0], [1700.0, 1400.0])
    plain = traction_curve("experiment", engine, experiment)
    assert plain["wheel_speed [rad/s]"] == [50.0, 100.0, 150.0, 160.0, 200.0]
    assert plain["wheel_torque [N.m]"] == [2000.0, 1500.0, 1000.0, 1700.0, 1400.0]
    hybrid = traction_curve("experiment", engine, experiment, motor_max_torque_nm=800.0, motor_max_power_w=60e3)
    # below 160 rad/s: envelope + min(800, 60 kW / w) = +800 (50 rad/s), +600 (100), +400 (150)
    assert hybrid["wheel_torque [N.m]"] == [2800.0, 2100.0, 1400.0, 1700.0, 1400.0]
    # the engine method is the engine map's envelope alone (thesis method 1)
    assert traction_curve("engine", engine, None, motor_max_torque_nm=800.0, motor_max_power_w=60e3)[
        "wheel_torque [N.m]"
    ] == [2000.0, 1500.0, 1000.0, 800.0]


def test_traction_stage_publishes_the_curve_its_method_picks(tmp_path):
    """The stage's table is the curve of ``traction_curve``; the workbook's columns are the sheet it returns."""
    import shutil
    from pathlib import Path

    from carparam.inputs import CarInputs
    from carparam.io.workbook import column_sheet, write_outputs
    from carparam.model.parameters import _traction_from_workbook
    from carparam.powertrain.traction import STAGE, traction_curve
    from carparam.results import Curve, StageResult
    from carparam.stage import StageInputs, UpstreamResult

    def curve_result(stage, w, t):
        return StageResult(stage, curves={"wheel_torque": Curve("wheel_speed", w, "rad/s", t, "N.m", "t", "s")})

    engine = curve_result("engine", [50.0, 100.0, 150.0, 200.0], [2000.0, 1500.0, 1000.0, 800.0])
    experiment = curve_result("acceleration", [160.0, 200.0], [1700.0, 1400.0])
    repo = Path(__file__).resolve().parents[2]
    car_dir = tmp_path / "car"
    shutil.copytree(repo / "data" / "cars" / "f3-ref", car_dir)
    upstream = {
        "engine": UpstreamResult(engine, {}, tmp_path),
        "acceleration": UpstreamResult(experiment, {}, tmp_path),
    }
    for method, acc in (("engine", None), ("experiment", experiment)):
        xml = car_dir / "vehicle.xml"
        xml.write_text(xml.read_text().replace('<powertrain method="engine"/>', f'<powertrain method="{method}"/>'))
        car = CarInputs.from_folder(car_dir, experiments=["acceleration"])
        assert car.vehicle["powertrain.method"] == method
        assert STAGE.upstream_for(car) == ("engine", "acceleration")
        table = STAGE.run(StageInputs(car, upstream), STAGE.options(car)).parameter_table()
        sheet = traction_curve(method, engine, acc)
        assert column_sheet(table) == {k: v if k != "method" else [method] for k, v in sheet.items()}
        assert table["wheel_speed"]["unit"] == "rad/s" and table["wheel_torque"]["unit"] == "N.m"
        xml.write_text(xml.read_text().replace(f'<powertrain method="{method}"/>', '<powertrain method="engine"/>'))
    # a car without the experiment reads the engine stage only
    assert STAGE.upstream_for(CarInputs.from_folder(car_dir, experiments=[])) == ("engine",)
    # the workbook's traction sheet: the columns, no parameter rows; read back as the model reads it
    xlsx, _ = write_outputs(
        tmp_path / "out", car="c", inputs={}, stages={"traction": table}, code_version="v", column_stages=("traction",)
    )
    assert _traction_from_workbook(xlsx) == {
        "wheel_speed": {"value": [50.0, 100.0, 150.0, 160.0, 200.0], "unit": "rad/s"},
        "wheel_torque": {"value": [2000.0, 1500.0, 1000.0, 1700.0, 1400.0], "unit": "N.m"},
    }
