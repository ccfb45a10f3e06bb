"""Stale reference FMUs: ``carparam check`` (and so the flow) says which FMU was built from older
files than the car's and how to rebuild it; a fresh build, or a user's own FMU, gives no warning."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from carparam.runs.stale import record_path, stale_fmu_warnings

REPO = Path(__file__).resolve().parents[2]
REFERENCE = REPO / "data" / "cars" / "f3-ref"


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    """A copy of the reference car whose static FMU is built (with its build record) for the copy."""
    from refcar.build import build_car_fmus

    folder = tmp_path_factory.mktemp("stale") / "car"
    shutil.copytree(REFERENCE, folder, ignore=shutil.ignore_patterns("fmus"))
    build_car_fmus(folder, only=["static"], kinds=())
    return folder


def _experiments(folder: Path) -> dict:
    from carparam.io.car import load_car

    return {k: v for k, v in load_car(folder).experiments.items() if k == "static"}


def test_a_fresh_build_is_not_stale(car):
    record = json.loads(record_path(car / "fmus" / "static.fmu").read_text())
    assert set(record["builds"]) == {"f3-ref"}
    build = record["builds"]["f3-ref"]
    # the static mapping sets every XML value at run time: no XML value, group or option is baked in
    assert set(build["inputs"]) == {"mappings/static.toml", "tyres/front.tir", "tyres/rear.tir"}
    assert build["baked"] == {"vehicle_xml": "vehicle.xml", "parameters": {}, "groups": {}, "options": {}}
    assert "fmus/static/model.c" in build["sources"]
    assert stale_fmu_warnings(car, "f3-ref", _experiments(car)) == {}


def test_an_edit_of_a_baked_value_names_the_fmu_the_value_and_the_rebuild(car, tmp_path):
    from refcar.build import build_car_fmus

    fmu = car / "fmus" / "static.fmu"
    xml = car / "vehicle.xml"
    original = xml.read_text()
    experiments = {"static": {"fmu": fmu, "mapping": car / "mappings" / "static.toml"}}
    record = json.loads(record_path(fmu).read_text())
    try:
        # a record that baked in the chassis mass (as the vehicle-dynamics FMU bakes its sprung mass)
        baked = record["builds"]["f3-ref"]["baked"]
        baked["parameters"] = {"chassis.mass": 497.0, "front.brake_pad_friction": 0.45}
        record_path(fmu).write_text(json.dumps(record))
        xml.write_text(original + "\n<!-- edited -->\n")  # a comment: no value moved
        assert stale_fmu_warnings(car, "f3-ref", experiments) == {}
        xml.write_text(original.replace('<mass unit="kg">497.0</mass>', '<mass unit="kg">507.0</mass>', 1))
        found = stale_fmu_warnings(car, "f3-ref", experiments)
        assert list(found) == ["static"]
        message = found["static"]
        assert message.startswith(f"{fmu}: stale reference FMU: built from another version of {xml} (chassis.mass);")
        assert f"-m refcar.build --car {car} (or make fmus CAR={car})" in message
        # carparam check reports it as a warning of the static experiment
        from carparam.carfolder.check import check_car

        assert message in check_car(car).warnings["static"]
        # an options table the build read, and another mapping than the one it was built with
        baked["options"] = {"static": {"settle_tolerance_m_per_s": 1.0}}
        record_path(fmu).write_text(json.dumps(record))
        other = {"static": {"fmu": fmu, "mapping": car / "mappings" / "acceleration.toml"}}
        (message,) = stale_fmu_warnings(car, "f3-ref", other).values()
        assert f"{xml} (chassis.mass), {car / 'car.toml'} [options.static], " in message
        assert f"{car / 'mappings' / 'acceleration.toml'} (it was built with another mapping)" in message
        build_car_fmus(car, only=["static"], kinds=())  # the rebuild writes the record the static FMU bakes
        assert stale_fmu_warnings(car, "f3-ref", _experiments(car)) == {}
    finally:
        xml.write_text(original)
        build_car_fmus(car, only=["static"], kinds=())


def test_a_source_edit_and_another_cars_build_are_found(car, monkeypatch, tmp_path):
    import carparam.runs.stale as stale

    # src/refcar as the build saw it, with one source edited since
    root = tmp_path / "refcar"
    shutil.copytree(REPO / "src" / "refcar", root, ignore=shutil.ignore_patterns("__pycache__"))
    (root / "fmus" / "static" / "model.c").write_text("/* edited */\n")
    monkeypatch.setattr(stale, "refcar_root", lambda: root)
    (message,) = stale_fmu_warnings(car, "f3-ref", _experiments(car)).values()
    assert "built from another version of src/refcar/fmus/static/model.c;" in message
    monkeypatch.undo()
    # another car id: this FMU was not built for it
    (message,) = stale_fmu_warnings(car, "other-car", _experiments(car)).values()
    assert "reference FMU not built for car other-car" in message


def test_a_users_own_fmu_has_no_record_and_is_not_checked(tmp_path):
    fmu = tmp_path / "mine.fmu"
    shutil.copy(REFERENCE / "fmus" / "static.fmu", fmu)
    assert stale_fmu_warnings(tmp_path, "mine", {"static": {"fmu": fmu}}) == {}


@pytest.mark.slow  # builds the acceleration FMU twice (about 30 s on 2 busy cores)
def test_the_flow_rebuilds_a_stale_fmu_so_the_run_uses_the_edited_xml(car):
    """What the flow does before any stage (flows.full_car._rebuild_stale): an edit of a value an FMU
    bakes in reaches the FMU; an edit of one its mapping sets at run time rebuilds nothing."""
    import fmpy

    from carparam.io.car import load_car
    from carparam.runs.stale import rebuild_stale_fmus
    from refcar.build import build_car_fmus

    def sprung_mass(fmu):
        md = fmpy.read_model_description(str(fmu))
        return float(next(v.start for v in md.modelVariables if v.name == "sprung_mass"))

    build_car_fmus(car, only=["acceleration"], kinds=())
    experiments = {k: v for k, v in load_car(car).experiments.items() if k in ("static", "acceleration")}
    fmu = car / "fmus" / "acceleration.fmu"
    xml = car / "vehicle.xml"
    original = xml.read_text()
    before = sprung_mass(fmu)
    said: list[str] = []
    try:
        # the final drive: set at run time by the acceleration mapping, and not baked in otherwise
        xml.write_text(original.replace("<final_drive>3.10</final_drive>", "<final_drive>3.20</final_drive>", 1))
        assert xml.read_text() != original
        assert rebuild_stale_fmus(car, "f3-ref", experiments, say=said.append) == [] and said == []
        # the chassis mass: the build's default of the sprung mass (+10 kg exactly) and its pitch inertia
        xml.write_text(original.replace('<mass unit="kg">497.0</mass>', '<mass unit="kg">507.0</mass>', 1))
        assert rebuild_stale_fmus(car, "f3-ref", experiments, say=said.append) == ["acceleration"]
        assert sprung_mass(fmu) - before == pytest.approx(10.0, abs=1e-9)  # the new XML value is in the FMU
        assert stale_fmu_warnings(car, "f3-ref", experiments) == {}
        assert len(said) == 1 and said[0].endswith(": rebuilding it now") and "(chassis.mass)" in said[0]
        assert rebuild_stale_fmus(car, "f3-ref", experiments, say=said.append) == []  # fresh: nothing run
    finally:
        xml.write_text(original)
        rebuild_stale_fmus(car, "f3-ref", experiments, say=said.append)


def test_a_brake_edit_reaches_the_vehicle_fmu_through_its_mapping_without_a_rebuild(car_copy):
    """The truth follows the car: the vehicle-dynamics FMU takes the pad friction at run time from
    its mapping (as a user's FMU would), so after an edit no FMU is stale and the full vehicle's
    brake torques are the braking stage's for the edited car (2 BB p A R mu per axle)."""
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.fmu.simulate import simulate_fmu
    from carparam.io.car import load_car
    from carparam.stages.braking import BrakeAxle, compute_braking_parameters
    from carparam.stages.reference_manoeuvres import mapping_parameters

    xml = car_copy / "vehicle.xml"
    text = xml.read_text()
    assert text.count('<brake_pad friction="0.45"/>') == 2
    xml.write_text(text.replace('<brake_pad friction="0.45"/>', '<brake_pad friction="0.55"/>'))
    car = load_car(car_copy)
    v = car.read_vehicle()
    assert stale_fmu_warnings(car_copy, car.id, car.experiments) == {}  # nothing to rebuild
    exp = car.experiments["vehicle_dynamics"]
    params = mapping_parameters(read_experiment_mapping(exp["mapping"]), v)
    assert params["brake_pad_friction_front"] == params["brake_pad_friction_rear"] == 0.55
    p, bb = 3.0e6, 0.6
    wheels = ("fl", "fr", "rl", "rr")
    run = {"initial_speed": 60.0, "driveline_mode": 0, "speed_control": 0, "brake_pressure": p, "brake_bias_front": bb}
    out = [f"brake_torque_{w}" for w in wheels] + ["speed"]
    r = simulate_fmu(str(exp["fmu"]), start_values=params | run, stop_time=0.3, output=out, step_size=0.01)
    axles = {
        a: BrakeAxle(v[f"{a}.brake_piston_area"], v[f"{a}.brake_effective_radius"], v[f"{a}.brake_pad_friction"])
        for a in ("front", "rear")
    }
    stage = compute_braking_parameters(axles["front"], axles["rear"], max_pressure_pa=p, brake_bias_front=bb)
    assert r["speed"][-1] > 40.0  # wheels still turning: the full torque acts
    for axle, (left, right) in (("front", ("fl", "fr")), ("rear", ("rl", "rr"))):
        expected = stage.parameters[f"max_brake_torque_{axle}"].value
        assert abs(r[f"brake_torque_{left}"][-1] + r[f"brake_torque_{right}"][-1] - expected) / expected < 1e-9
    # the FMU as built (without its mapping's values) still brakes with the XML's pad friction at build
    built = simulate_fmu(str(exp["fmu"]), start_values=run, stop_time=0.3, output=out, step_size=0.01)
    ratio = (built["brake_torque_fl"][-1] + built["brake_torque_fr"][-1]) / (
        r["brake_torque_fl"][-1] + r["brake_torque_fr"][-1]
    )
    assert ratio == pytest.approx(0.45 / 0.55, rel=1e-9)
