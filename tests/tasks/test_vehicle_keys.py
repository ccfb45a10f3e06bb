"""Cache keys hold the vehicle values a stage reads, not the XML's sha256 (carparam.stage_key.vehicle_reads).

Each test edits the reference car's vehicle XML (or a mapping) in a private copy and compares every
registry stage's own cache key before and after: an edit must change the key of exactly the stages
that read the edited field (directly, or as an FMU start value through an experiment mapping), and
no key when no stage reads it or the edit leaves every value as it was. The stages then run on a
vehicle view that refuses any read the key does not cover. Flow-level reruns (Prefect task states)
are asserted in tests/flows/test_full_car.py.
"""

from __future__ import annotations

import re

import pytest

from carparam.errors import StageError
from carparam.inputs import CarInputs
from carparam.registry import STAGES, all_stages
from carparam.stage import StageInputs
from carparam.stage_key import fingerprint_key, stage_car, stage_fingerprint, vehicle_reads

ALL_STAGES = all_stages()


def _keys(car_dir) -> dict[str, str]:
    car = CarInputs.from_folder(car_dir)
    return {s.name: fingerprint_key(stage_fingerprint(s, car)) for s in ALL_STAGES}


def _changed(before: dict, after: dict) -> set[str]:
    return {name for name in before if before[name] != after[name]}


def _edit(path, old: str, new: str, count: int = 1) -> None:
    text = path.read_text()
    assert text.count(old) >= count, old
    path.write_text(text.replace(old, new, count))


def test_field_read_only_through_an_experiment_mapping_reruns_that_stage(car_copy):
    xml = car_copy / "vehicle.xml"
    car = CarInputs.from_folder(car_copy)
    # chassis.ixx reaches the static stage only as an FMU start value (mappings/static.toml)
    assert 'chassis_ixx = { source = "vehicle:chassis.ixx" }' in (car_copy / "mappings" / "static.toml").read_text()
    assert not any("chassis.ixx" in s.vehicle_values for s in ALL_STAGES)
    assert "chassis.ixx" in vehicle_reads(STAGES[0], car)[0]
    before = _keys(car_copy)
    _edit(xml, 'ixx="45.0"', 'ixx="46.0"')
    assert _changed(before, _keys(car_copy)) == {"static"}


def test_brake_pad_friction_reruns_braking_and_the_full_vehicle_runs_only(car_copy):
    # braking reads it; the vehicle-dynamics mapping sets it on the FMU at run time (no rebuild), so
    # the stages that run that FMU key it too; the consistency check reads their results
    mapping = (car_copy / "mappings" / "vehicle_dynamics.toml").read_text()
    assert 'brake_pad_friction_front = { source = "vehicle:front.brake_pad_friction" }' in mapping
    before = _keys(car_copy)
    _edit(car_copy / "vehicle.xml", '<brake_pad friction="0.45"/>', '<brake_pad friction="0.50"/>')
    assert _changed(before, _keys(car_copy)) == {"braking", "reference_manoeuvres", "reference_lap"}


def test_field_no_stage_reads_reruns_nothing(car_copy):
    # an element the vehicle mapping declares as read by nothing (``ignore``): its edit changes no key
    _edit(car_copy / "mappings" / "vehicle.toml", "[parameters]", 'ignore = ["notes"]\n\n[parameters]')
    xml = car_copy / "vehicle.xml"
    text = xml.read_text()
    root_end = text.index(">", text.index("<vehicle")) + 1
    xml.write_text(text[:root_end] + "\n  <notes>setup of the first test day</notes>" + text[root_end:])
    before = _keys(car_copy)
    _edit(xml, "setup of the first test day", "setup after the second test day")
    assert _changed(before, _keys(car_copy)) == set()


def test_motor_limits_rerun_only_the_stages_of_the_models_lap(car_copy):
    # the engine stage publishes the motor and its deployment rule (the model's lap honours its energy
    # budget); the motor figures complete the traction stage's curve below the acceleration experiment's
    # first speed (the consistency and driven-lap models read that stage's result, not the XML), and the
    # acceleration stage reads them with the standing start it analyses; the FMUs built from them are
    # rebuilt by refcar.build (a new sha256 then reruns their stages), so the XML edit alone reruns
    # those three stages only
    car = CarInputs.from_folder(car_copy)
    readers = {s.name for s in ALL_STAGES if "hybrid.motor_max_power" in vehicle_reads(s, car)[0]}
    assert readers == {"engine", "acceleration", "traction"}
    before = _keys(car_copy)
    _edit(
        car_copy / "vehicle.xml",
        '<motor_max_power unit="kW">0</motor_max_power>',
        '<motor_max_power unit="kW">50</motor_max_power>',
    )
    _edit(
        car_copy / "vehicle.xml",
        '<motor_energy_max unit="MJ">0</motor_energy_max>',
        '<motor_energy_max unit="MJ">2</motor_energy_max>',
    )
    _edit(
        car_copy / "vehicle.xml",
        '<motor_max_torque unit="N.m">0</motor_max_torque>',
        '<motor_max_torque unit="N.m">400</motor_max_torque>',
    )
    v = CarInputs.from_folder(car_copy).vehicle
    assert v["hybrid.motor_max_power"] == 50e3 and v["hybrid.motor_energy_max"] == 2e6
    assert v["hybrid.motor_speed_max"] == pytest.approx(100.0)
    assert _changed(before, _keys(car_copy)) == {"engine", "acceleration", "traction"}


