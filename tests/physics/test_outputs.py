"""Outputs: parameters.xlsx / parameters.json, atomic writes and the content-addressed artefact store."""

from __future__ import annotations

import hashlib
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from carparam.errors import StageError
from carparam.io.atomic import atomic_path, atomic_write_bytes, atomic_write_text
from carparam.io.workbook import read_workbook, write_outputs
from carparam.results import ParameterValue, StageResult
from carparam.runs.artefacts import ArtefactStore, code_version

STAGES = {
    "static": StageResult(
        "static",
        {
            "total_mass": ParameterValue(673.0, "kg", "total vehicle mass", "static experiment"),
            "cog_x": ParameterValue(
                np.float64(1.6364338781575036), "m", "CoG behind the front axle", "static experiment"
            ),
        },
    ).parameter_table(),
    "braking": StageResult(
        "braking",
        {
            "max_brake_torque_front": ParameterValue(3034.4544, "N.m", "front axle", "2 BB p A R mu"),
            "gear_ratios": ParameterValue([2.92, 2.17, 1.76], "1", "gears"),
            "method": ParameterValue("engine", "1", "traction curve"),
        },
    ).parameter_table(),
}
INPUTS = {"vehicle_xml": "a" * 64, "static_fmu": "b" * 64}


def _write(out, **kw):
    return write_outputs(
        out, **({"car": "f3-ref", "inputs": INPUTS, "stages": STAGES, "code_version": "0123456789abcdef"} | kw)
    )


def test_workbook_round_trip(tmp_path):
    from openpyxl import load_workbook

    xlsx, js = _write(
        tmp_path / "out" / "f3-ref", curves={"traction": {"speed": [0.0, 10.0, 20.0], "force": [5e3, 4e3]}}
    )
    assert xlsx.name == "parameters.xlsx" and js.name == "parameters.json"
    wb = read_workbook(xlsx)
    assert list(wb) == ["static", "braking", "traction", "Provenance"]
    assert wb["static"]["total_mass"] == (673.0, "kg")
    # openpyxl writes floats with "%.16g": the workbook keeps 16 significant digits (the JSON keeps all 17)
    assert wb["static"]["cog_x"][0] == pytest.approx(1.6364338781575036, rel=2e-16)
    assert wb["braking"]["max_brake_torque_front"] == (3034.4544, "N.m")
    assert json.loads(wb["braking"]["gear_ratios"][0]) == [2.92, 2.17, 1.76]
    assert wb["braking"]["method"] == ("engine", "1")
    prov = wb["Provenance"]
    assert prov["car"] == "f3-ref" and prov["code_version"] == "0123456789abcdef"
    assert prov["input:vehicle_xml"] == "a" * 64 and prov["input:static_fmu"] == "b" * 64
    assert wb["traction"][0] == ("speed", "force") and wb["traction"][3] == (20.0, None)
    # plain openpyxl: header row, bold, the source and description columns
    raw = load_workbook(xlsx)
    ws = raw["static"]
    assert [c.value for c in ws[1]] == ["parameter", "value", "unit", "source", "description"]
    assert ws["A1"].font.bold
    assert [c.value for c in ws[2]] == ["total_mass", 673.0, "kg", "static experiment", "total vehicle mass"]
    assert ws.max_row == 3


def test_json_shape(tmp_path):
    _, js = _write(tmp_path, extra={"metrics": {"static": {"load_balance_error": -1e-5}}})
    doc = json.loads(js.read_text())
    assert {"car", "inputs", "stages"} <= set(doc)
    assert doc["car"] == "f3-ref" and doc["inputs"] == INPUTS and doc["code_version"] == "0123456789abcdef"
    assert set(doc["stages"]) == {"static", "braking"}
    assert doc["stages"]["static"]["total_mass"] == {
        "kind": "scalar",
        "value": 673.0,
        "unit": "kg",
        "description": "total vehicle mass",
        "source": "static experiment",
    }
    assert doc["stages"]["braking"]["gear_ratios"]["value"] == [2.92, 2.17, 1.76]
    assert doc["stages"]["static"]["cog_x"]["value"] == 1.6364338781575036  # exact in JSON
    assert doc["metrics"]["static"]["load_balance_error"] == -1e-5


