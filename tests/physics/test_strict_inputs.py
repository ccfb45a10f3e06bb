"""Strict structure of car.toml, mapping files, vehicle XML and CSV tables; paths that stay home.

Each bad input is a copy of the reference car (or of one of its files) with one defect, and must give
one :class:`InputFileError` naming the file, the field or line, the value seen and what was expected.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from carparam.errors import InputFileError, VehicleParameterError
from carparam.fmu.mapping import read_experiment_mapping
from carparam.io.car import EXPERIMENTS, ExperimentSpec, known_experiments, load_car, register_experiment
from carparam.io.vehicle import PARAMETERS, read_vehicle, read_vehicle_mapping
from carparam.io.xmlsafe import clear_xml_cache, parse_xml
from carparam.tyre import read_tir

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "data" / "cars" / "f3-ref"
HYBRID = REPO / "data" / "cars" / "f3-ref-hybrid"
XML = CAR / "vehicle.xml"
MAPPING = CAR / "mappings" / "vehicle.toml"
LAP = CAR / "logged_lap.csv"
SUSP = REPO / "tests" / "resources" / "suspension"

SECRET = "root:x:0:0:SECRET-CONTENT:/root:/bin/bash"


def _car_copy(tmp_path: Path, name: str = "f3-ref") -> Path:
    """A copy of the reference car's input files (no FMUs: load_car does not open them)."""
    dst = tmp_path / name
    shutil.copytree(CAR, dst, ignore=shutil.ignore_patterns("fmus", "*.fmu"))
    return dst


def _edit(path: Path, old: str, new: str) -> Path:
    text = path.read_text()
    assert text.count(old) >= 1, f"{old!r} not in {path.name}"
    path.write_text(text.replace(old, new, 1))
    return path


# --------------------------------------------------------------------------- car.toml structure


def test_reference_cars_load():
    ref = load_car(CAR)
    assert ref.id == "f3-ref" and ref.allowed_roots == (CAR.resolve(),)
    assert set(ref.experiments) == {
        "static",
        "acceleration",
        "aero_map",
        "suspension_front",
        "suspension_rear",
        "vehicle_dynamics",
    }
    hyb = load_car(HYBRID)
    assert hyb.allowed_roots == (HYBRID.resolve(), CAR.resolve())
    assert hyb.vehicle_xml == XML.resolve()


@pytest.mark.parametrize(
    "old, new, pattern",
    [
        (
            "[experiments.suspension_rear]",
            "[experiments.suspension_raer]",
            r"\[experiments\.suspension_raer\]: no stage runs an experiment named 'suspension_raer'; "
            r"closest: suspension_rear, suspension_front; expected one of acceleration, aero_map, static, ",
        ),
        (
            "[options.tyre]",
            "[options.tyres]",
            r"\[options\.tyres\]: no stage reads options named 'tyres'; closest: tyre",
        ),
        (
            "[options.braking]",
            '[vehicle_override]\n"chassis.mass" = 500.0\n\n[options.braking]',
            r"unknown table \[vehicle_override\]; closest: vehicle_overrides",
        ),
        ('name = "Reference', 'nmae = "Reference', r"\[car\] unknown key 'nmae'; closest: name"),
        (
            'mapping = "mappings/static.toml"',
            'maping = "mappings/static.toml"',
            r"\[experiments\.static\] unknown key 'maping'; closest: mapping",
        ),
        (
            'fmu = "fmus/static.fmu"          #',
            'fmu = "fmus/static.fmu"\ncsv = "x.csv" #',
            r"\[experiments\.static\] unknown key 'csv'",
        ),
        ('id = "f3-ref"', 'id = "../../x"', r"\[car\] id = '\.\./\.\./x'; expected lower-case letters"),
        ('id = "f3-ref"', 'id = "F3 Ref"', r"\[car\] id = 'F3 Ref'; expected"),
        ('id = "f3-ref"', "id = 3", r"\[car\] id missing; expected a string"),
        (
            'fmu = "fmus/static.fmu"',
            'fmu = "' + "../" * 24 + 'etc/passwd"',
            r"\[experiments\.static\] fmu = '(\.\./)+etc/passwd' resolves to /etc/passwd, outside the car "
            r"folder and its allowed roots",
        ),
        (
            'vehicle_xml = "vehicle.xml"',
            'vehicle_xml = "/etc/hostname"',
            r"\[car\] vehicle_xml = '/etc/hostname' "
            r"resolves to /etc/hostname, outside",
        ),
    ],
)
def test_car_toml_defects(tmp_path, old, new, pattern):
    car = _car_copy(tmp_path)
    _edit(car / "car.toml", old, new)
    with pytest.raises(InputFileError, match=pattern) as info:
        load_car(car)
    assert info.value.path == str(car / "car.toml")


