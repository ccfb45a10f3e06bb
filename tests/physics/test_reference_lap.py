"""The reference_lap stage: when it runs, when it is skipped (and says why), and a track it cannot read."""

from __future__ import annotations

import re

import pytest

from carparam.errors import InputFileError
from carparam.inputs import CarInputs
from carparam.reference_lap import STAGE, track_path


def _edit(car_dir, fn):
    p = car_dir / "car.toml"
    p.write_text(fn(p.read_text()))
    return CarInputs.from_folder(car_dir)


def _with_track(text: str, track: str) -> str:
    text = re.sub(r"(\[car\]\n(?:.*\n)*?vehicle_mapping = .*\n)", r'\1allowed_roots = ["tracks"]\n', text, count=1)
    if "[options.reference_lap]\n" in text:
        return text.replace("[options.reference_lap]\n", f'[options.reference_lap]\ntrack = "{track}"\n')
    return text + f'\n[options.reference_lap]\ntrack = "{track}"\n'


def test_skipped_without_a_track_and_said_so(car_copy):
    from flows.full_car import plan_stages

    car = CarInputs.from_folder(car_copy)
    reason = STAGE.skip_reason(car)
    assert reason is not None and "names no track ([options.reference_lap] track in car.toml)" in reason
    _, skipped = plan_stages(car)
    assert skipped["reference_lap"] == reason
    assert "consistency" not in skipped  # the consistency stage runs without the lap


def test_skipped_without_the_vehicle_dynamics_experiment(car_copy, repo_root):
    from flows.full_car import plan_stages

    (car_copy / "tracks").mkdir(exist_ok=True)
    (car_copy / "tracks" / "park.csv").write_bytes((repo_root / "data" / "tracks" / "carparam_park.csv").read_bytes())

    def drop(text):
        text = re.sub(r"\[experiments\.vehicle_dynamics\]\n(?:[^\[].*\n|\n)*", "", text)
        return _with_track(text, "tracks/park.csv")

    car = _edit(car_copy, drop)
    reason = STAGE.skip_reason(car)
    assert reason is not None and "the car has no [experiments.vehicle_dynamics] in car.toml" in reason
    _, skipped = plan_stages(car)
    assert "reference_lap" in skipped


def test_runs_where_the_car_names_a_track(car_copy, repo_root):
    from flows.full_car import plan_stages

    (car_copy / "tracks").mkdir(exist_ok=True)
    (car_copy / "tracks" / "park.csv").write_bytes((repo_root / "data" / "tracks" / "carparam_park.csv").read_bytes())
    car = _edit(car_copy, lambda t: _with_track(t, "tracks/park.csv"))
    assert STAGE.skip_reason(car) is None
    run, _ = plan_stages(car)
    names = [s.name for s in run]
    assert names.index("reference_manoeuvres") < names.index("reference_lap") < names.index("consistency")
    assert track_path(car) == (car_copy / "tracks" / "park.csv").resolve()


def test_track_that_is_not_there(car_copy):
    (car_copy / "tracks").mkdir(exist_ok=True)
    car = _edit(car_copy, lambda t: _with_track(t, "tracks/nowhere.csv"))
    with pytest.raises(
        InputFileError, match=r"car\.toml: \[options\.reference_lap\] track = 'tracks/nowhere\.csv': no such file"
    ):
        track_path(car)