def test_failed_save_leaves_previous_outputs_byte_identical(tmp_path, monkeypatch):
    import openpyxl

    xlsx, js = _write(tmp_path)
    before_x, before_j = xlsx.read_bytes(), js.read_bytes()

    def boom(self, filename):
        Path(filename).write_bytes(b"half a workbook")  # a partial write, then the failure
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(openpyxl.Workbook, "save", boom)
    changed = {**STAGES, "static": {"total_mass": {"value": 1.0, "unit": "kg"}}}
    with pytest.raises(OSError, match="disk full"):
        _write(tmp_path, stages=changed)
    assert xlsx.read_bytes() == before_x
    assert js.read_bytes() == before_j
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parameters.json", "parameters.xlsx"]  # no temp files


def test_atomic_write_helpers(tmp_path):
    p = tmp_path / "sub" / "f.txt"
    atomic_write_text(p, "héllo")
    assert p.read_bytes() == "héllo".encode()
    atomic_write_bytes(p, b"two")
    assert p.read_bytes() == b"two"
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_bytes(b"three")
            raise RuntimeError("interrupted")
    assert p.read_bytes() == b"two"
    assert [q.name for q in p.parent.iterdir()] == ["f.txt"]


def test_atomic_write_keeps_normal_file_permissions(tmp_path):
    umask = os.umask(0)
    os.umask(umask)
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    expected = stat.S_IMODE(plain.stat().st_mode)  # what open() gives: 0o666 & ~umask
    p = tmp_path / "atomic.txt"
    atomic_write_text(p, "x")
    assert stat.S_IMODE(p.stat().st_mode) == expected
    os.chmod(plain, 0o640)
    atomic_write_text(plain, "y")
    assert stat.S_IMODE(plain.stat().st_mode) == 0o640


# --- artefact store ---------------------------------------------------------------------------------


def test_artefact_path_pattern_and_sidecar(tmp_path):
    store = ArtefactStore(tmp_path)
    data = b"time,fz\n0,1\n"
    rec = store.write_bytes(
        "static", "settling", "csv", data, inputs={"fmu": "c" * 64}, units={"fz": "N"}, code="feedfacecafebeef"
    )
    sha = hashlib.sha256(data).hexdigest()
    assert rec == {"path": f"artefacts/static/settling__{sha[:12]}.csv", "sha256": sha}
    assert (tmp_path / rec["path"]).read_bytes() == data
    side = json.loads((tmp_path / (rec["path"] + ".json")).read_text())
    assert side["inputs"] == {"fmu": "c" * 64} and side["code_version"] == "feedfacecafebeef"
    assert side["sha256"] == sha and side["stage"] == "static" and side["what"] == "settling"
    assert side["units"] == {"fz": "N"}
    assert store.verify(rec)
    # default code version: 16 hex digits of carparam's sources, stable between calls
    rec2 = store.write_json("braking", "parameters", {"x": np.float64(1.5), "v": np.arange(3)})
    side2 = json.loads((tmp_path / (rec2["path"] + ".json")).read_text())
    assert side2["code_version"] == code_version() and len(code_version()) == 16
    assert store.read_json(rec2) == {"v": [0, 1, 2], "x": 1.5}
    # new content = new name; the old artefact stays
    rec3 = store.write_bytes("static", "settling", "csv", data + b"1,2\n")
    assert rec3["path"] != rec["path"] and store.verify(rec) and store.verify(rec3)


def test_artefact_verify_detects_modification(tmp_path):
    store = ArtefactStore(tmp_path)
    rec = store.write_json("static", "parameters", {"total_mass": 673.0})
    assert store.verify(rec)
    path = store.path(rec)
    path.write_text(path.read_text().replace("673.0", "674.0"))
    assert not store.verify(rec)
    with pytest.raises(StageError, match=r"artefacts/static/parameters__[0-9a-f]{12}\.json is missing or changed"):
        store.read_json(rec)
    path.unlink()
    assert not store.verify(rec)
    # rewriting the same content repairs it under the same name
    assert store.write_json("static", "parameters", {"total_mass": 673.0}) == rec and store.verify(rec)


def test_artefact_names_and_tables(tmp_path):
    import pandas as pd

    store = ArtefactStore(tmp_path)
    with pytest.raises(StageError, match=r"lowercase letters"):
        store.write_bytes("Static", "x", "bin", b"")
    with pytest.raises(StageError, match=r"lowercase letters"):
        store.write_bytes("static", "../escape", "bin", b"")
    frame = pd.DataFrame({"t": [0.0, 0.1], "x": [1.0 / 3.0, 2.0 / 3.0]})
    rec = store.write_table("static", "settling", frame)
    back = pd.read_csv(store.path(rec))
    assert back["x"].tolist() == frame["x"].tolist()  # full float precision
    assert store.write_table("static", "settling", frame) == rec  # deterministic