def test_hybrid_needs_its_allowed_root(tmp_path):
    _car_copy(tmp_path, "f3-ref")
    hyb = tmp_path / "f3-ref-hybrid"
    hyb.mkdir()
    text = (HYBRID / "car.toml").read_text()
    (hyb / "car.toml").write_text(text)
    assert load_car(hyb).vehicle_xml == (tmp_path / "f3-ref" / "vehicle.xml").resolve()
    (hyb / "car.toml").write_text(re.sub(r"allowed_roots = .*\n", "", text))
    with pytest.raises(
        InputFileError,
        match=r"\] (fmu|mapping|vehicle_xml) = '\.\./f3-ref/.*' resolves to .*"
        r"outside the car folder and its allowed roots",
    ):
        load_car(hyb)
    (hyb / "car.toml").write_text(text.replace('allowed_roots = ["../f3-ref"]', 'allowed_roots = ["../nowhere"]'))
    with pytest.raises(InputFileError, match=r"allowed_roots entry '\.\./nowhere' resolves to .*, not a folder"):
        load_car(hyb)


def test_symlink_out_of_the_car_folder_is_refused(tmp_path):
    car = _car_copy(tmp_path)
    outside = tmp_path / "elsewhere.xml"
    outside.write_text(XML.read_text())
    (car / "linked.xml").symlink_to(outside)
    _edit(car / "car.toml", 'vehicle_xml = "vehicle.xml"', 'vehicle_xml = "linked.xml"')
    with pytest.raises(InputFileError, match=r"vehicle_xml = 'linked\.xml' resolves to .*elsewhere\.xml, outside"):
        load_car(car)


def test_symlink_loop_is_one_message(tmp_path):
    car = _car_copy(tmp_path)
    (car / "a.xml").symlink_to(car / "b.xml")
    (car / "b.xml").symlink_to(car / "a.xml")
    _edit(car / "car.toml", 'vehicle_xml = "vehicle.xml"', 'vehicle_xml = "a.xml"')
    with pytest.raises(InputFileError, match=r"vehicle_xml = 'a\.xml' cannot be resolved .*symlink loop"):
        load_car(car)


def test_experiment_list_is_extensible(tmp_path):
    car = _car_copy(tmp_path)
    with open(car / "car.toml", "a") as f:
        f.write('\n[experiments.brake_cooling]\nfmu = "fmus/brake.fmu"\nmapping = "mappings/static.toml"\n')
    with pytest.raises(InputFileError, match="no stage runs an experiment named 'brake_cooling'"):
        load_car(car)
    register_experiment(ExperimentSpec("brake_cooling"))
    try:
        assert load_car(car).experiments["brake_cooling"]["fmu"] == car / "fmus" / "brake.fmu"
    finally:
        del EXPERIMENTS["brake_cooling"]
    assert "brake_cooling" not in known_experiments()


def test_car_toml_knows_every_experiment_and_options_table_of_the_registry(tmp_path):
    from carparam.registry import all_stages

    car = _car_copy(tmp_path)
    with open(car / "car.toml", "a") as f:
        f.write(
            "".join(
                f"\n[options.{s.name}]\n"
                for s in all_stages()
                if f"[options.{s.name}]" not in (car / "car.toml").read_text()
            )
        )
    loaded = load_car(car)
    assert {s.name for s in all_stages()} <= set(loaded.options)
    assert {e for s in all_stages() for e in s.experiments} == set(known_experiments())
    assert known_experiments()["suspension_front"].one_of == ("fmu", "csv")


# --------------------------------------------------------------------------- paths named in the XML


def test_tyre_path_outside_the_car_is_refused_without_echo(tmp_path):
    car = _car_copy(tmp_path)
    _edit(car / "vehicle.xml", 'file="tyres/front.tir"', 'file="../../../../../../../../etc/passwd"')
    vehicle = load_car(car).read_vehicle()
    with pytest.raises(VehicleParameterError, match=r"resolves to /etc/passwd, outside the car folder") as info:
        vehicle.resolve_path(vehicle["front.tyre_file"])
    assert "root:" not in str(info.value)


