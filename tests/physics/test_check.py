"""``carparam check``: every problem of a car folder in one run, and the stage plan."""

from __future__ import annotations

import re

import pytest

from carparam.carfolder.check import check_car
from carparam.errors import InputFileError


@pytest.fixture(scope="module")
def registry():
    pytest.importorskip("prefect")
    from flows.full_car import STAGES, plan_stages

    return STAGES, plan_stages


def _edit(path, old, new):
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))


def test_reference_car_is_clean(reference_car_built, registry):
    stages, plan = registry
    result = check_car(reference_car_built, stages, plan)
    assert result.problems == []
    assert result.ok
    # every stage runs (the driven lap on the car's copy of the shipped circuit)
    assert set(result.run) == {s.name for s in stages}
    assert result.skipped == {}


def test_five_problems_reported_in_one_run(car_copy, registry):
    stages, plan = registry
    # 1. an unknown option in car.toml
    _edit(car_copy / "car.toml", "n_points = 61", "n_point = 61")
    # 2. a logged lap CSV with a short row
    lap = car_copy / "logged_lap.csv"
    lap.write_text(lap.read_text() + "1.0\n")
    # 3. a static signal mapped onto a variable the FMU does not have
    _edit(car_copy / "mappings" / "static.toml", '{ variable = "cog_z"', '{ variable = "cog_zz"')
    # 4. an unknown unit in the acceleration mapping
    _edit(car_copy / "mappings" / "acceleration.toml", 'unit = "rad/s" }', 'unit = "radps" }')
    # 5. the front tyre file loses a required coefficient
    _edit(car_copy / "tyres" / "front.tir", "FNOMIN                   = 1800", "FNOMINX = 1800")
    result = check_car(car_copy, stages, plan)
    text = "\n".join(result.problems)
    assert not result.ok
    assert len(result.problems) == 5, text
    assert re.search(r"car\.toml.*\[options\.tyre\].*n_point", text)
    assert re.search(r"logged_lap\.csv:\d+: .*row has 1 field", text)
    assert re.search(r"'cog_zz' \(closest: cog_z", text)
    assert re.search(r"acceleration\.toml.*radps", text)
    assert re.search(r"front\.tir.*FNOMIN", text)


def test_missing_experiment_is_a_skip_with_its_reason(car_copy, registry):
    stages, plan = registry
    toml = car_copy / "car.toml"
    text = toml.read_text()
    start = text.index("[experiments.aero_map]")
    end = text.index("\n[", start + 1)
    toml.write_text(text[:start] + text[end + 1 :])
    result = check_car(car_copy, stages, plan)
    assert result.ok, result.problems
    aero = {s.name for s in stages if "aero_map" in s.experiments}
    assert {"aero_training_data", "aero_training", "aero_validation"} <= aero
    # the consistency stage reads the aero network: skipped with its upstream (the driven lap: no track)
    assert set(result.skipped) == aero | {"consistency", "reference_lap"}
    for name in aero:
        assert f"the car has no [experiments.aero_map] in car.toml; the {name} stage needs it" == result.skipped[name]
    assert "aero_training" in result.skipped["consistency"] and "skipped" in result.skipped["consistency"]
    assert "stage aero_training skipped: the car has no [experiments.aero_map]" in result.summary()


def test_unreadable_car_toml_is_one_problem(tmp_path, registry):
    stages, plan = registry
    result = check_car(tmp_path / "nope", stages, plan)
    assert len(result.problems) == 1 and "does not exist" in result.problems[0]
    assert result.run == [] and result.skipped == {}
    with pytest.raises(InputFileError, match=r"^\S*nope: car folder does not exist"):
        result.raise_if_problems()


def test_vehicle_problem_and_the_tyres_it_hides(car_copy, registry):
    stages, plan = registry
    _edit(car_copy / "vehicle.xml", '<mass unit="kg">497.0</mass>', '<mass unit="kg">-497.0</mass>')
    _edit(car_copy / "mappings" / "static.toml", '{ variable = "cog_z"', '{ variable = "cog_zz"')
    result = check_car(car_copy, stages, plan)
    assert len(result.problems) == 2, result.problems
    assert re.search(r"vehicle\.xml:11 <mass>: chassis\.mass = -497 kg", result.problems[0])
    assert result.notes == ["the .tir files were not checked: the vehicle XML that names them has problems"]
    assert "2 problem(s):" in result.summary()
    with pytest.raises(InputFileError, match=r"^2 problems in car .*:\n  - .*vehicle\.xml:11 <mass>.*\n  - .*'cog_zz'"):
        result.raise_if_problems()


def test_cli_exit_status(car_copy, capsys):
    pytest.importorskip("prefect")
    from flows.cli import main

    assert main(["check", str(car_copy)]) == 0
    assert "no problems found" in capsys.readouterr().out
    _edit(car_copy / "car.toml", "n_points = 61", "n_point = 61")
    assert main(["check", str(car_copy)]) == 1
    err = capsys.readouterr().err
    assert "1 problem(s):" in err and "[options.tyre] n_point = 61: unknown option" in err


def test_a_group_a_stage_reads_unmapped_or_absent_is_a_problem(car_copy, registry):
    """The aero stages read ``[groups] aero`` (the aero map): the check says so, as the run would fail."""
    stages, plan = registry
    mapping = car_copy / "mappings" / "vehicle.toml"
    _edit(mapping, 'aero = "aero"', 'aero = "aeromap"')
    problems = check_car(car_copy, stages, plan).problems
    assert [p for p in problems if "[groups] aero = 'aeromap': no such element in vehicle.xml" in p] == [
        next(p for p in problems if "aeromap" in p)
    ]
    _edit(mapping, 'aero = "aeromap"', "")
    problems = [p for p in check_car(car_copy, stages, plan).problems if "[groups]" in p]
    assert len(problems) == 1 and "[groups] has no 'aero'" in problems[0], problems
    assert "aero_training_data, aero_validation, aero_balance read it" in problems[0]
