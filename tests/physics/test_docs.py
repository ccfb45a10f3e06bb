"""The documentation lists what the code defines (so the two cannot drift apart silently)."""

from pathlib import Path

import pytest

from carparam.io.vehicle import PARAMETERS

REPO = Path(__file__).resolve().parents[2]


def test_vehicle_xml_doc_lists_every_parameter():
    text = (REPO / "docs" / "vehicle-xml.md").read_text()
    missing = [name for name in PARAMETERS if f"`{name}`" not in text]
    assert missing == []


def test_reference_mapping_maps_every_parameter_that_the_reference_xml_has():
    import tomllib

    mapping = tomllib.loads((REPO / "data/cars/f3-ref/mappings/vehicle.toml").read_text())["parameters"]
    assert set(mapping) == set(PARAMETERS)


def test_fmu_mapping_doc_tables_are_the_generated_ones():
    """docs/fmu-mapping.md lists every experiment's signals and the accepted units as the code defines them."""
    from carparam.doctables import render
    from carparam.signals import EXPERIMENT_SIGNALS

    text = (REPO / "docs" / "fmu-mapping.md").read_text()
    assert render(text) == text, "run: python -m carparam.doctables docs/fmu-mapping.md"
    for experiment in ("static", "acceleration", "suspension_front", "aero_map", "vehicle_dynamics"):
        assert f"<!-- generated: signals {experiment} -->" in text
    for signals in EXPERIMENT_SIGNALS.values():
        missing = [s.name for s in signals if f"| `{s.name}` |" not in text]
        assert missing == []
    from carparam.units import UNITS

    assert [u for _si, common in UNITS.values() for u in common if f"`{u}`" not in text] == []


def test_architecture_stage_table_is_the_generated_one():
    from carparam.doctables import render
    from carparam.registry import all_stages

    text = (REPO / "docs" / "architecture.md").read_text()
    assert render(text) == text, "run: python -m carparam.doctables docs/architecture.md"
    assert all(f"| `{s.name}`" in text for s in all_stages())


def test_architecture_layout_lists_every_module_with_its_docstring():
    """The layout block is generated: every module and package of src/carparam has its line, and the
    line says what the module's docstring says (a module without one would show an empty line)."""
    text = (REPO / "docs" / "architecture.md").read_text()
    block = text.split("<!-- generated: layout -->\n", 1)[1].split("<!-- end generated -->", 1)[0]
    src = REPO / "src" / "carparam"
    names = {p.name for p in src.glob("*/*.py") if p.name != "__init__.py"}
    names |= {p.name for p in src.glob("*.py") if p.name != "__init__.py"}
    names |= {p.parent.name + "/" for p in src.glob("*/__init__.py")}
    listed = {line.split()[0]: line.split(None, 1)[1:] for line in block.splitlines()[2:-1]}
    assert set(listed) == names
    assert all(summary for summary in listed.values()), [n for n, s in listed.items() if not s]
    assert listed["registry.py"] == [
        "The registry: every stage of carparam, in order, and what car.toml may hold because of them"
    ]


def test_signal_tables_name_what_the_stages_read():
    """carparam.signals agrees with each stage's own list of the signals it reads."""
    from carparam.aero import INPUT_NAMES, OUTPUT_NAMES
    from carparam.signals import signal_names
    from carparam.stages.acceleration import _REQUIRED
    from carparam.stages.static import STATIC_SIGNALS
    from carparam.suspension import SEMANTIC_COLUMNS, SWEEP_INPUTS

    assert signal_names("static") == STATIC_SIGNALS
    assert signal_names("static", required_only=True) == STATIC_SIGNALS  # compute_static_parameters needs all
    assert set(signal_names("acceleration", required_only=True)) == set(_REQUIRED) - {"time"}
    assert "gear" in signal_names("acceleration")
    for axle in ("suspension_front", "suspension_rear"):
        assert set(signal_names(axle, section="inputs")) == set(SWEEP_INPUTS)
        assert set(signal_names(axle)) == set(SEMANTIC_COLUMNS)
        assert signal_names(axle, section="inputs", required_only=True) == ("z_left", "z_right")
    assert signal_names("aero_map", required_only=True) == (*INPUT_NAMES, *OUTPUT_NAMES)
    from carparam.manoeuvres.cases import INPUTS, SIGNALS

    assert set(signal_names("vehicle_dynamics", required_only=True)) == set(SIGNALS)
    assert set(signal_names("vehicle_dynamics", section="inputs", required_only=True)) == set(INPUTS)


def test_a_signal_table_unit_is_a_carparam_si_unit():
    from carparam.signals import EXPERIMENT_SIGNALS
    from carparam.units import si_unit

    for signals in EXPERIMENT_SIGNALS.values():
        for s in signals:
            for unit in s.unit.split(" or "):
                assert si_unit(unit) == unit, (s.name, unit)