def test_a_text_file_of_another_kind_is_not_echoed(tmp_path):
    path = tmp_path / "front.tir"
    path.write_text(SECRET + "\ndaemon:x:1:1::/usr/sbin:/usr/sbin/nologin\n")
    with pytest.raises(InputFileError, match=r"front\.tir does not look like a \.tir file \(line 1") as info:
        read_tir(path)
    assert "SECRET" not in str(info.value) and "bash" not in str(info.value)
    path.write_text("PASSWORD = hunter2\n")
    with pytest.raises(InputFileError, match="does not look like a .tir file") as info:
        read_tir(path)
    assert "hunter2" not in str(info.value)


# --------------------------------------------------------------------------- mapping files


@pytest.mark.parametrize(
    "text, pattern",
    [
        ('[signal]\nposition = "pos"\n', r"unknown table \[signal\]; closest: signals"),
        (
            '[signals]\nposition = { varible = "pos" }\n',
            r"\[signals\] position: unknown key 'varible'; closest: variable",
        ),
        ("[experiment]\nstop_tme = 2.0\n", r"\[experiment\] unknown key 'stop_tme'; closest: stop_time"),
        ('[experiment]\nstop_time = "2"\n', r"\[experiment\] stop_time = '2'; expected a number"),
        (
            '[parameters]\nm = { source = "vehicle:chassis.mass", units = "kg" }\n',
            r"\[parameters\] m: unknown key 'units'; closest: unit",
        ),
    ],
)
def test_experiment_mapping_unknown_keys(tmp_path, text, pattern):
    path = tmp_path / "map.toml"
    path.write_text(text)
    with pytest.raises(InputFileError, match=pattern) as info:
        read_experiment_mapping(path)
    assert info.value.path == str(path)


def test_reference_mappings_pass():
    for name in ("static", "acceleration", "aero_map", "suspension_front", "suspension_rear"):
        read_experiment_mapping(CAR / "mappings" / f"{name}.toml")


def test_vehicle_mapping_unknown_keys(tmp_path):
    path = tmp_path / "vehicle.toml"
    path.write_text(
        "[group]\naero = 'aero'\n"
        + MAPPING.read_text()
        .replace(
            '"chassis.mass" = { path = "chassis/mass", unit = "kg" }',
            '"chassis.mass" = { path = "chassis/mass", units = "kg" }',
        )
        .replace('"chassis.cog_x"', '"chassis.cogx"')
    )
    with pytest.raises(VehicleParameterError) as info:
        read_vehicle_mapping(path)
    probs = info.value.problems
    assert "unknown table or key 'group'; closest: groups" in probs[0]
    assert "[parameters] chassis.mass: unknown key 'units'; closest: unit" in probs[1]
    assert "[parameters] 'chassis.cogx' is not a carparam parameter; closest: chassis.cog_x" in probs[2]


# --------------------------------------------------------------------------- vehicle XML


def _xml_copy(tmp_path: Path, old: str, new: str) -> Path:
    path = tmp_path / "vehicle.xml"
    path.write_text(XML.read_text())
    (tmp_path / "tyres").mkdir(exist_ok=True)
    return _edit(path, old, new)


def _line(path: Path, text: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if text in line)


def test_reference_xml_has_no_defaults():
    v = read_vehicle(XML, MAPPING)
    assert v.defaulted == ()


def test_blank_optional_element_is_an_error(tmp_path):
    path = _xml_copy(tmp_path, '<ballast>\n    <mass unit="kg">10.0</mass>', '<ballast>\n    <mass unit="kg"> </mass>')
    line = _line(path, '<mass unit="kg"> </mass>')
    with pytest.raises(
        VehicleParameterError,
        match=rf"vehicle\.xml:{line} <mass>: ballast\.mass is present but "
        r"empty; expected ballast mass \[kg\] \(or leave the element "
        r"out for the default 0\.0\)",
    ) as info:
        read_vehicle(path, MAPPING)
    assert len(info.value.problems) == 1


def test_blank_optional_attribute_is_an_error(tmp_path):
    path = _xml_copy(
        tmp_path,
        '<heave_spring rate_unit="N/mm" rate="200" motion_ratio="1.0"/>',
        '<heave_spring rate_unit="N/mm" rate="200" motion_ratio=""/>',
    )
    with pytest.raises(
        VehicleParameterError,
        match=r"<heave_spring> @motion_ratio: front\.heave_motion_ratio is "
        r"present but empty",
    ):
        read_vehicle(path, MAPPING)


