"""The stage contract without Prefect: result shape, options errors, import-closure code hashes,
the parameter-key convention on stages that run without FMUs."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

import carparam
from carparam.code_key import files_hash, module_closure, stage_closure
from carparam.errors import InputFileError
from carparam.inputs import CarInputs
from carparam.nomenclature import check_keys, key_problems
from carparam.registry import all_stages
from carparam.results import Curve, Fit, ParameterValue, StageResult
from carparam.stage import StageInputs

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "data" / "cars" / "f3-ref"
SRC = Path(carparam.__file__).resolve().parent

#: every stage, by name
BY_NAME = {s.name: s for s in all_stages()}


@pytest.fixture(scope="module")
def car():
    return CarInputs.from_folder(CAR, experiments=[])


# ----------------------------------------------------------------------------- result shape


def test_result_round_trips_through_json_with_curves_sharing_an_axis():
    r = StageResult(
        "s",
        {"a": ParameterValue(1.5, "m", "a length", "hand")},
        curves={
            "torque": Curve("speed", [0.0, 1.0], "rad/s", [10.0, 20.0], "N.m"),
            "gear": Curve("speed", [0.0, 1.0], "rad/s", [1.0, 2.0], "1"),
        },
        fits={
            "mr": Fit(
                "polynomial", [1.0, 2.0], ["1", "z"], {"z": "m"}, {"z": [-0.03, 0.03]}, "1", statistics={"r2": 0.99}
            )
        },
        metrics={"n": 3},
        notes=("a note",),
    )
    table = r.parameter_table()
    assert list(table) == ["a", "speed", "torque", "gear", "mr"]  # one x entry for both curves
    assert table["torque"] == {"kind": "curve", "value": [10.0, 20.0], "unit": "N.m", "x": "speed"}
    assert table["mr"]["basis"] == ["1", "z"] and table["mr"]["range"] == {"z": [-0.03, 0.03]}
    back = StageResult.from_json(r.to_json())
    assert back.parameter_table() == table and back.metrics == {"n": 3} and back.notes == ("a note",)
    assert back.value("speed") == [0.0, 1.0] and back.value("mr") == [1.0, 2.0]
    with pytest.raises(KeyError, match="publishes no 'b'"):
        back.value("b")


def test_result_refuses_a_name_twice_and_mismatched_curves():
    with pytest.raises(ValueError, match="names used twice"):
        StageResult("s", {"a": ParameterValue(1, "1")}, fits={"a": Fit("polynomial", [1.0], ["1"], {}, {}, "1")})
    with pytest.raises(ValueError, match="2 x values but 1 y values"):
        Curve("x", [0.0, 1.0], "m", [1.0], "N")
    with pytest.raises(ValueError, match="x axis speed differs"):
        StageResult(
            "s",
            curves={
                "a": Curve("speed", [0.0, 1.0], "m", [1.0, 2.0], "N"),
                "b": Curve("speed", [0.0, 2.0], "m", [1.0, 2.0], "N"),
            },
        ).parameter_table()


# ----------------------------------------------------------------------------- options


def test_options_error_names_car_toml_table_key_value_and_expectation(car):
    from carparam.stages.braking import STAGE as BRAKING
    from carparam.stages.tyre import STAGE as TYRE

    where = str(car.car_toml)
    with pytest.raises(InputFileError) as exc:
        TYRE.Options.from_table({"n_point": 61, "n_points": "many"}, stage="tyre", path=car.car_toml)
    text = str(exc.value)
    assert text.startswith(where + ": ")
    assert "[options.tyre] n_point = 61: unknown option; expected one of kappa_range" in text
    assert "[options.tyre] n_points = 'many': " in text  # both problems in one message
    with pytest.raises(
        InputFileError,
        match=r"\[options.braking\] brake_bias_front = 1.2: "
        r"input should be less than 1",
    ):
        BRAKING.Options.from_table({"max_pressure_bar": 120.0, "brake_bias_front": 1.2}, stage="braking")
    with pytest.raises(
        InputFileError,
        match=r"\[options.braking\] max_pressure_bar missing; expected a value "
        r"\(maximum brake line pressure \[bar\]",
    ):
        BRAKING.Options.from_table({"brake_bias_front": 0.6}, stage="braking")
    with pytest.raises(InputFileError, match=r"\[options.tyre\]: TyreFitOptions.kappa_range = \(0.3, -0.3\)"):
        TYRE.Options.from_table({"kappa_range": [0.3, -0.3]}, stage="tyre")
    # frozen: an options record cannot be changed after validation
    opts = TYRE.Options.from_table({}, stage="tyre")
    with pytest.raises(Exception, match="frozen"):
        opts.n_points = 3  # type: ignore[misc]  # the frozen model refusing the write is what is tested
    assert TYRE.Options.model_json_schema()["properties"]["n_points"]["minimum"] == 5  # the UI's run form


# ----------------------------------------------------------------------------- import closure


def test_closure_follows_lazy_and_relative_imports_but_not_package_reexports():
    files = {p.relative_to(SRC).as_posix() for p in module_closure("carparam.stages.tyre")}
    assert {"stages/tyre.py", "tyre/plot.py", "tyre/fit.py", "tyre/tir.py"} <= files
    # tyre/__init__.py re-exports the package: a name taken from it counts as its own submodule
    assert "tyre/__init__.py" not in files and "__init__.py" not in files
    assert not any(f.startswith(("aero/", "fmu/")) for f in files)
    assert "runs/diff.py" not in files and "io/workbook.py" not in files and "registry.py" not in files
    # a lazy import inside a function counts: the acceleration stage computes the engine envelope
    assert "engine.py" in {p.name for p in module_closure("carparam.stages.acceleration")}
    # the contract is hashed, what it imports to read the car folder is not followed
    assert {p.name for p in module_closure("carparam.stage")} == {"stage.py"}


def test_stage_closure_of_a_module_of_several_stages_is_per_stage():
    files = {n: {p.relative_to(SRC).as_posix() for p in stage_closure(s)} for n, s in BY_NAME.items()}
    assert "aero/training.py" in files["aero_training"]
    assert "aero/training.py" not in files["aero_validation"] | files["aero_training_data"]
    assert "aero/training_data.py" not in files["aero_training"] | files["aero_validation"]
    # the training reads only the training table: neither the XML reader nor car.toml's is in its key
    assert not {"io/vehicle.py", "io/car.py", "io/tomlfile.py"} & files["aero_training"]
    # braking computes from the XML's brake fields: no FMU runner in its key
    assert not any(f.startswith("fmu/") for f in files["braking"])


@pytest.fixture(scope="module")
def src_copy(tmp_path_factory):
    """A copy of the carparam sources, shared by the tests of this module (each restores what it edits)."""
    root = tmp_path_factory.mktemp("src") / "carparam"
    shutil.copytree(SRC, root, ignore=shutil.ignore_patterns("__pycache__"))
    return root


def _hashes(root):
    return {n: files_hash(stage_closure(s, root=root), root) for n, s in BY_NAME.items()}


def _changed_by(root, edits: dict[str, str]) -> set[str]:
    """The stages whose code key changes when each file of ``edits`` gets its text appended."""
    before = _hashes(root)
    originals = {name: (root / name).read_text() for name in edits}
    try:
        for name, text in edits.items():
            (root / name).write_text(originals[name] + text)
        after = _hashes(root)
    finally:
        for name, text in originals.items():
            (root / name).write_text(text)
    return {n for n in BY_NAME if after[n] != before[n]}


def test_comment_in_aero_training_changes_only_the_training_keys(src_copy):
    # the sensitivity study (its own flow) trains networks too
    assert _changed_by(src_copy, {"aero/training.py": "\n# a comment\n"}) == {"aero_training", "aero_sensitivity"}


def test_editing_the_vehicle_xml_reader_changes_the_stages_that_read_the_xml(src_copy):
    readers = {n for n, s in BY_NAME.items() if s.reads_vehicle}
    assert "aero_training" not in readers and {"braking", "engine", "static", "aero_validation"} <= readers
    # the driven lap's FMU code (reference_lap, and consistency through it) imports carparam.io.car, whose
    # CarConfig.read_vehicle imports the reader: their keys hold it though they read no vehicle value
    via_car = {"reference_lap", "consistency"}
    assert not via_car & readers
    assert _changed_by(src_copy, {"io/vehicle.py": "\nXML_READER_EDITED = True\n"}) == readers | via_car


def test_editing_aero_plots_changes_only_the_stages_that_draw_them(src_copy):
    assert _changed_by(src_copy, {"aero/plots.py": "\nPLOTS_EDITED = True\n"}) == {
        "aero_training",
        "aero_validation",
        "aero_sensitivity",
    }


def test_comment_in_an_unrelated_module_changes_nothing_but_counts_inside_the_closure(src_copy):
    unrelated = (
        "runs/diff.py",
        "io/workbook.py",
        "runs/report.py",
        "registry.py",
        "tyre/__init__.py",
        "aero/__init__.py",
    )
    assert _changed_by(src_copy, dict.fromkeys(unrelated, "\n# a comment\n")) == set()
    assert _changed_by(src_copy, {"stages/static.py": "\n# a comment\n"}) == {"static"}


# ----------------------------------------------------------------------------- key convention


@pytest.mark.parametrize(
    "name,problem",
    [
        ("front_fx_B", "axle/corner 'front' not last; expected e.g. 'fx_B_front'"),
        ("wheel_load_front_n", "unit 'n' in the key"),
        ("front_rolling_radius_m", "unit 'm' in the key"),
        ("fy_rms_error_pct_rear", "unit 'pct' in the key"),
        ("fl_wheel_load", "axle/corner 'fl' not last"),
        ("load-front", "expected letters and digits"),
    ],
)
def test_key_convention_flags(name, problem):
    assert any(problem in p for p in key_problems(name)), key_problems(name)


@pytest.mark.parametrize(
    "name",
    [
        "wheel_load_front",
        "fx_B_front",
        "fx_dD_dFz_rear",
        "torsion_bar_rear",
        "offgrid_Cx_p99_error",
        "spring_rate_front",
        "max_brake_torque",
        "cog_height",
    ],
)
def test_key_convention_accepts(name):
    assert key_problems(name) == []


def test_stages_without_fmus_publish_conventional_keys_with_units(car):
    from carparam.stage import UpstreamResult
    from carparam.stages.braking import STAGE as BRAKING
    from carparam.stages.engine import STAGE as ENGINE
    from carparam.stages.tyre import STAGE as TYRE

    braking = BRAKING.run(StageInputs(car), BRAKING.options(car))
    engine = ENGINE.run(StageInputs(car), ENGINE.options(car))
    static = StageResult(
        "static", {"wheel_load_front": ParameterValue(1424.9, "N"), "wheel_load_rear": ParameterValue(1875.0, "N")}
    )
    tyre = TYRE.run(StageInputs(car, {"static": UpstreamResult(static, {}, Path("."))}), TYRE.options(car))
    tables = {r.stage: r.parameter_table() for r in (braking, engine, tyre)}
    assert check_keys(tables) == []
    assert all(e["unit"] is not None for t in tables.values() for e in t.values())
    # the tyre stage reads the camber from the vehicle XML (-3 deg front, -1.5 deg rear), not from static
    assert tyre.parameters["camber_front"].value == pytest.approx(math.radians(-3.0), rel=1e-15)
    assert tyre.parameters["camber_rear"].value == pytest.approx(math.radians(-1.5), rel=1e-15)
    # 2 BB p A R mu by hand: 2 * 0.6 * 120e5 Pa * 4072e-6 m2 * 0.115 m * 0.45
    assert braking.parameters["max_brake_torque_front"].value == pytest.approx(
        2 * 0.6 * 120e5 * 4072e-6 * 0.115 * 0.45, rel=1e-12
    )


def test_stage_inputs_refuse_a_file_the_stage_does_not_declare():
    from carparam.errors import StageError
    from carparam.registry import by_name
    from carparam.stage_key import stage_car

    car = CarInputs.from_folder(CAR, experiments=["static"])
    braking = by_name("braking")
    inputs = StageInputs(stage_car(braking, car))
    assert inputs.file("vehicle_xml") == car.vehicle_xml.path
    with pytest.raises(StageError, match=r"stage braking reads input 'static_fmu', which it does not declare"):
        inputs.file("static_fmu")
    assert StageInputs(stage_car(by_name("static"), car)).file("static_fmu") == car.record("static_fmu").path
