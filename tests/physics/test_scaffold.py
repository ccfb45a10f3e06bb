"""``carparam new-car`` (carparam.carfolder.scaffold): a car folder from a user's files, suggestions to confirm."""

from __future__ import annotations

import os
import shutil
import tomllib
from pathlib import Path

import pytest

from carparam.carfolder.scaffold import CONFIRM, scaffold_car, unconfirmed_lines, xml_values
from carparam.errors import FmuError, InputFileError, VehicleParameterError
from carparam.io.vehicle import read_vehicle_mapping

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "data" / "cars" / "f3-ref"
OWN_XML = REPO / "tests" / "resources" / "owncar" / "racecar.xml"
TYRES = {"front": CAR / "tyres" / "front.tir", "rear": CAR / "tyres" / "rear.tir"}

needs_gcc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="needs gcc (refcar.build)")


@pytest.fixture(scope="module")
def ref_fmus(tmp_path_factory):
    """The reference car's static, acceleration and aero-map FMUs, built from its XML."""
    from refcar.build import build_car_fmus

    folder = tmp_path_factory.mktemp("ref") / "f3-ref"
    shutil.copytree(CAR, folder, ignore=shutil.ignore_patterns("fmus", "*.fmu"))
    return build_car_fmus(folder, only=["static", "acceleration", "aero_map"])


def confirm_all(path: Path) -> dict:
    """Accept every suggestion of a scaffolded file (what a user does after checking them) and parse it."""
    text = "\n".join(
        line[len(CONFIRM) :] if line.startswith(CONFIRM) else line for line in path.read_text().splitlines()
    )
    path.write_text(text)
    return tomllib.loads(text)


def _entries(doc: dict, section: str, field: str) -> dict:
    return {k: (v if isinstance(v, str) else v[field]) for k, v in doc.get(section, {}).items()}


def test_xml_values_give_mapping_paths_with_units_and_lines():
    vals = {v.path: v for v in xml_values(OWN_XML)}
    w = vals["Body/Weight"]
    assert (w.raw, w.unit, w.numbers) == ("497000", "g", (497000.0,))
    k = vals["Suspension/Corner[@side='R']/Spring@Stiffness"]
    assert (k.raw, k.unit) == ("110", "kN/m")  # <attr>_unit beats nothing else stated
    assert vals["Suspension/Corner[@side='F']/Damper@Coefficient"].unit == "N·s/mm"
    assert vals["PowerUnit/Map/Torque"].rows == 16
    assert w.line is not None and OWN_XML.read_text().splitlines()[w.line - 1].strip().startswith("<Weight")


def test_an_existing_folder_is_refused_unless_forced(tmp_path):
    folder = tmp_path / "car"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine")
    with pytest.raises(InputFileError, match=r"car: car folder exists already; expected a new folder \(or --force"):
        scaffold_car(folder, xml=OWN_XML)
    assert sorted(p.name for p in folder.iterdir()) == ["keep.txt"]  # nothing written
    scaffold_car(folder, xml=OWN_XML, force=True)
    assert (folder / "car.toml").is_file() and (folder / "keep.txt").read_text() == "mine"


def test_the_cli_refuses_an_existing_folder_with_exit_2(tmp_path, capsys):
    from flows.cli import main

    assert main(["new-car", str(tmp_path), "--xml", str(OWN_XML)]) == 2
    assert "car folder exists already" in capsys.readouterr().err
    assert main(["new-car", str(tmp_path / "new"), "--xml", str(OWN_XML)]) == 0
    assert "suggestions to check" in capsys.readouterr().out


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"xml": "missing.xml"}, InputFileError, r"missing\.xml: vehicle XML: file not found"),
        ({"xml": OWN_XML, "fmus": {"braking": OWN_XML}}, InputFileError, r"unknown experiment\(s\) \['braking'\]"),
        ({"xml": OWN_XML, "tyres": {"middle": TYRES["front"]}}, InputFileError, r"unknown tyre axle\(s\) \['middle'\]"),
        ({"xml": OWN_XML, "fmus": {"static": OWN_XML}}, FmuError, r"not an FMU \(not a zip archive\)"),
    ],
)
def test_bad_arguments_are_refused_before_anything_is_written(tmp_path, kwargs, error, match):
    with pytest.raises(error, match=match):
        scaffold_car(tmp_path / "car", **kwargs)
    assert not (tmp_path / "car" / "car.toml").exists()


