"""The reference_lap stage: when it runs, when it is skipped (and says why), and a track it cannot read."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from carparam.errors import InputFileError
from carparam.inputs import CarInputs
from carparam.stages.reference_lap import STAGE, track_path


def _edit(car_dir, old, new):
    p = car_dir / "car.toml"
    text = p.read_text()
    assert old in text, f"{old!r} not in {p}"
    p.write_text(text.replace(old, new, 1))
    return CarInputs.from_folder(car_dir)


#: the line of the reference car's car.toml that names its copy of the shipped circuit
NAMED = 'track = "tracks/carparam_park.csv"'
COMMENTED = '# track = "tracks/carparam_park.csv"'


def test_skipped_without_a_track_and_said_so(car_copy):
    from flows.full_car import plan_stages

    car = _edit(car_copy, NAMED, COMMENTED)
    reason = STAGE.skip_reason(car)
    assert reason is not None and "names no track ([options.reference_lap] track in car.toml)" in reason
    _, skipped = plan_stages(car)
    assert skipped["reference_lap"] == reason
    assert "consistency" not in skipped  # the consistency stage runs without the lap


def test_runs_where_the_car_names_a_track(car_copy):
    from flows.full_car import plan_stages

    car = CarInputs.from_folder(car_copy)
    assert STAGE.skip_reason(car) is None
    run, _ = plan_stages(car)
    names = [s.name for s in run]
    assert names.index("reference_manoeuvres") < names.index("reference_lap") < names.index("consistency")
    assert track_path(car) == (car_copy / "tracks" / "carparam_park.csv").resolve()


def test_skipped_without_the_vehicle_dynamics_experiment(car_copy):
    from flows.full_car import plan_stages

    p = car_copy / "car.toml"
    p.write_text(re.sub(r"\[experiments\.vehicle_dynamics\]\n(?:[^\[].*\n|\n)*", "", p.read_text()))
    car = CarInputs.from_folder(car_copy)
    reason = STAGE.skip_reason(car)
    assert reason is not None and "the car has no [experiments.vehicle_dynamics] in car.toml" in reason
    _, skipped = plan_stages(car)
    assert "reference_lap" in skipped


def test_track_that_is_not_there(car_copy):
    car = _edit(car_copy, NAMED, 'track = "tracks/nowhere.csv"')
    with pytest.raises(
        InputFileError, match=r"car\.toml: \[options\.reference_lap\] track = 'tracks/nowhere\.csv': no such file"
    ):
        track_path(car)


def test_a_lap_the_full_vehicle_cannot_drive_is_the_checks_result(tmp_path):
    """The driven lap's failure is published (a check reports), and the consistency stage says the lap
    was not compared instead of stopping."""
    from types import SimpleNamespace

    from carparam.comparison.lap import LAP_STAGE, add_lap_consistency
    from carparam.laptime.driven_lap import CannotFollowTrack
    from carparam.results import ParameterValue, StageResult
    from carparam.stage import UpstreamResult
    from carparam.stages.reference_lap import _publish_failure

    why = "park: at s = 2650.0 m along the lap the vehicle cannot follow the track at any speed tried"
    lap = _publish_failure(
        SimpleNamespace(name="park", length_m=5301.0), SimpleNamespace(lap_time_s=95.6), CannotFollowTrack(why)
    )
    table = lap.parameter_table()
    assert table["reference_lap_time"]["value"] is None and table["model_lap_time"]["value"] == 95.6
    assert lap.metrics["check_failed"] == f"the full vehicle did not drive the lap: {why}"
    manoeuvres = StageResult("consistency", {"max_rel_error_braking": ParameterValue(0.01, "1")})
    up = UpstreamResult(StageResult.from_json(lap.to_json()), {}, tmp_path)
    out = add_lap_consistency(manoeuvres, SimpleNamespace(upstream={LAP_STAGE: up}))
    entry = out.parameter_table()["lap_time_rel_error"]
    assert entry["value"] is None and "2650.0 m" in entry["description"]
    assert out.parameter_table()["max_rel_error_braking"]["value"] == 0.01  # the manoeuvres' metrics stay


def test_track_none_turns_the_driven_lap_off_for_the_run(car_copy):
    """``--track none`` (:func:`without_track`): a car naming a track runs without its driven lap."""
    from carparam.stages.reference_lap import without_track
    from flows.full_car import plan_stages

    car = _edit(car_copy, NAMED, NAMED + "\nlaps = 2")
    assert STAGE.skip_reason(car) is None
    off = without_track(car)
    reason = STAGE.skip_reason(off)
    assert reason is not None and "names no track" in reason
    _, skipped = plan_stages(off)
    assert skipped["reference_lap"] == reason and "consistency" not in skipped
    assert off.stage_options("reference_lap") == {"laps": 2}  # the car's other driver options stay
    assert STAGE.skip_reason(car) is None  # the car itself is unchanged


def test_a_track_given_for_the_run_turns_the_driven_lap_on(car_copy, tmp_path):
    """``--track FILE`` (:func:`with_track`): a car naming no track drives one from outside its folder."""
    import shutil

    from carparam.stages.reference_lap import with_track
    from flows.full_car import plan_stages

    car = _edit(car_copy, NAMED, COMMENTED)
    elsewhere = tmp_path / "circuits"
    elsewhere.mkdir()
    given = Path(shutil.copy(car_copy / "tracks" / "carparam_park.csv", elsewhere / "my_circuit.csv"))
    driven = with_track(car, given)
    assert STAGE.skip_reason(driven) is None
    assert track_path(driven) == elsewhere / "my_circuit.csv"
    run, skipped = plan_stages(driven)
    assert "reference_lap" in [s.name for s in run] and "reference_lap" not in skipped
    # the track's content is in the stage's key, and the car's other driver options stay
    import hashlib

    assert STAGE.key_values(driven)["track_sha256"] == hashlib.sha256(given.read_bytes()).hexdigest()
    assert STAGE.key_values(car)["track_sha256"] is None
    with_laps = _edit(car_copy, COMMENTED, "laps = 2")
    assert STAGE.options(with_track(with_laps, given)).laps == 2
    # the car folder's own roots still bound what car.toml names
    outside = _edit(car_copy, "laps = 2", f"track = {str(given)!r}")
    with pytest.raises(InputFileError, match=r"outside the car folder and its allowed roots"):
        track_path(outside)


def test_a_track_given_for_the_run_that_is_not_there_or_not_a_track(car_copy, tmp_path):
    from carparam.stages.reference_lap import with_track

    car = CarInputs.from_folder(car_copy)
    with pytest.raises(
        InputFileError, match=r"nowhere\.csv: --track '.*nowhere\.csv': no such file .*expected a track CSV"
    ):
        with_track(car, tmp_path / "nowhere.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("x_m,y_m\n0,0\n1,0\n")
    with pytest.raises(InputFileError, match=r"bad\.csv"):
        with_track(car, bad)


def test_the_command_refuses_a_bad_track_before_the_run_starts(tmp_path, capsys):
    from flows.full_car import main

    assert main(["--car", "data/cars/f3-ref", "--out", str(tmp_path / "out"), "--track", str(tmp_path / "no.csv")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("carparam: error: ") and "--track" in err[0] and "no such file" in err[0]
    assert not (tmp_path / "out").exists()


def test_a_track_file_is_parsed_once_per_content(tmp_path):
    from numpy.testing import assert_array_equal

    from carparam.laptime.track import read_track
    from carparam.stages.reference_lap import _read_track_once

    src = Path(__file__).resolve().parents[2] / "data" / "tracks" / "carparam_park.csv"
    p = tmp_path / "park.csv"
    p.write_text(src.read_text())
    first = _read_track_once(p)
    assert _read_track_once(p) is first  # the same content: the parse of the first call
    assert_array_equal(first.kappa_1pm, read_track(p).kappa_1pm)  # and what a fresh parse gives
    with pytest.raises(ValueError, match="read-only"):
        first.kappa_1pm[0] = 1.0  # no run can change what the next one gets
    lines = src.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:-1]))  # the same file, one point less: parsed again
    second = _read_track_once(p)
    assert second is not first and second.length_m != first.length_m