def test_misspelt_element_is_an_error_with_the_closest_name(tmp_path):
    path = _xml_copy(tmp_path, '<heave_spring rate_unit="N/mm" rate="200"', '<heave_sprng rate_unit="N/mm" rate="200"')
    line = _line(path, "<heave_sprng")
    with pytest.raises(
        VehicleParameterError,
        match=rf"vehicle\.xml:{line} <heave_sprng>: element not known to the "
        r"mapping vehicle\.toml .*; closest: heave_spring",
    ):
        read_vehicle(path, MAPPING)


def test_duplicated_parameter_element_is_an_error(tmp_path):
    path = _xml_copy(
        tmp_path, '<mass unit="kg">497.0</mass>', '<mass unit="kg">497.0</mass>\n    <mass unit="kg">450.0</mass>'
    )
    first, second = _line(path, ">497.0<"), _line(path, ">450.0<")
    with pytest.raises(
        VehicleParameterError,
        match=rf"vehicle\.xml:{second} <mass>: chassis\.mass \(path "
        rf"'chassis/mass'\) is given 2 times, at lines {first}, {second}; "
        r"expected one element",
    ):
        read_vehicle(path, MAPPING)


def test_absent_optional_parameter_takes_its_default_and_is_listed(tmp_path):
    path = _xml_copy(tmp_path, '    <heave_damper unit="N.s/mm" rate="3.0"/>\n', "")
    v = read_vehicle(path, MAPPING)
    assert v["front.heave_damper_rate"] == PARAMETERS["front.heave_damper_rate"].default == 0.0
    assert v.defaulted == ("front.heave_damper_rate",)
    assert v["rear.heave_damper_rate"] == pytest.approx(2500.0)  # 2.5 N s/mm


def test_xml_is_parsed_once_per_content(tmp_path):
    clear_xml_cache()
    path = tmp_path / "v.xml"
    path.write_text(XML.read_text())
    a, b = parse_xml(path), parse_xml(path)
    assert a is b
    _edit(path, ">497.0<", ">498.0<")
    c = parse_xml(path)
    mass = c.root.find("chassis/mass")
    assert c is not a and mass is not None and mass.text == "498.0"
    assert c.line_of(mass) == 11


def test_linear_reader_keeps_text_tails_and_lines():
    import xml.etree.ElementTree as ET

    from carparam.io.xmlsafe import parse_xml_bytes

    data = b"<a>t1<b>x\ny</b>tail1<c/>tail2<!-- c -->more\n<d>y<e/>z</d></a>"
    doc, ref = parse_xml_bytes(data), ET.fromstring(data)
    got = [(e.tag, e.text, e.tail) for e in doc.root.iter()]
    assert got == [(e.tag, e.text, e.tail) for e in ref.iter()]
    assert [doc.line_of(e) for e in doc.root.iter()] == [1, 1, 2, 3, 3]


# --------------------------------------------------------------------------- CSV tables


def test_suspension_csv_duplicated_header(tmp_path):
    from carparam.suspension import read_suspension_csv

    text = (SUSP / "rear_sweep.csv").read_text().splitlines()
    text[0] = text[0].replace("MR_heaveSpring [-]", "MR_damper_L [-]")
    path = tmp_path / "rear.csv"
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(
        InputFileError,
        match=r"rear\.csv:1: suspension CSV: header 'MR_damper_L \[-\]' appears "
        r"twice \(columns 3 and 5\)",
    ):
        read_suspension_csv(path, SUSP / "mapping_rear.toml")


