"""Bad input stops the full-car flow with one clear message and leaves the previous workbook as it was."""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import pytest

from carparam.errors import CarparamError
from tests.flows.shared_run import copy_run

pytestmark = pytest.mark.slow


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _xml_edit(old: str, new: str):
    def edit(car: Path):
        xml = car / "vehicle.xml"
        text = xml.read_text()
        assert old in text, old
        xml.write_text(text.replace(old, new, 1))

    return edit


def _not_an_fmu(car: Path):
    (car / "fmus" / "static.fmu").write_text("this is not a zip archive")


def _fmu_missing_variable(car: Path):
    mapping = car / "mappings" / "static.toml"
    mapping.write_text(mapping.read_text().replace('variable = "wc_fl_z"', 'variable = "wc_fl_zz"'))


def _zero_tyre_stiffness(car: Path):
    tir = car / "tyres" / "front.tir"
    lines = tir.read_text().splitlines()
    out = [("VERTICAL_STIFFNESS       = 0" if ln.strip().startswith("VERTICAL_STIFFNESS") else ln) for ln in lines]
    tir.write_text("\n".join(out) + "\n")


def _nan_in_simulation(car: Path):
    # a zero tyre stiffness given to the static model (the .tir reader would refuse it in the file, so the
    # mapping sets it directly) makes the model refuse to initialise
    mapping = car / "mappings" / "static.toml"
    old = 'f_tyre_cz = { source = "tir.front:VERTICAL_STIFFNESS" }'
    assert old in mapping.read_text()
    mapping.write_text(mapping.read_text().replace(old, "f_tyre_cz = 0.0"))


def _gears_not_decreasing(car: Path):
    _xml_edit(
        "<gear_ratios>2.92 2.17 1.76 1.49 1.30 1.16</gear_ratios>",
        "<gear_ratios>2.92 2.17 2.30 1.49 1.30 1.16</gear_ratios>",
    )(car)


def _tyre_fit_cannot_converge(car: Path):
    toml = car / "car.toml"
    text = toml.read_text()
    assert "max_iter = 500" in text
    toml.write_text(text.replace("max_iter = 500", "max_iter = 1"))


def _unknown_tyre_option(car: Path):
    toml = car / "car.toml"
    toml.write_text(toml.read_text().replace("n_points = 61", "n_point = 61"))


CASES = {
    "malformed XML": (_xml_edit("<driver>", "<driver"), r"vehicle\.xml:\d+: malformed XML"),
    "missing parameter": (
        _xml_edit("<final_drive>3.10</final_drive>", ""),
        r"required parameter drivetrain\.final_drive missing",
    ),
    "wrong unit": (
        _xml_edit('<mass unit="kg">80.0</mass>', '<mass unit="mm">80.0</mass>'),
        r"driver\.mass given in 'mm', a length; expected a mass",
    ),
    "negative mass": (
        _xml_edit('<mass unit="kg">10.0</mass>', '<mass unit="kg">-10.0</mass>'),
        r"ballast\.mass = -10 kg \(SI\) out of physical range; expected 0 \.\. 500 kg",
    ),
    "not an FMU": (_not_an_fmu, r"static\.fmu: not an FMU \(not a zip archive\)"),
    "FMU missing a mapped variable": (_fmu_missing_variable, r"'wc_fl_zz' \(closest: wc_fl_z"),
    "failed simulation": (_nan_in_simulation, r"tyre vertical stiffness 0 N/m; expected > 0"),
    "zero tyre stiffness in the .tir": (
        _zero_tyre_stiffness,
        r"front\.tir \[VERTICAL\] VERTICAL_STIFFNESS = 0 N/m; expected > 0 N/m",
    ),
    "gear ratios not decreasing": (_gears_not_decreasing, r"gear.*decreasing"),
    "tyre fit does not converge": (_tyre_fit_cannot_converge, r"tyre stage: .*(did not converge|Maximum_Iterations)"),
    "unknown tyre option": (_unknown_tyre_option, r"car\.toml: \[options\.tyre\] n_point = 61: unknown option"),
}


@pytest.fixture(scope="module")
def good_run(short_run, tmp_path_factory):
    """A copy of one good run (tests/flows/shared_run.py); each case then breaks a fresh copy of its car
    into the same out folder."""
    run = copy_run(short_run, tmp_path_factory.mktemp("bad-input"))
    return run.car, run.out


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_names_the_problem_and_keeps_the_workbook(good_run, tmp_path, case):
    import shutil

    from flows.full_car import full_car

    car, out = good_run
    broken = tmp_path / "f3-ref"
    shutil.copytree(car, broken)
    edit, message = CASES[case]
    edit(broken)
    xlsx, js = out / "f3-ref" / "parameters.xlsx", out / "f3-ref" / "parameters.json"
    before = (_sha(xlsx), _sha(js))
    with pytest.raises(CarparamError, match=message):
        full_car(car=str(broken), out=str(out))
    assert (_sha(xlsx), _sha(js)) == before
    assert zipfile.is_zipfile(xlsx)


def test_a_failed_check_publishes_the_workbook_and_exits_3(good_run, tmp_path, capsys):
    """An [options.consistency] speed the car never reaches: the consistency check fails with one
    message naming the option; every parameter stage's result is still published, flagged, exit 3."""
    import shutil

    from flows.full_car import EXIT_CHECKS_FAILED, main

    car, out = good_run
    edited = tmp_path / "f3-ref"
    shutil.copytree(car, edited)
    with open(edited / "car.toml", "a") as f:
        f.write("\n[options.consistency]\nacceleration_speeds_kmh = [100, 400]\n")
    js = out / "f3-ref" / "parameters.json"
    before = _sha(js)
    assert main(["--car", str(edited), "--out", str(out)]) == EXIT_CHECKS_FAILED == 3
    err = capsys.readouterr().err
    assert (
        "carparam: check failed: consistency: " in err
        and "[options.consistency] acceleration_speeds_kmh = [100.0, 400.0]: 400 km/h not below the reference's "
        "top speed"
        in err
    )
    assert "parameters published, 1 check(s) failed (exit status 3)" in err
    assert _sha(js) != before and zipfile.is_zipfile(out / "f3-ref" / "parameters.xlsx")
    doc = json.loads(js.read_text())
    assert (
        list(doc["checks_failed"]) == ["consistency"]
        and "acceleration_speeds_kmh" in doc["checks_failed"]["consistency"]
    )
    assert {"static", "braking", "tyre", "engine", "aero", "reference_manoeuvres"} <= set(doc["stages"])
    assert "consistency" not in doc["stages"]
    report = (out / "f3-ref" / "report.html").read_text()
    assert report.index("Checks failed") < report.index('id="stage-static"')
