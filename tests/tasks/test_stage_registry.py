"""The flow's stage registry against the contract: every stage refuses bad options the same way,
a failed upstream is named, a car missing an experiment skips (or, when requested, refuses) a stage."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from carparam.errors import InputFileError, StageError
from carparam.inputs import CarInputs
from carparam.registry import STAGES, plan_stages
from carparam.stage_options import NoOptions
from tests.tasks.cars import REFERENCE, write_car

#: the stages with options (each declares two bad tables: ``Stage.option_examples``)
WITH_OPTIONS = [s for s in STAGES if s.Options is not NoOptions]
#: a valid table of each stage (the reference car's), to which a test adds one bad entry
BASE = CarInputs.from_folder(REFERENCE, experiments=[]).options


def test_every_stage_with_options_has_bad_option_examples():
    assert [s.name for s in WITH_OPTIONS if s.option_examples is None] == []
    assert [s.name for s in STAGES if s.Options is NoOptions and s.option_examples is not None] == []


@pytest.mark.parametrize("stage", STAGES, ids=lambda s: s.name)
def test_unknown_option_key(stage):
    with pytest.raises(InputFileError, match=rf"car\.toml: \[options\.{stage.name}\] no_such_key = 1: unknown option"):
        stage.Options.from_table(
            {**BASE.get(stage.name, {}), "no_such_key": 1}, stage=stage.name, path=Path("car.toml")
        )


@pytest.mark.parametrize("stage", WITH_OPTIONS, ids=lambda s: s.name)
def test_wrong_option_type(stage):
    key, value = stage.option_examples.wrong_type
    with pytest.raises(InputFileError, match=rf"car\.toml: \[options\.{stage.name}\] {key}(\.\d+)? = ") as exc:
        stage.Options.from_table({**BASE.get(stage.name, {}), key: value}, stage=stage.name, path=Path("car.toml"))
    assert "input should be a valid" in str(exc.value), str(exc.value)


@pytest.mark.parametrize("stage", WITH_OPTIONS, ids=lambda s: s.name)
def test_out_of_range_option(stage):
    key, value, expected = stage.option_examples.out_of_range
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
    assert [s.name for s in to_run] == ["braking", "engine", "traction"]  # the traction curve: the envelope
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
    from tasks.stage_task import run_stage

    car = CarInputs.from_folder(write_car(tmp_path / "car", {}))
    tyre = next(s for s in STAGES if s.name == "tyre")
    with pytest.raises(StageError, match=r"stage tyre cannot run: its upstream stage static failed or did not run"):
        run_stage.fn(stage=tyre, car=car, upstream={}, out_dir=str(tmp_path / "out"))


def test_cache_key_content_not_paths_and_not_fan_out(tmp_path):
    from types import SimpleNamespace

    from tasks.stage_task import stage_cache_key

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
    """A string where a number is expected is one message naming table, key and value."""
    from carparam.errors import InputFileError

    stage = next(s for s in STAGES if s.name == stage_name)
    with pytest.raises(InputFileError, match=message):
        stage.Options.from_table(table, stage=stage_name, path="car.toml")


def _scalar_fields(stage):
    """``(field, quoted value)`` of every number or boolean field of a stage's options (no list, no table)."""
    import typing

    from carparam.stage_options import _leaf_types

    for name, f in stage.Options.model_fields.items():
        leaves = _leaf_types(f.annotation)
        origin = typing.get_origin(f.annotation)
        if origin in (tuple, list, dict) or str in leaves or not leaves & {int, float, bool}:
            continue
        default = f.default if isinstance(f.default, (int, float, bool)) else 1
        yield name, str(default).lower() if isinstance(default, bool) else str(default)


@pytest.mark.parametrize("stage", WITH_OPTIONS, ids=lambda s: s.name)
def test_every_scalar_option_refuses_a_quoted_value(stage):
    fields = list(_scalar_fields(stage))
    assert fields, f"stage {stage.name}: no number or boolean option found"
    for key, quoted in fields:
        table = {**BASE.get(stage.name, {}), key: quoted}
        with pytest.raises(
            InputFileError, match=rf"\[options\.{stage.name}\] {key} = '{re.escape(quoted)}': .*not a str"
        ):
            stage.Options.from_table(table, stage=stage.name, path=Path("car.toml"))