def test_suspension_csv_decimal_commas_and_empty(tmp_path):
    from carparam.suspension import read_suspension_csv

    lines = (SUSP / "rear_sweep.csv").read_text().splitlines()
    path = tmp_path / "rear.csv"
    path.write_text("\n".join([lines[0], lines[1], '-25,-30,"1,05140625",1.5,1.0,0.9,1.8'] + lines[3:]) + "\n")
    with pytest.raises(
        InputFileError,
        match=r"rear\.csv:3: suspension CSV: column 'MR_damper_L' \(for "
        r"mr_corner_damper\) value '1,05140625' is not a finite number; a "
        r"decimal comma\?",
    ):
        read_suspension_csv(path, SUSP / "mapping_rear.toml")
    path.write_text("\n".join([lines[0], lines[1], "-25,-30,1,05,1.5,1.0,0.9,1.8"]) + "\n")
    with pytest.raises(
        InputFileError,
        match=r"rear\.csv:3: suspension CSV: row has 8 fields, the header \(line 1\) "
        r"has 7 \(decimal commas",
    ):
        read_suspension_csv(path, SUSP / "mapping_rear.toml")
    path.write_text(lines[0] + "\n")
    with pytest.raises(InputFileError, match=r"rear\.csv:1: suspension CSV: 0 data rows"):
        read_suspension_csv(path, SUSP / "mapping_rear.toml")


def _lap_lines():
    return LAP.read_text().splitlines()


def _header_index(lines):
    return next(i for i, line in enumerate(lines) if line.startswith("time,"))


def test_logged_lap_reads():
    from carparam.aero import read_logged_lap

    lap = read_logged_lap(LAP)
    assert len(lap) == len(_lap_lines()) - _header_index(_lap_lines()) - 1
    assert np.all(np.diff(lap["time"].to_numpy()) > 0)
    assert lap["Cx"].dtype == float


def test_logged_lap_duplicated_column(tmp_path):
    from carparam.aero import read_logged_lap

    lines = _lap_lines()
    h = _header_index(lines)
    lines[h] = lines[h].replace(",Czf,", ",Cx,")
    path = tmp_path / "lap.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputFileError, match=rf"lap\.csv:{h + 1}: logged lap CSV: header 'Cx' appears twice"):
        read_logged_lap(path)


@pytest.mark.parametrize("defect", ["shuffled", "repeated"])
def test_logged_lap_time_not_increasing(tmp_path, defect):
    from carparam.aero import read_logged_lap

    lines = _lap_lines()
    h = _header_index(lines)
    k = h + 11  # the 10th data row (file line k + 1)
    if defect == "shuffled":
        lines[k], lines[k + 1] = lines[k + 1], lines[k]
        pattern = rf"lap\.csv:{k + 2}: logged lap CSV: time = [0-9.e+-]+ goes back from"
    else:
        lines[k + 1] = lines[k]
        pattern = rf"lap\.csv:{k + 2}: logged lap CSV: time = [0-9.e+-]+ repeats"
    path = tmp_path / "lap.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputFileError, match=pattern + r" .*expected strictly increasing time"):
        read_logged_lap(path)


def test_logged_lap_zero_rows_and_decimal_commas(tmp_path):
    from carparam.aero import read_logged_lap

    lines = _lap_lines()
    h = _header_index(lines)
    path = tmp_path / "lap.csv"
    path.write_text("\n".join(lines[: h + 1]) + "\n")
    with pytest.raises(InputFileError, match=rf"lap\.csv:{h + 1}: logged lap CSV: 0 data rows"):
        read_logged_lap(path)
    semi = [line.replace(",", ";").replace(".", ",") if i >= h else line for i, line in enumerate(lines)]
    path.write_text("\n".join(semi) + "\n")
    with pytest.raises(InputFileError, match=rf"lap\.csv:{h + 1}: logged lap CSV: the header is one ';'-separated"):
        read_logged_lap(path)
    commas = lines[: h + 1] + [lines[h + 1].replace(".", ",", 1)] + lines[h + 2 :]
    path.write_text("\n".join(commas) + "\n")
    with pytest.raises(
        InputFileError,
        match=rf"lap\.csv:{h + 2}: logged lap CSV: row has 10 fields, the header "
        rf"\(line {h + 1}\) has 9 \(decimal commas",
    ):
        read_logged_lap(path)


def test_binary_csv_not_echoed(tmp_path):
    from carparam.aero import read_logged_lap

    path = tmp_path / "lap.csv"
    path.write_bytes(SECRET.encode() + b"\x00\xff" * 20)
    with pytest.raises(InputFileError, match="is not a text file") as info:
        read_logged_lap(path)
    assert "SECRET" not in str(info.value)
    path.write_text(SECRET + "\ndaemon:x:1:1::/usr/sbin:/usr/sbin/nologin\n")  # text, but not a logged lap
    with pytest.raises(InputFileError, match=r"lap\.csv:1: logged lap CSV: none of the expected columns") as info:
        read_logged_lap(path)
    assert "SECRET" not in str(info.value) and "nologin" not in str(info.value)