def test_value_identical_edits_rerun_nothing(car_copy):
    xml = car_copy / "vehicle.xml"
    before = _keys(car_copy)
    text = xml.read_text()
    text = text.replace("<vehicle", "<!-- a comment added by a test -->\n<vehicle", 1)
    text = text.replace('<brake_pad friction="0.45"/>', '<brake_pad  friction="0.450" />', 2)  # same value
    text = text.replace('ixx="45.0"', 'ixx="45"')  # read through the static mapping: same value
    text = text.replace("<aero ", "<aero\n    ", 1)  # whitespace in the aero group's start tag
    text = re.sub(r'(<axis name="yaw_angle" unit="deg">)-6 -3 0 3 6', r"\1 -6  -3 0 3 6 ", text, count=1)
    text = text.replace("  </aero>", "  <!-- inside the group -->\n  </aero>", 1)
    assert text != xml.read_text()
    xml.write_text(text)
    assert _changed(before, _keys(car_copy)) == set()


def test_value_given_in_another_unit_reruns_nothing(car_copy):
    xml = car_copy / "vehicle.xml"
    si = CarInputs.from_folder(car_copy).vehicle["front.spring_rate"]
    before = _keys(car_copy)
    # 130 N/mm written as 130000 N/m: the same SI value (130 x 1000 is exact), so the same key
    _edit(xml, '<corner_spring rate_unit="N/mm" rate="130"', '<corner_spring rate_unit="N/m" rate="130000"')
    assert CarInputs.from_folder(car_copy).vehicle["front.spring_rate"] == si == 130e3
    assert _changed(before, _keys(car_copy)) == set()


def test_aero_map_edit_reruns_the_stages_that_read_the_group(car_copy):
    before = _keys(car_copy)
    _edit(
        car_copy / "vehicle.xml",
        '<axis name="yaw_angle" unit="deg">-6 -3 0 3 6',
        '<axis name="yaw_angle" unit="deg">-6 -3 0 3 7',
    )
    readers = {s.name for s in ALL_STAGES if "aero" in s.vehicle_groups}
    assert {"aero_training_data", "aero_validation", "aero_sensitivity"} <= readers
    assert _changed(before, _keys(car_copy)) == readers


def test_override_in_car_toml_reruns_the_stages_reading_it(car_copy):
    before = _keys(car_copy)
    toml = car_copy / "car.toml"
    toml.write_text(toml.read_text() + '\n[vehicle_overrides]\n"rear.brake_pad_friction" = 0.5\n')
    assert _changed(before, _keys(car_copy)) == {"braking", "reference_manoeuvres", "reference_lap"}


def test_vehicle_source_added_to_a_mapping_enters_the_key(car_copy):
    """A start value a user maps from the XML is part of the stage's key, with no code change."""
    mapping = car_copy / "mappings" / "acceleration.toml"
    _edit(mapping, "[parameters]\n", '[parameters]\nrear_pad_mu = { source = "vehicle:rear.brake_pad_friction" }\n')
    car = CarInputs.from_folder(car_copy)
    acceleration = next(s for s in STAGES if s.name == "acceleration")
    assert "rear.brake_pad_friction" in vehicle_reads(acceleration, car)[0]
    before = _keys(car_copy)
    _edit(car_copy / "vehicle.xml", '<brake_pad friction="0.45"/>', '<brake_pad friction="0.50"/>', 2)
    # (the vehicle-dynamics mapping's own pad-friction entries key the full-vehicle stages as well)
    assert _changed(before, _keys(car_copy)) == {"braking", "acceleration", "reference_manoeuvres", "reference_lap"}


def test_a_read_the_key_does_not_cover_is_refused(car_copy):
    car = CarInputs.from_folder(car_copy)
    braking = next(s for s in STAGES if s.name == "braking")
    view = stage_car(braking, car).vehicle
    assert view["front.brake_pad_friction"] == pytest.approx(0.45)
    with pytest.raises(StageError, match=r"stage braking reads vehicle parameter 'chassis.mass'.*BrakingStage"):
        view["chassis.mass"]
    with pytest.raises(StageError, match=r"stage braking reads vehicle parameter 'powertrain.method'"):
        view.get("powertrain.method", "engine")  # never a silent default
    with pytest.raises(StageError, match=r"stage braking reads vehicle group 'aero'"):
        view.group("aero")
    # the stage itself runs on the view and gives the numbers of the full vehicle
    full = braking.run(StageInputs(car), braking.options(car))
    viewed = braking.run(StageInputs(stage_car(braking, car)), braking.options(car))
    assert viewed.parameter_table() == full.parameter_table()


def test_reference_manoeuvres_key_the_brake_bias_not_the_braking_result(car_copy):
    """The manoeuvres read only the bias of [options.braking]: a bias edit reruns them, a pressure edit does not."""
    toml = car_copy / "car.toml"
    from carparam.stages.reference_manoeuvres import STAGE as manoeuvres

    assert manoeuvres in STAGES and "braking" not in manoeuvres.upstream
    assert manoeuvres.brake_bias(CarInputs.from_folder(car_copy)) == 0.60
    before = _keys(car_copy)
    _edit(toml, "brake_bias_front = 0.60", "brake_bias_front = 0.58")
    # the driven lap reads the bias and the pressure range of [options.braking] too
    assert _changed(before, _keys(car_copy)) == {"braking", "reference_manoeuvres", "reference_lap"}
    before = _keys(car_copy)
    _edit(toml, "max_pressure_bar = 120.0", "max_pressure_bar = 110.0")
    assert _changed(before, _keys(car_copy)) == {"braking", "reference_lap"}
    _edit(toml, "brake_bias_front = 0.58", "brake_bias_front = 1.2")
    with pytest.raises(Exception, match=r"\[options\.braking\] brake_bias_front = 1\.2: .*less than 1"):
        manoeuvres.brake_bias(CarInputs.from_folder(car_copy))
