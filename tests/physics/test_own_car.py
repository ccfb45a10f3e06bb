"""The README's "Point it at your own car" steps, on a car whose XML has its own layout and units.

``tests/resources/owncar/racecar.xml`` is the reference car written as another team would write it
(other element names; g, mm, cm2, kN/m, N.s/mm, %, ms). Following the README: ``carparam new-car``
makes the folder, the user writes the vehicle mapping and confirms the experiment mapping, and the
static, braking and engine stages run through their carparam functions. Same car, other layout: the
results must be the reference car's, and meet the hand calculations.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from carparam.carfolder.scaffold import CONFIRM, unconfirmed_lines
from carparam.fmu.description import check_variables
from carparam.fmu.mapping import read_experiment_mapping
from carparam.fmu.simulate import simulate_fmu
from carparam.io.car import load_car
from carparam.io.sources import make_resolver
from carparam.io.vehicle import HYBRID_DEPLOYMENT, PARAMETERS
from carparam.stages.braking import BrakeAxle, compute_braking_parameters
from carparam.stages.engine import full_throttle_curve, wheel_torque_envelope
from carparam.stages.static import STATIC_SIGNALS, compute_static_parameters
from carparam.tyre import read_tir
from carparam.units import to_si

REPO = Path(__file__).resolve().parents[2]
REF = REPO / "data" / "cars" / "f3-ref"
OWN_XML = REPO / "tests" / "resources" / "owncar" / "racecar.xml"

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="needs gcc (refcar.build)")

#: step 3 of the README: the user's vehicle mapping for racecar.xml, written from docs/vehicle-xml.md
OWN_VEHICLE_MAPPING = """
[parameters]
"chassis.mass" = { path = "Body/Weight" }
"chassis.cog_x" = { path = "Body/CentreOfGravity@X" }
"chassis.cog_y" = { path = "Body/CentreOfGravity@Y" }
"chassis.cog_z" = { path = "Body/CentreOfGravity@Z" }
"chassis.ixx" = { path = "Body/MomentsOfInertia@Roll" }
"chassis.iyy" = { path = "Body/MomentsOfInertia@Pitch" }
"chassis.izz" = { path = "Body/MomentsOfInertia@Yaw" }
"chassis.ride_height_front_x" = { path = "Body/RideHeightRef[@position='front']@X" }
"chassis.ride_height_front_z" = { path = "Body/RideHeightRef[@position='front']@Z" }
"chassis.ride_height_rear_x" = { path = "Body/RideHeightRef[@position='rear']@X" }
"chassis.ride_height_rear_z" = { path = "Body/RideHeightRef[@position='rear']@Z" }
"driver.mass" = { path = "Pilot/Weight" }
"driver.cog_x" = { path = "Pilot/CentreOfGravity@X" }
"driver.cog_z" = { path = "Pilot/CentreOfGravity@Z" }
"ballast.mass" = { path = "Ballast/Weight" }
"ballast.cog_x" = { path = "Ballast/CentreOfGravity@X" }
"ballast.cog_y" = { path = "Ballast/CentreOfGravity@Y" }
"ballast.cog_z" = { path = "Ballast/CentreOfGravity@Z" }
"drivetrain.gear_ratios" = { path = "Transmission/Gears", unit = "1" }
"drivetrain.final_drive" = { path = "Transmission/FinalDrive", unit = "1" }
"drivetrain.primary_ratio" = { path = "Transmission/Primary", unit = "1" }
"drivetrain.efficiency" = { path = "Transmission/Efficiency" }
"drivetrain.shift_time" = { path = "Transmission/ShiftTime" }
"engine.speed" = { path = "PowerUnit/Map/Rpm" }
"engine.throttle" = { path = "PowerUnit/Map/Pedal" }
"engine.torque" = { path = "PowerUnit/Map/Torque" }
"engine.inertia" = { path = "PowerUnit/RotatingInertia" }
"""
_CORNER = {
    "wheel_centre_x": "WheelCentre@X",
    "wheel_centre_y": "WheelCentre@HalfTrack",
    "unsprung_mass": "UnsprungWeight",
    "wheel_spin_inertia": "WheelInertia",
    "spring_rate": "Spring@Stiffness",
    "spring_motion_ratio": "Spring@MotionRatio",
    "heave_spring_rate": "ThirdSpring@Stiffness",
    "heave_motion_ratio": "ThirdSpring@MotionRatio",
    "arb_rate": "Stabiliser@Stiffness",
    "arb_motion_ratio": "Stabiliser@Ratio",
    "damper_rate": "Damper@Coefficient",
    "heave_damper_rate": "ThirdDamper@Coefficient",
    "static_camber": "Camber",
    "tyre_file": "Tyre@File",
    "brake_piston_area": "Caliper@PistonArea",
    "brake_effective_radius": "Disc@EffectiveRadius",
    "brake_pad_friction": "Pad@Mu",
}
_UNITLESS = {"spring_motion_ratio", "heave_motion_ratio", "brake_pad_friction"}
OWN_VEHICLE_MAPPING += "".join(
    f'"{axle}.{name}" = {{ path = "Suspension/Corner[@side=\'{axle[0].upper()}\']/{where}"'
    + (', unit = "1"' if name in _UNITLESS else "")
    + " }\n"
    for axle in ("front", "rear")
    for name, where in _CORNER.items()
)


@pytest.fixture(scope="module")
def static_fmu(tmp_path_factory):
    """A user's static FMU: here the reference one, whose every parameter the mapping sets from the XML."""
    from refcar.build import build_car_fmus

    folder = tmp_path_factory.mktemp("ref") / "f3-ref"
    shutil.copytree(REF, folder, ignore=shutil.ignore_patterns("fmus", "*.fmu"))
    return build_car_fmus(folder, only=["static"])["static"]