def test_csv_mapping_unknown_keys(tmp_path):
    from carparam.suspension import read_csv_mapping

    text = (SUSP / "mapping_rear.toml").read_text()
    path = tmp_path / "map.toml"
    assert 'column = "MR_damper_L"' in text
    path.write_text(text.replace('column = "MR_damper_L"', 'column = "MR_damper_L", units = "1"', 1))
    with pytest.raises(
        InputFileError,
        match=r"map\.toml: \[columns\] mr_corner_damper: unknown key 'units'; "
        r"closest: unit",
    ):
        read_csv_mapping(path)
    path.write_text(text + "\n[sweep]\nn = 1\n")
    with pytest.raises(InputFileError, match=r"unknown table or key 'sweep' beside \[columns\]"):
        read_csv_mapping(path)


def test_binary_or_folder_toml_is_one_message(tmp_path):
    from carparam.io.tomlfile import read_toml

    path = tmp_path / "car.toml"
    path.write_bytes(SECRET.encode() + b"\xff\xfe\x00")
    with pytest.raises(InputFileError, match=r"car\.toml: mapping file is not UTF-8 text \(byte 41\)") as info:
        read_toml(path, "mapping file")
    assert "SECRET" not in str(info.value)
    with pytest.raises(InputFileError, match="is a folder; expected a TOML file"):
        read_toml(tmp_path, "mapping file")


def test_duplicated_group_element_is_an_error(tmp_path):
    path = _xml_copy(tmp_path, "  <kinematics>", "  <kinematics/>\n  <kinematics>")
    with pytest.raises(
        VehicleParameterError,
        match=r"<kinematics>: group kinematics \(path 'kinematics'\) is given "
        r"2 times",
    ):
        read_vehicle(path, MAPPING)


# --------------------------------------------------------------------------- list-valued stage options


@pytest.mark.parametrize(
    "options, stage, table, pattern",
    [
        (
            "carparam.stages.tyre:TyreOptions",
            "tyre",
            {"load_factors": [0.8, "1.2"]},
            r"\[options\.tyre\] load_factors = \[0\.8, '1\.2'\]: item 2 = '1\.2' is a str; expected a number "
            r"\(write it without quotes\)",
        ),
        (
            "carparam.stages.tyre:TyreOptions",
            "tyre",
            {"kappa_range": ["-0.2", 0.2]},
            r"kappa_range .* item 1 = '-0\.2'",
        ),
        ("carparam.stages.tyre:TyreOptions", "tyre", {"load_factors": [1.0, True]}, r"item 2 = True is a bool"),
        ("carparam.stages.tyre:TyreOptions", "tyre", {"n_points": "61"}, r"n_points = '61': input should be"),
    ],
)
def test_quoted_number_in_a_list_option_is_refused(options, stage, table, pattern):
    import importlib

    module, name = options.split(":")
    cls = getattr(importlib.import_module(module), name)
    with pytest.raises(InputFileError, match=pattern):
        cls.from_table(table, stage=stage, path="car.toml")
    # the same numbers unquoted pass, and are the numbers given
    fixed = {
        k: [float(x) for x in v] for k, v in table.items() if isinstance(v, list) and not any(x is True for x in v)
    }
    if fixed:
        got = cls.from_table(fixed, stage=stage)
        for k, v in fixed.items():
            assert getattr(got, k) == tuple(v)


def test_quoted_number_in_a_car_toml_list_option_stops_load(tmp_path):
    """At car level: [options.reference_manoeuvres] cornering_speeds_kmh with one quoted speed."""
    from carparam.carfolder.check import check_car
    from flows.full_car import STAGES, plan_stages

    car = _car_copy(tmp_path)
    text = (car / "car.toml").read_text()
    m = re.search(r"cornering_speeds_kmh = \[([0-9.]+)", text)
    assert m, "the reference car sets cornering_speeds_kmh"
    _edit(car / "car.toml", m.group(0), f'cornering_speeds_kmh = ["{m.group(1)}"')
    problems = " ".join(check_car(car, STAGES, plan_stages).problems)
    assert re.search(
        rf"\[options\.reference_manoeuvres\] cornering_speeds_kmh = \['{m.group(1)}'.*item 1 = '{m.group(1)}' is a str",
        problems,
    ), problems
