"""The flow's stage registry against the contract: every stage refuses bad options the same way,
a failed upstream is named, a car missing an experiment skips (or, when requested, refuses) a stage."""

from __future__ import annotations

from pathlib import Path

import pytest

from carparam.errors import InputFileError, StageError
from carparam.inputs import CarInputs
from flows.full_car import STAGES, plan_stages
from tasks.stage_task import run_stage, stage_cache_key
from tests.tasks.cars import REFERENCE, write_car

#: per stage: a key with a value of the wrong type, and a key with an out-of-range value (+ expected text)
WRONG_TYPE = {
    "static": ("settle_tolerance_m_per_s", "small"),
    "braking": ("max_pressure_bar", [120]),
    "tyre": ("n_points", "many"),
    "acceleration": ("clutch_threshold", "high"),
    "suspension": ("corner_degree", "three"),
    "aero_training_data": ("chunk_size", 1.5),
    "aero_training": ("hidden_layers", "wide"),
    "aero_validation": ("n_offgrid_points", [1]),
    "reference_manoeuvres": ("braking_pressure_steps", "many"),
    "consistency": ("air_density_kg_m3", "dense"),
    "reference_lap": ("preview_time_s", "long"),
}
OUT_OF_RANGE = {
    "static": ("settle_tolerance_m_per_s", -1.0, "greater than 0"),
    "braking": ("brake_bias_front", 1.5, "less than 1"),
    "tyre": ("n_points", 3, "greater than or equal to 5"),
    "acceleration": ("start_speed_m_s", 0.0, "greater than 0"),
    "suspension": ("heave_degree", 0, "greater than or equal to 1"),
    "aero_training_data": ("chunk_size", 0, "greater than or equal to 1"),
    "aero_training": ("max_iterations", 0, "greater than or equal to 1"),
    "aero_validation": ("n_offgrid_points", 0, "greater than or equal to 1"),
    "reference_manoeuvres": ("lock_slip_ratio", 0.0, "greater than 0"),
    "consistency": ("air_density_kg_m3", 0.0, "greater than 0"),
    "reference_lap": ("speed_factor_min", 1.0, "less than 1"),
}
#: stages without options: every key is refused
NO_OPTIONS = {"engine"}
#: options a stage needs besides the one under test
BASE = {
    "braking": {"max_pressure_bar": 120.0, "brake_bias_front": 0.6},
    "reference_manoeuvres": CarInputs.from_folder(REFERENCE, experiments=[]).options["reference_manoeuvres"],
}


def test_every_registry_stage_has_bad_option_examples():
    names = {s.name for s in STAGES}
    assert names == set(WRONG_TYPE) | NO_OPTIONS == set(OUT_OF_RANGE) | NO_OPTIONS


@pytest.mark.parametrize("stage", STAGES, ids=lambda s: s.name)
def test_unknown_option_key(stage):
    with pytest.raises(InputFileError, match=rf"car\.toml: \[options\.{stage.name}\] no_such_key = 1: unknown option"):
        stage.Options.from_table(
            {**BASE.get(stage.name, {}), "no_such_key": 1}, stage=stage.name, path=Path("car.toml")
        )


@pytest.mark.parametrize("stage", [s for s in STAGES if s.name not in NO_OPTIONS], ids=lambda s: s.name)
def test_wrong_option_type(stage):
    key, value = WRONG_TYPE[stage.name]
    with pytest.raises(InputFileError, match=rf"car\.toml: \[options\.{stage.name}\] {key}(\.\d+)? = ") as exc:
        stage.Options.from_table({**BASE.get(stage.name, {}), key: value}, stage=stage.name, path=Path("car.toml"))
    assert "input should be a valid" in str(exc.value), str(exc.value)


@pytest.mark.parametrize("stage", [s for s in STAGES if s.name not in NO_OPTIONS], ids=lambda s: s.name)
def test_out_of_range_option(stage):
    key, value, expected = OUT_OF_RANGE[stage.name]
    with pytest.raises(
        InputFileError,
        match=rf"car\.toml: \[options\.{stage.name}\] {key} = {value!r}: "
        rf"input should be {expected}",
    ):
        stage.Options.from_table({**BASE.get(stage.name, {}), key: value}, stage=stage.name, path=Path("car.toml"))


def test_reference_car_options_are_valid_for_every_stage():
    car = CarInputs.from_folder(REFERENCE, experiments=[])
    for s in STAGES:
        s.options(car)


def test_missing_experiment_skips_or_refuses_a_requested_stage(tmp_path):
    car = CarInputs.from_folder(write_car(tmp_path / "car", {}, {"braking": BASE["braking"]}))
    to_run, skipped = plan_stages(car)
    assert [s.name for s in to_run] == ["braking", "engine"]
    assert "no [experiments.static] in car.toml" in skipped["static"]
    assert skipped["tyre"] == "its upstream stage static is skipped"
    assert "[experiments.aero_map]" in skipped["aero_validation"]
    with pytest.raises(
        InputFileError,
        match=r"car\.toml: stage acceleration requested but the car has no "
        r"\[experiments\.acceleration\]",
    ):
        plan_stages(car, requested=["acceleration"])
    with pytest.raises(InputFileError, match=r"unknown stage\(s\) brakes"):
        plan_stages(car, requested=["brakes"])
    assert [s.name for s in plan_stages(car, requested=["engine"])[0]] == ["engine"]


def test_failed_upstream_is_named_with_the_stage(tmp_path):
    car = CarInputs.from_folder(write_car(tmp_path / "car", {}))
    tyre = next(s for s in STAGES if s.name == "tyre")
    with pytest.raises(StageError, match=r"stage tyre cannot run: its upstream stage static failed or did not run"):
        run_stage.fn(stage=tyre, car=car, upstream={}, out_dir=str(tmp_path / "out"))


def test_cache_key_content_not_paths_and_not_fan_out(tmp_path):
    from types import SimpleNamespace

    braking = next(s for s in STAGES if s.name == "braking")
    a = CarInputs.from_folder(write_car(tmp_path / "a", {}, {"braking": BASE["braking"]}))
    b = CarInputs.from_folder(write_car(tmp_path / "b", {}, {"braking": BASE["braking"]}))
    c = CarInputs.from_folder(write_car(tmp_path / "c", {}, {"braking": {**BASE["braking"], "brake_bias_front": 0.5}}))
    ctx = SimpleNamespace(task=SimpleNamespace(name="braking"))

    def key(car, **kw):
        return stage_cache_key(ctx, {"stage": braking, "car": car, "upstream": {}, "out_dir": "/x", **kw})

    assert key(a) == key(b) == key(a, n_jobs=8, dask_address="tcp://h:1", out_dir="/elsewhere")
    assert key(c) != key(a)


@pytest.mark.parametrize(
    "stage_name, table, message",
    [
        ("tyre", {"n_points": "61"}, r"\[options\.tyre\] n_points = '61': input should be a valid integer"),
        (
            "braking",
            {"max_pressure_bar": 120.0, "brake_bias_front": "sixty"},
            r"\[options\.braking\] brake_bias_front = 'sixty': input should be a valid number",
        ),
    ],
)
def test_quoted_number_option_is_one_message(stage_name, table, message):
    """Issue 14: a string where a number is expected is one message naming table, key and value."""
    from carparam.errors import InputFileError
    from flows.full_car import STAGES

    stage = next(s for s in STAGES if s.name == stage_name)
    with pytest.raises(InputFileError, match=message):
        stage.Options.from_table(table, stage=stage_name, path="car.toml")