def _confirm(path: Path, extra: str = "") -> None:
    text = "\n".join(
        line[len(CONFIRM) :] if line.startswith(CONFIRM) else line for line in path.read_text().splitlines()
    )
    path.write_text(text.replace("[parameters]\n", "[parameters]\n" + extra, 1) if extra else text)


def _stages(car_dir: Path, fmu: Path) -> dict:
    """Static, braking and engine stages of a car folder, through carparam's functions."""
    car = load_car(car_dir)
    vehicle = car.read_vehicle()
    tyres = {a: read_tir(vehicle.resolve_path(vehicle[f"{a}.tyre_file"])) for a in ("front", "rear")}
    mapping = read_experiment_mapping(car.experiment("static")["mapping"])
    outputs = mapping.output_variables(STATIC_SIGNALS)
    check_variables(fmu, outputs + list(mapping.parameters), mapping_file=mapping.path)
    resolve = make_resolver(vehicle, tyres, car.stage_options("static"), mapping.path)
    run = simulate_fmu(
        fmu,
        start_values=mapping.start_values(resolve),
        output=outputs,
        start_time=mapping.start_time,
        stop_time=mapping.stop_time,
        step_size=mapping.step_size,
    )
    final = {k: float(v[-1]) for k, v in mapping.to_semantic(run, STATIC_SIGNALS).items()}
    static = compute_static_parameters(final, **car.stage_options("static"))
    opts = car.stage_options("braking")
    axles = {
        a: BrakeAxle(
            vehicle[f"{a}.brake_piston_area"],
            vehicle[f"{a}.brake_effective_radius"],
            vehicle[f"{a}.brake_pad_friction"],
        )
        for a in ("front", "rear")
    }
    braking = compute_braking_parameters(
        axles["front"],
        axles["rear"],
        max_pressure_pa=to_si(opts["max_pressure_bar"], "bar"),
        brake_bias_front=opts["brake_bias_front"],
    )
    rpm = 60.0 / (2.0 * math.pi)
    curve = full_throttle_curve(vehicle["engine.speed"] * rpm, vehicle["engine.throttle"], vehicle["engine.torque"])
    env = wheel_torque_envelope(
        curve.engine_speed_rpm,
        curve.engine_torque_nm,
        vehicle["drivetrain.gear_ratios"],
        vehicle["drivetrain.final_drive"],
        vehicle["drivetrain.primary_ratio"],
        vehicle["drivetrain.efficiency"],
    )
    return {"vehicle": vehicle, "static": static, "braking": braking, "engine": env}