@pytest.mark.slow  # builds the static FMU of the worked example (about 8 s)
def test_worked_mapping_of_the_fmu_mapping_doc_fits_the_fmu_and_the_xml(tmp_path):
    """The doc's worked example: every name is in the acceleration FMU, each unit the one the FMU
    declares, and the values are the reference car's (gear list typed here from its vehicle.xml)."""
    import os
    import re
    import shutil

    import pytest

    if shutil.which(os.environ.get("CC", "gcc")) is None:
        pytest.skip("needs gcc (refcar.build)")
    from carparam.carfolder.scaffold import fmu_variables
    from carparam.fmu.description import check_variables
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.fmu.simulate import simulate_fmu
    from carparam.io.sources import make_resolver
    from carparam.io.vehicle import read_vehicle
    from carparam.tyre import read_tir
    from refcar.build import build_car_fmus

    text = (REPO / "docs" / "fmu-mapping.md").read_text()
    found = re.search(r"<!-- worked-example -->\n```toml\n(.*?)```", text, re.S)
    assert found is not None, "docs/fmu-mapping.md: no worked example"
    block = found.group(1)
    (tmp_path / "acceleration.toml").write_text(block)
    mapping = read_experiment_mapping(tmp_path / "acceleration.toml")
    car = tmp_path / "f3-ref"
    shutil.copytree(REPO / "data/cars/f3-ref", car, ignore=shutil.ignore_patterns("fmus", "*.fmu"))
    fmu = build_car_fmus(car, only=["acceleration"])["acceleration"]
    names = mapping.output_variables() + list(mapping.parameters)
    check_variables(fmu, names, mapping_file=mapping.path)
    declared = {v.name: v.unit for v in fmu_variables(fmu)}
    assert {v: p.unit for v, p in mapping.parameters.items() if p.unit and p.unit != declared[v]} == {}
    assert {s.name: s.unit for s in mapping.signals.values() if s.unit != declared[s.variable]} == {}
    vehicle = read_vehicle(car / "vehicle.xml", car / "mappings" / "vehicle.toml")
    tyres = {a: read_tir(car / "tyres" / f"{a}.tir") for a in ("front", "rear")}
    sv = mapping.start_values(make_resolver(vehicle, tyres, {"start_speed_m_s": 35.0}, mapping.path))
    assert [sv[f"gear_ratio[{i}]"] for i in range(1, 7)] == [2.92, 2.17, 1.76, 1.49, 1.30, 1.16]
    assert sv["tyre_FNOMIN"] == tyres["rear"].params["FNOMIN"] and sv["n_gears"] == 6
    assert sv["vehicle_speed_start"] == 35.0 and sv["driveline_efficiency"] == 0.92
    r = simulate_fmu(fmu, start_values=sv, output=["gear_ratio[6]", "vehicle_speed"], stop_time=0.01, step_size=0.001)
    assert r["gear_ratio[6]"][-1] == 1.16 and abs(r["vehicle_speed"][0] - 35.0) < 1e-9


def test_csv_route_car_toml_of_the_doc_loads_and_fits_without_an_fmu(tmp_path):
    """docs/suspension-csv.md's car.toml keys: a car with both axles as CSVs, no FMU, recovers the
    known polynomials of the synthetic CSVs (tests/resources/suspension, made from them)."""
    import re
    import shutil

    from numpy.testing import assert_allclose

    from carparam.io.car import load_car
    from carparam.suspension import DEFAULTS, compute_suspension_parameters, read_suspension_csv

    text = (REPO / "docs" / "suspension-csv.md").read_text()
    found = re.search(r"<!-- csv-route-car-toml -->\n```toml\n(.*?)```", text, re.S)
    assert found is not None, "docs/suspension-csv.md: no car.toml example"
    block = found.group(1)
    res = REPO / "tests" / "resources" / "suspension"
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "mappings").mkdir()
    for src, dst in (
        ("front_sweep.csv", "sweeps/front.csv"),
        ("rear_sweep.csv", "sweeps/rear.csv"),
        ("mapping.toml", "mappings/suspension_front.toml"),
        ("mapping_rear.toml", "mappings/suspension_rear.toml"),
    ):
        shutil.copyfile(res / src, tmp_path / dst)
    (tmp_path / "car.toml").write_text(
        '[car]\nid = "csv-car"\nvehicle_xml = "v.xml"\nvehicle_mapping = "m.toml"\n\n' + block
    )
    car = load_car(tmp_path)
    exps = {a: car.experiment(f"suspension_{a}") for a in ("front", "rear")}
    assert all("fmu" not in e and e["csv"].is_file() for e in exps.values())
    opts = car.stage_options("suspension")
    assert opts == DEFAULTS  # the doc lists every fit option with its default
    tables = {a: read_suspension_csv(exps[a]["csv"], exps[a]["mapping"]) for a in ("front", "rear")}
    result = compute_suspension_parameters(tables["front"], tables["rear"], options=opts)
    # tests/physics/test_suspension_fit.py: the corner damper polynomial the CSVs were made from
    assert_allclose(result.parameters["corner_damper_front"]["value"], [1.0, -2.0, 30.0, 150.0], rtol=1e-7, atol=1e-9)


def test_nomenclature_keys_follow_the_convention():
    import re

    from carparam.nomenclature import key_problems

    text = (REPO / "docs" / "nomenclature.md").read_text()
    section = "\n".join(ln for ln in text.split("## Parameter keys", 1)[1].splitlines() if ln.startswith("| "))
    keys = {
        k.replace("<axle>", "front")
        .replace("<coef>", "Cx")
        .replace("<comparison>", "network_vs_logged")
        .replace("<mean/p99/max>", "p99")
        for k in re.findall(r"`([A-Za-z0-9_<>/]+)`", section)
    }
    keys = {k for k in keys if "_" in k and "<" not in k and not k.startswith(("max_pressure", "settle_"))}
    assert len(keys) >= 50  # the table was parsed (60 distinct keys today)
    assert [p for k in sorted(keys) for p in key_problems(k)] == []


def test_laptime_doc_lists_every_model_key():
    from carparam.model.keys import MODEL_KEYS

    text = (REPO / "docs" / "laptime.md").read_text()
    missing = [f"{r.stage}.{r.key}" for r in MODEL_KEYS if f"| `{r.stage}` | `{r.key}` |" not in text]
    assert missing == []
