"""Stage results as mapping sources (``source = "static:total_mass"``): values, DAG, cache key, errors."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from carparam.carfolder.check import check_car
from carparam.errors import InputFileError
from carparam.fmu.mapping import read_experiment_mapping
from carparam.inputs import CarInputs
from carparam.io.sources import make_resolver
from carparam.registry import STAGES, plan_stages
from carparam.results import ParameterValue, StageResult
from tests.tasks.cars import REFERENCE, write_car

BY_NAME = {s.name: s for s in STAGES}
STATIC = StageResult(
    "static",
    {"total_mass": ParameterValue(673.0, "kg"), "yaw_inertia": ParameterValue(900.0, "kg.m2")},
)
ENGINE = StageResult("engine", {"shift_engine_speed": ParameterValue([8000.0, 7800.0, 7600.0], "rpm")})


def _mapping(tmp_path, body: str, name="acc.toml"):
    p = tmp_path / name
    p.write_text(body)
    return read_experiment_mapping(p)


def test_a_stage_result_is_read_in_its_published_unit_and_converted(tmp_path):
    m = _mapping(
        tmp_path,
        "[parameters]\n"
        'mass = { source = "static:total_mass", unit = "g" }\n'
        'up2 = { source = "engine:shift_engine_speed[2]", unit = "rpm" }\n'
        'up2_si = { source = "engine:shift_engine_speed[2]" }\n'
        '"up[1..]" = { source = "engine:shift_engine_speed", unit = "rpm" }\n',
    )
    assert [(p.kind, p.key) for p in m.stage_sources()][:2] == [
        ("static", "total_mass"),
        ("engine", "shift_engine_speed"),
    ]
    sv = m.start_values(make_resolver(stages={"static": STATIC, "engine": ENGINE}))
    assert sv["mass"] == pytest.approx(673e3, rel=1e-15)  # kg -> g
    assert sv["up2"] == pytest.approx(7800.0, rel=1e-14)  # rpm -> rad/s -> rpm
    assert sv["up2_si"] == pytest.approx(7800.0 * 2 * math.pi / 60, rel=1e-14)  # rad/s, by hand
    assert [sv[f"up[{i}]"] for i in (1, 2, 3)] == pytest.approx([8000.0, 7800.0, 7600.0], rel=1e-14)


def test_a_key_the_stage_does_not_publish_names_file_line_and_the_published_keys(tmp_path):
    m = _mapping(tmp_path, '[parameters]\n\nmass = { source = "static:total_mas" }\n')
    with pytest.raises(InputFileError) as exc:
        m.start_values(make_resolver(stages={"static": STATIC}))
    msg = str(exc.value)
    assert msg.startswith(f"{tmp_path / 'acc.toml'}:3: [parameters] mass = static:total_mas: ")
    assert "the static stage publishes no 'total_mas'; closest: total_mass; it publishes total_mass, yaw_inertia" in msg


def test_an_index_out_of_range_of_a_published_list(tmp_path):
    m = _mapping(tmp_path, '[parameters]\nup = { source = "engine:shift_engine_speed[4]" }\n')
    with pytest.raises(InputFileError, match=r"acc\.toml:2: .*index 4 out of range; the list shift_engine_speed has 3"):
        m.start_values(make_resolver(stages={"engine": ENGINE}))


def test_a_stage_result_outside_the_flow_is_a_clear_error(tmp_path):
    m = _mapping(tmp_path, '[parameters]\nmass = { source = "static:total_mass" }\n')
    with pytest.raises(InputFileError, match=r"acc\.toml:2: .*the result of stage static is not available here"):
        m.start_values(make_resolver())


# ----------------------------------------------------------------------------- plan, DAG, problems


def _car(tmp_path, acc_extra: str = "", static_extra: str = "", name="car"):
    """A car with the reference static and acceleration experiments; mapping copies that tests extend."""
    maps = tmp_path / f"{name}-mappings"
    maps.mkdir()
    for exp, extra in (("static", static_extra), ("acceleration", acc_extra)):
        text = (REFERENCE / "mappings" / f"{exp}.toml").read_text()
        (maps / f"{exp}.toml").write_text(text + extra)
    exps = {
        e: {"fmu": REFERENCE / "fmus" / f"{e}.fmu", "mapping": maps / f"{e}.toml"} for e in ("static", "acceleration")
    }
    for e in exps.values():
        if not Path(e["fmu"]).is_file():
            pytest.skip("reference FMUs not built (python -m refcar.build)")
    options = {
        "acceleration": {"start_speed_m_s": 35.0},
        "braking": {"max_pressure_bar": 120.0, "brake_bias_front": 0.6},
    }
    return write_car(tmp_path / name, exps, options)


def test_the_named_stage_becomes_an_upstream_and_runs_first(tmp_path):
    car = CarInputs.from_folder(_car(tmp_path))
    acc = BY_NAME["acceleration"]
    assert acc.upstream == ()  # declared: none; the reference mapping reads static and engine results
    assert acc.upstream_for(car) == ("static", "engine")
    assert [s.name for s in plan_stages(car, requested=["acceleration"])[0]] == ["static", "engine", "acceleration"]


def test_bad_stage_sources_are_all_reported_at_once_with_file_and_line(tmp_path):
    folder = _car(
        tmp_path,
        acc_extra='m_test = { source = "statik:total_mass" }\nx_test = { source = "static:total_mas" }\n'
        'self_test = { source = "acceleration:points_removed_total" }\n',
        static_extra='m_ballast2 = { source = "tyre:fx_B_front" }\n',
    )
    car = CarInputs.from_folder(folder)
    with pytest.raises(InputFileError) as exc:
        plan_stages(car)
    problems = exc.value.problems
    assert len(problems) == 4, problems
    acc_map = str(tmp_path / "car-mappings" / "acceleration.toml")
    n_acc = len((REFERENCE / "mappings" / "acceleration.toml").read_text().splitlines())
    n_static = len((REFERENCE / "mappings" / "static.toml").read_text().splitlines())
    text = "\n".join(problems)
    assert f"{acc_map}:{n_acc + 1}: [parameters] m_test = statik:total_mass: no stage 'statik'; closest: static" in text
    assert (
        f"{acc_map}:{n_acc + 2}: [parameters] x_test = static:total_mas: the static stage publishes no "
        "'total_mas'; closest: total_mass; it publishes total_mass, sprung_mass," in text
    )
    assert (
        f"{acc_map}:{n_acc + 3}: [parameters] self_test = acceleration:points_removed_total: stage acceleration "
        "would read its own result: cycle acceleration -> acceleration" in text
    )
    static_map = str(tmp_path / "car-mappings" / "static.toml")
    assert (
        f"{static_map}:{n_static + 1}: [parameters] m_ballast2 = tyre:fx_B_front: stage static would read the "
        "result of stage tyre, which is downstream of static: cycle static -> tyre -> static" in text
    )
    # carparam check lists the same four, one by one
    check = check_car(folder, STAGES, plan_stages)
    assert sum(p in check.problems for p in problems) == 4, check.problems


def test_a_stage_that_does_not_read_stage_results_refuses_them(tmp_path):
    maps = tmp_path / "m"
    maps.mkdir()
    text = (REFERENCE / "mappings" / "suspension_front.toml").read_text()
    if "[parameters]" in text:
        pytest.skip("the reference sweep mapping has a [parameters] table")
    (maps / "sf.toml").write_text(text + '\n[parameters]\nm = { source = "static:total_mass" }\n')
    exps = {
        "suspension_front": {"fmu": REFERENCE / "fmus" / "suspension_front.fmu", "mapping": maps / "sf.toml"},
        "suspension_rear": {
            "fmu": REFERENCE / "fmus" / "suspension_rear.fmu",
            "mapping": REFERENCE / "mappings" / "suspension_rear.toml",
        },
    }
    if not all(Path(e["fmu"]).is_file() for e in exps.values()):
        pytest.skip("reference FMUs not built (python -m refcar.build)")
    car = CarInputs.from_folder(write_car(tmp_path / "car", exps))
    with pytest.raises(
        InputFileError,
        match=r"sf\.toml:\d+: \[parameters\] m = static:total_mass: the suspension "
        r"stage does not read stage results in its mappings",
    ):
        plan_stages(car)


# ----------------------------------------------------------------------------- cache key


def _record(result: StageResult, key: str) -> dict:
    return {"result": result.to_json(), "key": key}


def test_the_cache_key_holds_the_values_read_not_the_whole_upstream_result(tmp_path):
    from tasks.stage_task import stage_cache_key

    car = CarInputs.from_folder(_car(tmp_path))
    acc = BY_NAME["acceleration"]
    engine = StageResult(
        "engine",
        {
            "gear_ratios": ParameterValue([2.92, 2.17], "1"),
            "engine_inertia": ParameterValue(0.05, "kg.m2"),
            "shift_engine_speed": ParameterValue([8100.0], "rpm"),
        },
    )
    ctx = SimpleNamespace(task=SimpleNamespace(name="acceleration"))

    def key(static: StageResult, static_key: str = "a") -> str:
        up = {"static": _record(static, static_key), "engine": _record(engine, "e")}
        return stage_cache_key(ctx, {"stage": acc, "car": car, "upstream": up, "out_dir": None})

    params = {
        "total_mass": 673.0,
        "wheelbase": 2.88,
        "cog_x": 1.6,
        "cog_height": 0.28,
        "rolling_radius_front": 0.285,
        "rolling_radius_rear": 0.284,
        "yaw_inertia": 900.0,
    }

    def static(**changed) -> StageResult:
        return StageResult("static", {k: ParameterValue(changed.get(k, v), "m") for k, v in params.items()})

    base = key(static())
    assert key(static(), static_key="another content key") == base  # a static rerun, same values: cached
    assert key(static(yaw_inertia=950.0)) == base  # a value the acceleration mapping does not read
    assert key(static(total_mass=680.0)) != base  # static.total_mass changed: acceleration reruns


def test_the_reference_cars_acceleration_mapping_reads_the_workbooks_numbers():
    """Item of issue 17: mass, geometry and gearing of the acceleration FMU come from stage results."""
    m = read_experiment_mapping(REFERENCE / "mappings" / "acceleration.toml")
    sources = {p.array or p.variable: f"{p.kind}:{p.key}" for p in m.stage_sources()}
    assert sources == {
        "mass": "static:total_mass",
        "sprung_mass": "static:sprung_mass",  # the pitch plane's body: a ballast edit moves it with the mass
        "wheelbase": "static:wheelbase",
        "cog_to_front_axle": "static:cog_x",
        "cog_height": "static:cog_height",
        "front_rolling_radius": "static:rolling_radius_front",
        "rear_rolling_radius": "static:rolling_radius_rear",
        "engine_inertia": "engine:engine_inertia",
        "gear_ratio[1..]": "engine:gear_ratios",
        "upshift_rpm[1..]": "engine:shift_engine_speed",
    }


def test_static_publishes_exactly_its_declared_list(tmp_path):
    """The declared list other mappings are checked against is what the static stage returns."""
    from carparam.stage import StageInputs

    folder = _car(tmp_path)
    car = CarInputs.from_folder(folder, experiments=["static"])
    st = BY_NAME["static"]
    result = st.run(StageInputs(car), st.options(car))
    assert set(result.parameters) == set(st.publishes)
    assert result.parameters["total_mass"].value == pytest.approx(673.0, rel=1e-9)  # sum of the XML masses


# ----------------------------------------------------------------------------- built-in FMU values


@pytest.mark.parametrize(
    "name, unit, expected",
    [
        ("mass", "kg", "static.total_mass"),
        ("vehicleMass", "g", "static.total_mass"),
        ("rear_rolling_radius", "m", "static.rolling_radius_rear"),
        ("gear_ratio", "1", "engine.gear_ratios"),
        ("cla_front", "m2", "aero.network"),
        ("drag_area", None, "aero.network"),
        ("mass", "m", None),  # another dimension: not the workbook's mass
        ("gravity", "m/s2", None),
        ("clutch_capacity", "N.m", None),
    ],
)
def test_workbook_match(name, unit, expected):
    from carparam.fmu.builtin_values import workbook_match

    assert workbook_match(name, unit) == expected


def _without_mapped_aero(folder, tmp_path, name="car"):
    """The car's acceleration mapping without its constant aero (the FMU's built-in values then stay)."""
    mapping = tmp_path / f"{name}-mappings" / "acceleration.toml"
    lines = mapping.read_text().splitlines(keepends=True)
    mapping.write_text("".join(x for x in lines if not x.startswith(("cda =", "cla_front =", "cla_rear ="))))
    return folder


def test_builtin_values_the_workbook_publishes_are_warnings_of_check(tmp_path):
    """An acceleration mapping without the aero areas leaves the FMU's own (the workbook's aero is a
    map); a mapping without ``mass`` leaves the FMU's built-in 673 kg, which the workbook publishes as
    static.total_mass."""
    folder = _without_mapped_aero(_car(tmp_path), tmp_path)
    check = check_car(folder, STAGES, plan_stages)
    assert check.ok, check.problems
    # (the FMUs are the reference car's, built for another car id: a stale-FMU warning beside them)
    kept = [w for w in check.warnings["acceleration"] if " keeps " in w]
    words = [w.split(": ", 1)[1].split(" keeps")[0] for w in kept]
    assert words == ["cda", "cla_front", "cla_rear"]
    # every parameter of the static FMU is set
    assert not [w for w in check.warnings.get("static", []) if " keeps " in w]
    mapping = tmp_path / "car-mappings" / "acceleration.toml"
    text = mapping.read_text()
    mapping.write_text(text.replace('mass = { source = "static:total_mass" }\n', ""))
    check = check_car(folder, STAGES, plan_stages)
    mass = [w for w in check.warnings["acceleration"] if ": mass keeps" in w]
    assert len(mass) == 1
    assert "built-in start value 673.0 kg, not set by carparam; the workbook publishes static.total_mass" in mass[0]
    assert 'mass = { source = "static:total_mass" }' in mass[0]
    assert "warning: " + mass[0] in check.summary()


def test_builtin_values_kept_on_purpose_are_acknowledged_in_car_toml(tmp_path):
    """``keep_builtin`` in car.toml: those FMU values are not warned about; a name the FMU lacks is an error."""
    folder = _without_mapped_aero(_car(tmp_path), tmp_path)
    toml = folder / "car.toml"
    text = toml.read_text()
    assert text.count("[experiments.acceleration]\n") == 1
    toml.write_text(
        text.replace(
            "[experiments.acceleration]\n", '[experiments.acceleration]\nkeep_builtin = ["cda", "cla_front"]\n'
        )
    )
    check = check_car(folder, STAGES, plan_stages)
    assert check.ok, check.problems
    kept = [w for w in check.warnings["acceleration"] if " keeps " in w]
    assert [w.split(": ", 1)[1].split(" keeps")[0] for w in kept] == ["cla_rear"]
    toml.write_text(
        text.replace("[experiments.acceleration]\n", '[experiments.acceleration]\nkeep_builtin = ["cdaa"]\n')
    )
    check = check_car(folder, STAGES, plan_stages)
    assert any("[experiments.acceleration] keep_builtin names 'cdaa'; closest: cda" in p for p in check.problems), (
        check.problems
    )