def test_curves_get_their_own_sheet_and_fits_one_row_per_coefficient(tmp_path):
    from openpyxl import load_workbook

    speed = [float(i) for i in range(20)]
    stages = {
        "engine": {
            "wheel_speed": {"value": speed, "unit": "rad/s"},
            "shift_engine_speed": {"value": [8000.0, 7900.0], "unit": "rpm"},
        },
        "suspension": {
            "front_corner_damper": {
                "value": [1.0, -2.0, 3.0],
                "unit": "1",
                "basis": ["1", "z", "z^2"],
                "r2": 0.999,
                "range": {"z": [-0.03, 0.03]},
            }
        },
    }
    xlsx, _ = write_outputs(tmp_path, car="c", inputs={}, stages=stages, code_version="v")
    wb = load_workbook(xlsx, read_only=True)
    assert "engine curves" in wb.sheetnames
    rows = list(wb["engine curves"].iter_rows(values_only=True))
    assert rows[0] == ("wheel_speed [rad/s]",) and [r[0] for r in rows[1:]] == speed
    engine = {r[0]: r[1] for r in wb["engine"].iter_rows(values_only=True)}
    assert "sheet 'engine curves'" in engine["wheel_speed"]
    assert json.loads(engine["shift_engine_speed"]) == [8000.0, 7900.0]
    susp = {r[0]: (r[1], r[4]) for r in wb["suspension"].iter_rows(values_only=True)}
    assert [susp[f"front_corner_damper[{k}]"][0] for k in range(3)] == [1.0, -2.0, 3.0]
    assert susp["front_corner_damper[2]"][1] == "coefficient of z^2"
    assert susp["front_corner_damper.r2"][0] == 0.999


def test_skipped_stages_in_json_provenance_and_report(tmp_path):
    from carparam.runs.report import build_report_html

    reason = "the car has no [experiments.aero_map] in car.toml; the aero_training_data stage needs it"
    xlsx, js = _write(tmp_path / "out" / "f3-ref", extra={"skipped": {"aero_training_data": reason}})
    doc = json.loads(js.read_text())
    assert doc["skipped"] == {"aero_training_data": reason}
    assert read_workbook(xlsx)["Provenance"]["skipped:aero_training_data"] == reason
    html = build_report_html(doc)
    assert "skipped stage: aero_training_data" in html and "[experiments.aero_map]" in html


def test_skipped_stages_in_the_run_summary():
    pytest.importorskip("prefect")
    from tasks.publish import _summary_markdown

    text = _summary_markdown("f3-ref", STAGES, {"acceleration": "the car has no [experiments.acceleration]"})
    assert "- stage **acceleration** skipped: the car has no [experiments.acceleration]" in text.splitlines()
    assert "skipped" not in _summary_markdown("f3-ref", STAGES)


def test_defaulted_vehicle_parameters_are_listed_in_the_workbook(tmp_path):
    """Optional XML parameters absent (VehicleParameters.defaulted): one Provenance row each, and in the JSON."""
    from carparam.io.vehicle import PARAMETERS, read_vehicle

    car = Path(__file__).resolve().parents[2] / "data" / "cars" / "f3-ref"
    text = (car / "vehicle.xml").read_text()
    line = '    <heave_damper unit="N.s/mm" rate="3.0"/>\n'
    assert line in text
    (tmp_path / "vehicle.xml").write_text(text.replace(line, ""))
    v = read_vehicle(tmp_path / "vehicle.xml", car / "mappings" / "vehicle.toml")
    assert v.defaulted == ("front.heave_damper_rate",)
    defaulted = {name: v[name] for name in v.defaulted}
    xlsx, js = _write(tmp_path / "out", extra={"defaulted": defaulted})
    prov = read_workbook(xlsx)["Provenance"]
    assert prov["defaulted:front.heave_damper_rate"] == "0.0 (documented default: absent from the vehicle XML)"
    assert PARAMETERS["front.heave_damper_rate"].default == 0.0
    assert json.loads(js.read_text())["defaulted"] == {"front.heave_damper_rate": 0.0}
