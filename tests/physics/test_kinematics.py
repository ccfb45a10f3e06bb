"""Kinematics of the reference axle: closed-form cases, symmetry, virtual work, bad input, the FMU."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from carparam.errors import VehicleParameterError
from refcar.hardpoints_f3 import AXLES
from refcar.kinematics import (
    AssemblyError,
    AxleKinematics,
    AxleModel,
    CornerHardpoints,
    SweepRange,
    ToggleError,
    read_kinematics_xml,
)

REPO = Path(__file__).resolve().parents[2]

# --- a planar linkage with a closed-form answer -------------------------------------------
# Parallelogram wishbones of length L = 0.4 m (pivot axes along x at y = -0.2 m, z = 0.1 / 0.4 m),
# a tie rod in the same parallelogram (no steer), the pushrod vertical from the lower wishbone at
# d = 0.3 m from its axis to a rocker arm of r_p = 0.1 m on an x axis, damper arm r_d = 0.08 m
# perpendicular to a horizontal damper. At design: dz/dtheta = L r_p / d, MR_damper = L r_p / (d r_d).
L, D, RP, RD = 0.4, 0.3, 0.1, 0.08
PLANAR = CornerHardpoints(
    lower_front_pivot=(-0.1, -0.2, 0.1),
    lower_rear_pivot=(0.1, -0.2, 0.1),
    upper_front_pivot=(-0.1, -0.2, 0.4),
    upper_rear_pivot=(0.1, -0.2, 0.4),
    lower_ball_joint=(0.0, -0.6, 0.1),
    upper_ball_joint=(0.0, -0.6, 0.4),
    tie_rod_outer=(0.1, -0.6, 0.25),
    tie_rod_inner=(0.1, -0.2, 0.25),
    wheel_centre=(0.0, -0.7, 0.25),
    spin_axis_inner=(0.0, -0.6, 0.25),
    pushrod_outer=(0.0, -0.5, 0.1),
    pushrod_inner=(0.0, -0.5, 0.5),
    rocker_pivot=(0.0, -0.4, 0.5),
    rocker_axis=(-1.0, 0.0, 0.0),
    damper_rocker=(0.0, -0.4, 0.58),
    damper_chassis=(0.0, -0.15, 0.58),
    heave_spring_rocker=(0.02, -0.4, 0.45),
    heave_damper_rocker=(0.04, -0.4, 0.44),
    drop_link_rocker=(0.0, -0.35, 0.5),
    arb_arm_end=(0.0, -0.35, 0.4),
    arb_pivot=(0.07, -0.35, 0.4),
    arb_axis=(0.0, 1.0, 0.0),
    rack_axis=(0.0, 0.0, 0.0),
    pushrod_on="lower_wishbone",
)


def _planar_closed_form(z):
    """Rocker angle and damper compression of the planar case by circle intersection (y-z plane)."""
    a = math.asin(z / L)
    po = np.array([-0.2 - D * math.cos(a), 0.1 + D * math.sin(a)])  # pushrod outer (y, z)
    c = np.array([-0.4, 0.5])  # rocker pivot
    # pushrod inner: |p - c| = RP, |p - po| = 0.4 (design pushrod length), branch near (-0.5, 0.5)
    dvec = po - c
    dist = np.linalg.norm(dvec)
    along = (RP**2 - 0.4**2 + dist**2) / (2 * dist)
    h = math.sqrt(RP**2 - along**2)
    base = c + along * dvec / dist
    perp = np.array([-dvec[1], dvec[0]]) / dist
    cands = [base + h * perp, base - h * perp]
    p = min(cands, key=lambda q: np.linalg.norm(q - np.array([-0.5, 0.5])))
    phi = math.atan2(p[1] - c[1], p[0] - c[0]) - math.pi  # rotation from the design (-RP, 0)
    phi = (phi + math.pi) % (2 * math.pi) - math.pi
    theta = -phi  # the rocker axis is -x
    dr = c + RD * np.array([-math.sin(phi), math.cos(phi)])  # damper arm starts straight up
    comp = 0.25 - np.linalg.norm(dr - np.array([-0.15, 0.58]))
    return theta, comp


@pytest.fixture(scope="module")
def planar():
    return AxleModel(AxleKinematics("planar", PLANAR))


def test_planar_design_point_matches_hand_calculation(planar):
    out = planar.solve(0.0, 0.0).outputs
    assert_allclose(out["mr_torsion_left"], L * RP / D, rtol=1e-10)
    assert_allclose(out["mr_damper_left"], L * RP / (D * RD), rtol=1e-10)


@pytest.mark.parametrize("z", [-0.03, -0.012, 0.02, 0.03])
def test_planar_motion_ratios_match_closed_form_over_travel(planar, z):
    out = planar.solve(z, 0.0).outputs
    theta, comp = _planar_closed_form(z)
    assert_allclose(out["rocker_angle_left"], theta, atol=1e-10)
    assert_allclose(out["damper_compression_left"], comp, atol=1e-10)
    h = 1e-6
    t1, c1 = _planar_closed_form(z + h)
    t0, c0 = _planar_closed_form(z - h)
    assert_allclose(out["mr_torsion_left"], 2 * h / (t1 - t0), rtol=1e-6)
    assert_allclose(out["mr_damper_left"], 2 * h / (c1 - c0), rtol=1e-6)


# --- symmetry ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def front():
    return AxleModel(AXLES["front"])


def test_symmetric_axle_left_and_right_mirror(front):
    z = np.linspace(-0.03, 0.03, 7)
    par = front.solve_path(z, z, 0 * z)
    for a, b in (
        ("mr_damper_left", "mr_damper_right"),
        ("mr_torsion_left", "mr_torsion_right"),
        ("camber_left", "camber_right"),
    ):
        assert_allclose(par[a], par[b], rtol=1e-10, atol=1e-14)
    assert_allclose(par["steer_angle_left"], -par["steer_angle_right"], atol=1e-12)
    # swapping the wheels mirrors the pose: left at (z1, z2) equals right at (z2, z1)
    one = front.solve(0.02, -0.01).outputs
    two = front.solve(-0.01, 0.02).outputs
    assert_allclose(one["mr_damper_left"], two["mr_damper_right"], rtol=1e-10)
    assert_allclose(one["arb_twist"], -two["arb_twist"], rtol=1e-10)
    assert_allclose(one["mr_arb"], two["mr_arb"], rtol=1e-10)


def test_arb_inactive_and_heave_independent_of_arb_in_parallel_travel(front):
    z = np.linspace(-0.03, 0.03, 5)
    par = front.solve_path(z, z, 0 * z)
    assert_allclose(par["arb_twist"], 0.0, atol=1e-12)
    # with steer, the front pushrods (on the uprights) move unequally: the ARB twists (thesis 6.1)
    steered = front.solve_path(z, z, 0.03 + 0 * z)
    assert np.all(np.abs(steered["arb_twist"]) > 1e-3)
    hp = AXLES["front"].left
    longer_arm = replace(hp, arb_pivot=(hp.arb_pivot[0] + 0.03, hp.arb_pivot[1], hp.arb_pivot[2]))
    other = AxleModel(AxleKinematics("front", longer_arm)).solve_path(z, z, 0 * z)
    ref = front.solve_path(z, z, 0 * z)
    assert_allclose(other["mr_heave_spring"], ref["mr_heave_spring"], rtol=1e-12)
    assert_allclose(other["arb_twist"], 0.0, atol=1e-12)
    assert not np.allclose(other["mr_arb"][2], ref["mr_arb"][2], rtol=1e-3)  # the ARB itself did change


# --- virtual work: force at the wheel from a unit element force = 1/MR ---------------------
@pytest.mark.parametrize("zl,zr,rack", [(0.0, 0.0, 0.0), (0.015, -0.01, 0.02)])
def test_virtual_work_identity(front, zl, zr, rack):
    """Unit element force F: wheel force = dV/dz = F ds/dz by finite differences of the energy."""
    h = 1e-5
    mid = front.solve(zl, zr, rack).outputs

    def s(a, b):
        return front.solve(a, b, rack).outputs

    up, dn = s(zl + h, zr), s(zl - h, zr)
    fw_damper = (up["damper_compression_left"] - dn["damper_compression_left"]) / (2 * h)
    fw_torsion = (up["rocker_angle_left"] - dn["rocker_angle_left"]) / (2 * h)
    assert_allclose(fw_damper, 1 / mid["mr_damper_left"], rtol=1e-6)
    assert_allclose(fw_torsion, 1 / mid["mr_torsion_left"], rtol=1e-6)
    up, dn = s(zl + h, zr + h), s(zl - h, zr - h)  # heave: both wheels, F_s ds = 2 F_w dz_avg
    fw = (up["heave_spring_compression"] - dn["heave_spring_compression"]) / (2 * h) / 2
    assert_allclose(fw, 1 / mid["mr_heave_spring"], rtol=1e-6)
    up, dn = s(zl + h / 2, zr - h / 2), s(zl - h / 2, zr + h / 2)  # roll: unit ARB torque vs roll moment
    ratio = (up["roll_angle"] - dn["roll_angle"]) / (up["arb_twist"] - dn["arb_twist"])
    assert_allclose(AXLES["front"].track_m * ratio, mid["mr_arb"], rtol=1e-6)


def test_reference_geometry_is_plausible():
    for name, ax in AXLES.items():
        m = AxleModel(ax)
        z = np.linspace(-0.03, 0.03, 7)
        out = m.solve_path(z, 0 * z, 0 * z)
        assert np.all((out["mr_damper_left"] > 0.9) & (out["mr_damper_left"] < 1.1)), name
        assert out["mr_damper_left"][0] > out["mr_damper_left"][-1], name  # mildly progressive
        assert np.all((out["mr_torsion_left"] > 0.077) & (out["mr_torsion_left"] < 0.112)), name
    steer = AxleModel(AXLES["front"]).solve(0.0, 0.0, AXLES["front"].sweep.rack_travel_max_m).outputs
    assert 22 < math.degrees(steer["steer_angle"]) < 27
    assert AXLES["front"].track_m == pytest.approx(1.6) and AXLES["rear"].track_m == pytest.approx(1.55)


def test_xml_element_holds_the_reference_hardpoints():
    xml = REPO / "data" / "cars" / "f3-ref" / "vehicle.xml"
    if not xml.exists():
        pytest.skip("data/cars/f3-ref/vehicle.xml absent")
    axles = read_kinematics_xml(xml)
    for name in ("front", "rear"):
        assert axles[name].sweep == AXLES[name].sweep
        for f in ("lower_ball_joint", "pushrod_inner", "arb_pivot", "rocker_axis"):
            assert_allclose(getattr(axles[name].left, f), getattr(AXLES[name].left, f), atol=1e-9)


# --- bad input --------------------------------------------------------------------------
def test_unassemblable_design_names_the_loop():
    bad = replace(AXLES["front"].left, pushrod_length_m=1.5)
    with pytest.raises(AssemblyError, match=r"pushrod loop does not close.*pushrod_length_m = 1\.5000 m"):
        AxleModel(AxleKinematics("front", bad))


def test_sweep_reaching_toggle_stops_with_the_travel(planar):
    # the rocker arm lines up with the pushrod (dead centre) near z = 147.4 mm: cond rises to 1e3 just before
    with pytest.raises(ToggleError, match=r"near toggle at z_left = 14\d\.\d\d mm") as err:
        planar.solve_path(np.linspace(0.0, 0.2, 41), 0.0, 0.0)
    assert 0.140 < err.value.travel["z_left_m"] < 0.1475


def test_bad_hardpoint_values():
    with pytest.raises(VehicleParameterError, match="pushrod_on = 'rocker'"):
        replace(PLANAR, pushrod_on="rocker")
    with pytest.raises(VehicleParameterError, match="wheel travel"):
        SweepRange(wheel_travel_min_m=0.01)
    with pytest.raises(VehicleParameterError, match="missing .*arb_pivot"):
        from refcar.kinematics import parse_kinematics_xml

        parse_kinematics_xml(
            '<kinematics><axle name="front" unit="mm">'
            '<point name="wheel_centre" x="0" y="-800" z="280"/></axle></kinematics>'
        )


# --- the sweep FMU ------------------------------------------------------------------------
def test_generated_header_is_current_and_c_is_generated_by_the_build(tmp_path):
    import zipfile

    from refcar.suspension import COMMITTED_GENERATED, MODEL_DIR, build_suspension_fmu, generate_kinematics_sources

    generated = generate_kinematics_sources()
    for name in COMMITTED_GENERATED:
        assert (MODEL_DIR / name).read_text() == generated[name], (
            f"{name} is stale: run refcar.suspension.write_generated_sources()"
        )
    assert not (MODEL_DIR / "kinematics_gen.c").exists()  # generated at build time, not committed
    fmu = build_suspension_fmu(AXLES["front"], tmp_path / "s.fmu")
    with zipfile.ZipFile(fmu) as z:
        assert z.read("sources/kinematics_gen.c").decode() == generated["kinematics_gen.c"]


@pytest.fixture(scope="module")
def front_fmu(tmp_path_factory):
    pytest.importorskip("refcar.fmubuild")
    from refcar.suspension import build_suspension_fmu

    return build_suspension_fmu(AXLES["front"], tmp_path_factory.mktemp("susp") / "suspension_front.fmu")


def test_fmu_validates(front_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(front_fmu)) == []


def test_fmu_motion_ratios_equal_python_reference(front_fmu):
    from refcar.suspension import reference_sweep, run_sweep, sweep_cases

    cases = sweep_cases(AXLES["front"])
    pick = [cases[0], cases[7], cases[-1]]  # one-wheel, parallel, opposite (different racks)
    fmu = run_sweep(front_fmu, pick)
    ref = reference_sweep(AXLES["front"], pick)
    assert len(fmu) == len(ref) == 3 * AXLES["front"].sweep.ramp_points
    for col in (
        "z_wheel_left",
        "mr_damper_left",
        "mr_torsion_right",
        "mr_heave_spring",
        "mr_heave_damper",
        "mr_arb",
        "arb_twist",
        "steer_angle",
        "damper_compression_left",
    ):
        assert_allclose(fmu[col].to_numpy(), ref[col].to_numpy(), rtol=1e-9, atol=1e-12, err_msg=col)


def test_fmu_reports_toggle(tmp_path):
    pytest.importorskip("refcar.fmubuild")
    from carparam.errors import FmuError
    from carparam.fmu.simulate import simulate_fmu
    from refcar.suspension import build_suspension_fmu

    fmu = build_suspension_fmu(AxleKinematics("planar", PLANAR), tmp_path / "planar.fmu")
    inp = np.array(
        [(0.0, 0.0, 0.0, 0.0), (1.0, 0.2, 0.0, 0.0)],
        dtype=[("time", float), ("z_left", float), ("z_right", float), ("rack_travel", float)],
    )
    with pytest.raises(FmuError, match=r"near toggle at z_left = 14\d\.\d\d mm"):
        simulate_fmu(fmu, inputs=inp, output=["mr_damper_left"], stop_time=1.0, step_size=0.02)