def test_no_suggestion_takes_effect_before_it_is_confirmed(tmp_path):
    res = scaffold_car(tmp_path / "car", xml=OWN_XML, tyres=TYRES)
    vmap = tmp_path / "car" / "mappings" / "vehicle.toml"
    assert tomllib.loads(vmap.read_text())["parameters"] == {}
    with pytest.raises(VehicleParameterError, match=r"'chassis\.mass' not mapped; it is required"):
        read_vehicle_mapping(vmap)
    waiting = unconfirmed_lines(vmap)
    # 65 parameters; not in this XML: the two hybrid ones, powertrain.method, driver.cog_y (<Pilot> has no Y)
    assert len(waiting) == 61
    assert res.to_confirm == 61 + 2  # + the two braking options of car.toml
    assert waiting[0][1].startswith('"chassis.mass" = { path = "Body/Weight", unit = "g" }')


def test_a_unit_the_xml_does_not_state_stays_unknown_until_the_user_writes_it(tmp_path):
    scaffold_car(tmp_path / "car", xml=OWN_XML)
    vmap = tmp_path / "car" / "mappings" / "vehicle.toml"
    lines = dict((text.split(" = ")[0], text) for _, text in unconfirmed_lines(vmap))
    # 1.0 could be a length in m or mm: no guess; a gear ratio of 2.92 can only be unit "1"
    assert '"Transmission/Gears", unit = "1"' in lines['"drivetrain.gear_ratios"']
    assert lines['"front.tyre_file"'].startswith(
        '"front.tyre_file" = { path = "Suspension/Corner[@side=\'F\']/Tyre@File" }'
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text('[parameters]\n"chassis.cog_x" = { path = "Body/CentreOfGravity@X", unit = "?" }\n')
    with pytest.raises(VehicleParameterError, match=r"chassis\.cog_x: unit '\?'"):
        read_vehicle_mapping(mapping)


def test_tyre_files_land_where_the_xml_names_them(tmp_path):
    mine = tmp_path / "F_2024_soft.tir"
    shutil.copyfile(TYRES["front"], mine)
    scaffold_car(tmp_path / "car", xml=OWN_XML, tyres={"front": mine, "rear": TYRES["rear"]})
    # the XML says <Tyre File="tyres/front.tir"/>, relative to the XML
    assert (tmp_path / "car" / "tyres" / "front.tir").read_bytes() == mine.read_bytes()
    assert (tmp_path / "car" / "tyres" / "rear.tir").read_bytes() == TYRES["rear"].read_bytes()


@pytest.mark.slow  # builds the reference FMUs of its own (about 20 s)
@needs_gcc
def test_suggestions_for_the_reference_car_equal_its_hand_written_mappings(tmp_path, ref_fmus):
    """Known answer: data/cars/f3-ref/mappings were written by hand, before the scaffold existed."""
    scaffold_car(tmp_path / "car", xml=CAR / "vehicle.xml", fmus=ref_fmus, tyres=TYRES)
    maps = tmp_path / "car" / "mappings"

    def ref(name):
        return tomllib.loads((CAR / "mappings" / f"{name}.toml").read_text())

    got = confirm_all(maps / "vehicle.toml")
    assert _entries(got, "parameters", "path") == _entries(ref("vehicle"), "parameters", "path")
    for name in ("static", "acceleration", "aero_map"):
        got = confirm_all(maps / f"{name}.toml")
        assert _entries(got, "signals", "variable") == _entries(ref(name), "signals", "variable"), name
    got = _entries(confirm_all(maps / "static.toml"), "parameters", "source")
    want = _entries(ref("static"), "parameters", "source")
    assert {k: got.get(k) for k in want if got.get(k) != want[k]} == {  # found no word for "CoG" in these
        "ballast_x": None,
        "ballast_y": None,
        "ballast_z": None,
    }


@pytest.mark.slow  # builds the reference FMUs of its own (about 20 s, once per module)
@needs_gcc
def test_list_parameters_of_an_fmu_are_suggested_as_a_range_of_the_xml_list(tmp_path, ref_fmus):
    scaffold_car(tmp_path / "car", xml=OWN_XML, fmus={"acceleration": ref_fmus["acceleration"]})
    lines = [t for _, t in unconfirmed_lines(tmp_path / "car" / "mappings" / "acceleration.toml")]
    text = "\n".join(lines)
    # the FMU has gear_ratio[1..8]: the engine stage's published list, as long as the car's (the
    # reference car's hand-written mapping does the same); the XML's list would give gear_ratio[1..6]
    assert '"gear_ratio[1..]" = { source = "engine:gear_ratios" }' in text
    keys = {t.split(" = ")[0] for t in lines}
    # 'vehicle mass with driver' is the workbook's total mass (never the driver's); 'both wheels' no
    # corner's spin inertia; each of the three clutch timings (open, gap, close) is a part of the
    # shift, none the whole shift_time
    assert 'mass = { source = "static:total_mass" }' in text
    assert not keys & {"rear_axle_inertia", "front_axle_inertia"}
    assert [t for t in lines if "drivetrain.shift_time" in t] == []
    # the run settings the stage passes on, with the FMU's own start values
    assert 'vehicle_speed_start = { source = "option:start_speed_m_s" }' in text
    assert "stop_time = 30   # the FMU's own default experiment; it changes the results" in text
    car = (tmp_path / "car" / "car.toml").read_text()
    assert "# confirm: start_speed_m_s = 35.0   #" in car and "vehicle_speed_start: 35.0 m/s" in car
    # the FMU has the standing-start switch: the launch the consistency check compares is measured,
    # and the slip target it needs is the user's to write
    assert "# confirm: standing_start = true   #" in car and "\n# launch_slip_target = ?" in car
    full = (tmp_path / "car" / "mappings" / "acceleration.toml").read_text()
    assert "(their built-in start values stay): n_gears, " in full


def test_csv_route_mappings_equal_the_hand_written_column_mappings(tmp_path):
    """--csv: each sweep CSV copied to sweeps/, its [columns] suggested from the header (with units)."""
    from carparam.io.car import load_car

    res = REPO / "tests" / "resources" / "suspension"
    scaffold_car(
        tmp_path / "car",
        xml=OWN_XML,
        csvs={"suspension_front": res / "front_sweep.csv", "suspension_rear": res / "rear_sweep.csv"},
    )
    for axle, hand in (("front", "mapping.toml"), ("rear", "mapping_rear.toml")):
        got = confirm_all(tmp_path / "car" / "mappings" / f"suspension_{axle}.toml")["columns"]
        assert got == tomllib.loads((res / hand).read_text())["columns"], axle
    exp = load_car(tmp_path / "car").experiment("suspension_front")
    assert "fmu" not in exp and exp["csv"].read_bytes() == (res / "front_sweep.csv").read_bytes()


def test_an_axle_given_both_as_fmu_and_csv_is_refused(tmp_path):
    csv = REPO / "tests" / "resources" / "suspension" / "front_sweep.csv"
    with pytest.raises(InputFileError, match=r"\['suspension_front'\]: given both as FMU and as CSV"):
        scaffold_car(tmp_path / "car", xml=OWN_XML, fmus={"suspension_front": csv}, csvs={"suspension_front": csv})
