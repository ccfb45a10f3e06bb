"""The warm path (``python -m deployments.watch --run``): the watcher runs the flow itself, in its
already-imported process, as a flow run the server shows; a run it did not finish is done again."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from deployments.watch import CarWatcher
from tests import processes
from tests.flows.test_workpool import _api, _reduced_car, stop_process

REPO = Path(__file__).resolve().parents[2]
WAIT_S = 400  # a cold run of the reduced car on two busy cores (a harness bound, not a speed target)


def test_a_change_whose_run_did_not_end_is_seen_again(tmp_path):
    """The new sha256s are stored only after the emitter (the run) returned: a watcher killed during
    the run sees the same change again when it restarts."""
    car = tmp_path / "car"
    car.mkdir()
    (car / "car.toml").write_text('[car]\nid = "c"\nvehicle_xml = "vehicle.xml"\n')
    (car / "vehicle.xml").write_text("<vehicle><mass>1</mass></vehicle>\n")
    CarWatcher([car], tmp_path / "state.json", lambda c: None).check()  # baseline

    def killed(change):
        raise KeyboardInterrupt  # the process ends in the middle of the run

    (car / "vehicle.xml").write_text("<vehicle><mass>2</mass></vehicle>\n")
    with pytest.raises(KeyboardInterrupt):
        CarWatcher([car], tmp_path / "state.json", killed).check()
    seen: list = []
    CarWatcher([car], tmp_path / "state.json", seen.append).check()  # restarted
    assert [[c["path"] for c in ch.changed] for ch in seen] == [["vehicle.xml"]]


def test_an_fmu_the_run_rebuilt_is_not_a_change_to_run_again(tmp_path):
    """A run on a stale reference FMU rebuilds it (the FMU and its build record): the next check sees
    no change. An FMU replaced without a new build record (a user's own export) is a change."""
    car = tmp_path / "car"
    (car / "fmus").mkdir(parents=True)
    (car / "car.toml").write_text(
        '[car]\nid = "c"\nvehicle_xml = "vehicle.xml"\n\n[experiments.static]\nfmu = "fmus/static.fmu"\n'
    )
    (car / "vehicle.xml").write_text("<vehicle><mass>1</mass></vehicle>\n")
    fmu = car / "fmus" / "static.fmu"
    fmu.write_bytes(b"old build")
    state = tmp_path / "state.json"
    CarWatcher([car], state, lambda c: None).check()  # baseline

    def rebuilding_run(change):
        fmu.write_bytes(b"rebuilt by the run")
        (car / "fmus" / "static.fmu.build.json").write_text("{}")

    (car / "vehicle.xml").write_text("<vehicle><mass>2</mass></vehicle>\n")
    assert [c["path"] for c in CarWatcher([car], state, rebuilding_run).check()[0].changed] == ["vehicle.xml"]
    assert CarWatcher([car], state, lambda c: None).check() == []  # the rebuilt FMU is the run's own

    def replacing_run(change):
        fmu.write_bytes(b"a user's export, no build record")

    (car / "vehicle.xml").write_text("<vehicle><mass>3</mass></vehicle>\n")
    CarWatcher([car], state, replacing_run).check()
    seen: list = []
    CarWatcher([car], state, seen.append).check()
    assert [[c["path"] for c in ch.changed] for ch in seen] == [["fmus/static.fmu"]]


def _edit(car: Path, value: str) -> None:
    xml = car / "vehicle.xml"
    text = xml.read_text()
    old = text.split('<brake_pad friction="', 1)[1].split('"', 1)[0]
    xml.write_text(text.replace(f'<brake_pad friction="{old}"/>', f'<brake_pad friction="{value}"/>'))


def _wait_for(log: Path, text: str, count: int, proc) -> str:
    deadline = time.monotonic() + WAIT_S
    while log.read_text().count(text) < count:
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()[-3000:]
        time.sleep(0.2)
    return log.read_text()


@pytest.mark.slow
def test_watcher_runs_the_flow_in_its_own_process(prefect_server, reference_car_built, tmp_path):
    from prefect.client.schemas.filters import FlowFilter, FlowFilterName

    car, out, log = _reduced_car(reference_car_built, tmp_path / "f3-ref"), tmp_path / "out", tmp_path / "watch.log"
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
    cmd = [sys.executable, "-m", "deployments.watch", str(car), "--run", "--out", str(out)]
    with open(log, "w") as f:
        proc = subprocess.Popen(
            [*cmd, "--state", str(tmp_path / "state.json")],
            cwd=REPO,
            env=env,
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    processes.track(proc, "carparam watch --run")
    try:
        _wait_for(log, "watching 1 car(s)", 1, proc)
        _edit(car, "0.5")
        _wait_for(log, "run Completed in", 1, proc)
        _edit(car, "0.55")
        text = _wait_for(log, "run Completed in", 2, proc)
    finally:
        ended = stop_process(proc)
        processes.untrack(proc)
    assert ended == "first" and proc.returncode == 0, text
    assert text.count("-> running full-car here") == 2
    doc = json.loads((out / "f3-ref" / "parameters.json").read_text())
    assert doc["vehicle_inputs"]["front.brake_pad_friction"]["value"] == 0.55
    flt = FlowFilter(name=FlowFilterName(any_=["full-car"]))
    runs = _api(lambda c: c.read_flow_runs(flow_filter=flt))
    ours = [r for r in runs if r.parameters.get("car") == str(car.resolve())]
    assert len(ours) == 2 and all(r.deployment_id is None and r.state.name == "Completed" for r in ours), ours
    assert all(r.name.startswith("f3-ref ") for r in ours)  # named by car, in the UI's runs list
