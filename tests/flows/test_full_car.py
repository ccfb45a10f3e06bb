"""The full-car flow against a real Prefect server: outputs, cache behaviour, bad input.

Cache behaviour is asserted from the task-run states the server recorded for each flow run. Each test
starts from its own copy of one cold run (``short_run``, tests/flows/shared_run.py).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from carparam.registry import STAGES as _REGISTRY
from tests.flows.shared_run import task_states

pytestmark = pytest.mark.slow

#: every stage of the registry: the reference car runs them all
STAGES = tuple(s.name for s in _REGISTRY)


def _run(car: Path, out: Path):
    from flows.full_car import full_car

    state = full_car(car=str(car), out=str(out), return_state=True)
    assert state.is_completed(), state
    return state


def _task_states(state, expected=STAGES + ("write-outputs",), timeout_s: float = 60.0) -> dict[str, str | None]:
    """Stage name -> state name ('Completed' or 'Cached') of one flow run, read from the server
    (:func:`~tests.flows.shared_run.task_states`: polled until every expected task run is final)."""
    return task_states(state.state_details.flow_run_id, expected, timeout_s)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def first_run(short_run_copy):
    """A cold run of the reference car with a short training (the session's, tests/flows/shared_run.py):
    this test's own copy of its car and outputs, with the run's task-run states (read from the server
    that ran it)."""
    return short_run_copy.car, short_run_copy.out, short_run_copy.task_states


def test_cold_run_writes_workbook_and_json(first_run):
    from openpyxl import load_workbook

    car, out, states = first_run
    assert {s: states[s] for s in STAGES} == {s: "Completed" for s in STAGES}
    doc = json.loads((out / "f3-ref" / "parameters.json").read_text())
    assert doc["car"] == "f3-ref"
    assert doc["stages"]["static"]["total_mass"] == {
        **doc["stages"]["static"]["total_mass"],
        "value": 673.0,
        "unit": "kg",
    }
    assert abs(doc["stages"]["static"]["wheelbase"]["value"] - 2.88) < 1e-3
    wb = load_workbook(out / "f3-ref" / "parameters.xlsx", read_only=True)
    assert {"static", "braking", "tyre", "Provenance"} <= set(wb.sheetnames)
    rows = {r[0]: r for r in wb["braking"].iter_rows(values_only=True)}
    # 2 BB p A R mu by hand: 2 * 0.6 * 120e5 Pa * 4072e-6 m2 * 0.115 m * 0.45
    assert rows["max_brake_torque_front"][1] == pytest.approx(2 * 0.6 * 120e5 * 4072e-6 * 0.115 * 0.45, rel=1e-12)
    net = out / "f3-ref" / doc["stages"]["aero"]["network"]["value"]
    assert (out / "f3-ref" / "aero_nn.json").read_bytes() == net.read_bytes()
    from carparam.aero import AeroNetwork

    assert AeroNetwork.load(out / "f3-ref" / "aero_nn.json").evaluate([0.03, 0.05, 0.0, 0.0, 0.0]).shape[-1] == 6
    # one committed set (carparam.runs.commit): each stable name links through `current` into the run folder
    from carparam.runs.commit import OUTPUT_NAMES, current_run

    run_folder = current_run(out / "f3-ref")
    assert run_folder is not None and run_folder.parent.name == "runs"
    for name in OUTPUT_NAMES:
        assert (out / "f3-ref" / name).is_symlink() and (out / "f3-ref" / name).resolve() == run_folder / name
    prov = {r[0]: r[1] for r in wb["Provenance"].iter_rows(values_only=True)}
    assert prov["input:vehicle_xml"] == _sha(car / "vehicle.xml")
    # one result shape and one key convention for every stage of the registry
    from carparam.nomenclature import check_keys

    assert set(doc["stages"]) == {s.published_name for s in _REGISTRY}
    assert check_keys(doc["stages"]) == []
    assert all("kind" in e and "unit" in e for t in doc["stages"].values() for e in t.values())
    assert doc["stages"]["tyre"]["wheel_load_front"]["value"] == doc["stages"]["static"]["wheel_load_front"]["value"]
    assert "static_camber_front" not in doc["stages"]["static"]  # camber is a vehicle input of tyre
    assert doc["stages"]["suspension"]["corner_damper_front"]["kind"] == "fit"
    for stage, recs in doc["artefacts"].items():  # every stage's result artefact
        side = json.loads((out / "f3-ref" / (recs["parameters"]["path"] + ".json")).read_text())
        assert side["inputs"], stage


def test_rerun_and_touch_rerun_nothing(first_run):
    car, out, _ = first_run
    states = _task_states(_run(car, out))
    assert {s: states[s] for s in STAGES} == {s: "Cached" for s in STAGES}
    os.utime(car / "vehicle.xml")  # touch: same content
    os.utime(car / "tyres" / "front.tir")
    states = _task_states(_run(car, out))
    assert {s: states[s] for s in STAGES} == {s: "Cached" for s in STAGES}


def test_editing_an_input_reruns_exactly_its_dependants(first_run):
    car, out, _ = first_run
    before = json.loads((out / "f3-ref" / "parameters.json").read_text())
    xml = car / "vehicle.xml"
    text = xml.read_text()
    assert text.count('<brake_pad friction="0.45"/>') == 2
    xml.write_text(text.replace('<brake_pad friction="0.45"/>', '<brake_pad friction="0.50"/>', 1))
    vehicle_fmu = _sha(car / "fmus" / "vehicle_dynamics.fmu")
    states = _task_states(_run(car, out))
    # keys hold the vehicle values a stage reads, not the XML's sha256: braking reads the pad friction,
    # and the vehicle-dynamics mapping sets it on the FMU at run time (nothing rebuilt), so the
    # reference manoeuvres and the full vehicle's driven lap rerun on the edited car; the consistency
    # check reads their results and braking's
    assert _sha(car / "fmus" / "vehicle_dynamics.fmu") == vehicle_fmu
    assert {s: states[s] for s in STAGES} == {
        **dict.fromkeys(STAGES, "Cached"),
        "braking": "Completed",
        "reference_manoeuvres": "Completed",
        "reference_lap": "Completed",
        "consistency": "Completed",
    }
    after = json.loads((out / "f3-ref" / "parameters.json").read_text())
    ratio = (
        after["stages"]["braking"]["max_brake_torque_front"]["value"]
        / before["stages"]["braking"]["max_brake_torque_front"]["value"]
    )
    assert ratio == pytest.approx(0.50 / 0.45, rel=1e-12)
    assert after["stages"]["static"] == before["stages"]["static"]
    # a field read only as an FMU start value through an experiment mapping (static.toml: chassis_ixx)
    # reruns that stage; its roll inertia output moves by the edit exactly (sprung roll inertia about
    # the sprung CoG: the chassis term enters once)
    xml.write_text(xml.read_text().replace('ixx="45.0"', 'ixx="47.5"', 1))
    states = _task_states(_run(car, out))
    assert (states["static"], states["braking"], states["engine"], states["acceleration"]) == (
        "Completed",
        "Cached",
        "Cached",
        "Cached",
    )
    again = json.loads((out / "f3-ref" / "parameters.json").read_text())
    assert again["stages"]["static"]["roll_inertia"]["value"] - after["stages"]["static"]["roll_inertia"][
        "value"
    ] == pytest.approx(2.5, abs=1e-6)
    # a value-identical edit (comment, trailing zero) reruns nothing (a field no stage reads: the keys'
    # unit test, tests/tasks/test_vehicle_keys.py)
    text = xml.read_text().replace("<vehicle", "<!-- edited by a test -->\n<vehicle", 1)
    text = text.replace('ixx="47.5"', 'ixx="47.50"')
    xml.write_text(text)
    states = _task_states(_run(car, out))
    assert {s: states[s] for s in STAGES} == {s: "Cached" for s in STAGES}
    # a .tir edit reruns the stages that read it (static reads R0/Cz, tyre fits), not braking
    tir = car / "tyres" / "rear.tir"
    t = tir.read_text()
    assert "LMUY" in t
    tir.write_text(t + "\n$ edited by a test\n")
    states = _task_states(_run(car, out))
    assert (states["static"], states["braking"], states["tyre"]) == ("Completed", "Cached", "Completed")
    assert (states["acceleration"], states["engine"], states["suspension"], states["aero_training"]) == (
        "Completed",
        "Cached",
        "Cached",
        "Cached",
    )
    assert (states["engine"], states["suspension"], states["aero_training"]) == ("Cached", "Cached", "Cached")


def test_editing_stage_source_reruns_stage_and_dependants(first_run, repo_root, tmp_path, monkeypatch):
    import shutil

    import carparam.code_key

    car, out, _ = first_run
    # the code keys are read from an edited copy of the sources (carparam.code_key._SRC), never from the
    # checkout: tests in other pytest-xdist workers key the same sources meanwhile
    copy = tmp_path / "src" / "carparam"
    shutil.copytree(repo_root / "src" / "carparam", copy, ignore=shutil.ignore_patterns("__pycache__"))
    src = copy / "stages/static.py"
    src.write_bytes(src.read_bytes() + b"\n# edited by test_editing_stage_source_reruns_stage_and_dependants\n")
    monkeypatch.setattr(carparam.code_key, "_SRC", copy)
    states = _task_states(_run(car, out))
    assert (states["static"], states["braking"], states["tyre"]) == ("Completed", "Cached", "Completed")
    assert (states["engine"], states["acceleration"], states["aero_validation"]) == ("Cached", "Cached", "Cached")


def test_bad_input_fails_with_clear_message_and_keeps_workbook(first_run):
    car, out, _ = first_run
    xlsx = out / "f3-ref" / "parameters.xlsx"
    before = _sha(xlsx)
    xml = car / "vehicle.xml"
    xml.write_text(xml.read_text().replace('<mass unit="kg">497.0</mass>', '<mass unit="kg">-497.0</mass>'))
    proc = subprocess.run(
        [sys.executable, "-m", "flows.full_car", "--car", str(car), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ),
    )
    assert proc.returncode == 1
    assert len(proc.stderr.splitlines()) == 1, proc.stderr  # one carparam: error: line, no traceback
    assert "chassis.mass = -497 kg" in proc.stderr and "vehicle.xml" in proc.stderr
    assert "expected 1 .. 5000 kg" in proc.stderr
    assert _sha(xlsx) == before


def _history(out: Path) -> list[Path]:
    return sorted((out / "f3-ref" / "history").glob("*.json"), key=lambda p: p.stat().st_mtime_ns)


def test_carparam_diff_names_the_input_behind_an_aero_change(first_run):
    """A logged-lap edit (read by aero_validation) and a training option (read two stages upstream of
    the published ``aero`` sheet): ``carparam diff`` names each as the input that changed."""
    from flows.diff import main as diff_main

    car, out, _ = first_run
    lap = car / "logged_lap.csv"
    lines = lap.read_text().splitlines()
    head = [i for i, ln in enumerate(lines) if ln.startswith("time,")][0]
    cols = lines[head].split(",")
    k = cols.index("Cx")
    for i in range(head + 1, len(lines)):
        row = lines[i].split(",")
        row[k] = repr(float(row[k]) * 1.05)
        lines[i] = ",".join(row)
    lap.write_text("\n".join(lines) + "\n")
    states = _task_states(_run(car, out))
    assert (states["aero_validation"], states["aero_training"], states["aero_training_data"]) == (
        "Completed",
        "Cached",
        "Cached",
    )
    runs = _history(out)
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert diff_main([str(runs[-2]), str(runs[-1])]) == 1  # exit 1: the runs differ (like diff)
    text = buf.getvalue()
    aero_lines = [ln for ln in text.splitlines() if ln.startswith("aero.lap_Cx_")]
    assert aero_lines and all("input: aero_map_logged_lap" in ln for ln in aero_lines), text
    assert not [ln for ln in text.splitlines() if ln.startswith(("static.", "tyre.", "aero.offgrid_"))], text

    toml = car / "car.toml"
    toml.write_text(toml.read_text().replace("seed = 0", "seed = 1", 1))
    states = _task_states(_run(car, out))
    assert (states["aero_training"], states["aero_validation"], states["aero_training_data"]) == (
        "Completed",
        "Completed",
        "Cached",
    )
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert diff_main([str(_history(out)[-2]), str(_history(out)[-1])]) == 1
    text = buf.getvalue()
    offgrid = [ln for ln in text.splitlines() if ln.startswith("aero.offgrid_")]
    assert offgrid and all("input: options.aero_training" in ln for ln in offgrid), text