@pytest.fixture(scope="module")
def own(tmp_path_factory, static_fmu):
    from flows.cli import main

    root = tmp_path_factory.mktemp("own")
    car = root / "oc-1"
    # step 1: carparam new-car
    assert (
        main(
            [
                "new-car",
                str(car),
                "--xml",
                str(OWN_XML),
                "--fmu",
                f"static={static_fmu}",
                "--tir",
                f"front={REF / 'tyres' / 'front.tir'}",
                "--tir",
                f"rear={REF / 'tyres' / 'rear.tir'}",
            ]
        )
        == 0
    )
    # step 2: carparam check lists what is left (the skeletons' suggestions are not yet confirmed)
    assert main(["check", str(car)]) == 1
    # step 3: the vehicle mapping for this layout (units come from the XML's unit attributes)
    (car / "mappings" / "vehicle.toml").write_text(OWN_VEHICLE_MAPPING)
    # step 4: the static mapping's suggestions checked and accepted, the three it could not find added;
    # car.toml: the suggested braking options accepted
    _confirm(
        car / "mappings" / "static.toml",
        'ballast_x = { source = "vehicle:ballast.cog_x" }\nballast_y = { source = "vehicle:ballast.cog_y" }\n'
        'ballast_z = { source = "vehicle:ballast.cog_z" }\n',
    )
    _confirm(car / "car.toml")
    assert [unconfirmed_lines(p) for p in (car / "car.toml", car / "mappings" / "static.toml")] == [[], []]
    # step 5: carparam check is clean, then run
    assert main(["check", str(car)]) == 0
    return _stages(car, car / "fmus" / "static.fmu")


@pytest.fixture(scope="module")
def ref(static_fmu):
    return _stages(REF, static_fmu)


def test_every_vehicle_parameter_reads_as_the_reference_cars(own, ref):
    for name, p in PARAMETERS.items():
        a, b = own["vehicle"].get(name), ref["vehicle"].get(name)
        if name == "powertrain.method":  # not in racecar.xml; the reference says "engine", the default
            assert a is None and b == "engine"
        elif name in HYBRID_DEPLOYMENT:  # racecar.xml has no motor and no rule; the reference writes one (unused)
            assert a is None and b is not None, name
        elif p.kind == "text":
            assert a == b, name
        else:
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=0, err_msg=name)


def test_static_stage_gives_the_reference_cars_numbers(own, ref):
    mine, theirs = own["static"].parameters, ref["static"].parameters
    assert set(mine) == set(theirs)
    for name in theirs:
        assert mine[name].value == pytest.approx(theirs[name].value, rel=1e-9, abs=1e-12), name
    # by hand: 497 kg chassis + 80 kg driver + 10 kg ballast + 2 x (20 + 23) kg unsprung
    assert mine["total_mass"].value == pytest.approx(673.0, rel=1e-12)
    assert mine["wheelbase"].value == pytest.approx(2.88, abs=5e-3)  # 2880 mm design, at equilibrium


def test_braking_stage_meets_the_hand_calculation(own):
    p = own["braking"].parameters
    # M = 2 BB p A R mu at 120 bar, BB 0.6: front 2 * 0.6 * 1.2e7 * 40.72e-4 * 0.115 * 0.45
    assert p["max_brake_torque_front"].value == pytest.approx(3034.4544, rel=1e-12)
    assert p["max_brake_torque_rear"].value == pytest.approx(1170.4176, rel=1e-12)


def test_engine_stage_gives_the_reference_envelope(own, ref):
    a, b = own["engine"], ref["engine"]
    np.testing.assert_allclose(a.wheel_torque, b.wheel_torque, rtol=1e-12)
    np.testing.assert_allclose(a.shift_engine_speed, b.shift_engine_speed, rtol=1e-12)
    # by hand: peak 430 N m x 2.92 x 3.10 x 1.0 x 92 % in first gear
    assert a.wheel_torque.max() == pytest.approx(430.0 * 2.92 * 3.10 * 0.92, rel=1e-12)
