"""Deployments against the session's real Prefect server: serve, run from the CLI, trigger from the watcher.

One ``python -m deployments.serve`` process serves the three deployments for the whole module (its
output root is a temporary folder); each test runs a private copy of the reference car. Flow-run and
task-run states are read from the server's API.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.flows.shared_run import short_training

pytestmark = pytest.mark.slow

# a cold run of the reference car on two busy cores (a run-harness bound, not a speed target: make bench)
WAIT_S = 400
EDIT = ('<brake_pad friction="0.45"/>', '<brake_pad friction="0.50"/>')
FINAL = {"COMPLETED", "FAILED", "CRASHED", "CANCELLED"}
_SERVED: dict = {}  # what the module's serve process was started with


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM to the process group, SIGKILL after 20 s."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    except ProcessLookupError:
        pass


def _api(coro_fn):
    import anyio
    from prefect.client.orchestration import get_client

    async def go():
        async with get_client() as client:
            return await coro_fn(client)

    return anyio.run(go)


def _flow_run(run_id):
    return _api(lambda c: c.read_flow_run(run_id))


def _wait_final(run_id, log: Path, wait_s: float = WAIT_S):
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        fr = _flow_run(run_id)
        if fr.state is not None and fr.state.type.value in FINAL:
            return fr
        time.sleep(1)
    raise AssertionError(f"flow run {run_id} not finished after {wait_s} s; serve log:\n{log.read_text()[-4000:]}")


def _task_states(
    run_id, expected=("static", "braking", "tyre", "write-outputs"), timeout_s=60.0
) -> dict[str, str | None]:
    """Task name -> state name of one flow run; polled (bounded) until the expected ones are final.

    Task-run states reach the server as events, a little after the flow run is final.
    """
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    flt = FlowRunFilter(id=FlowRunFilterId(any_=[run_id]))
    deadline = time.monotonic() + timeout_s
    while True:
        runs = _api(lambda c: c.read_task_runs(flow_run_filter=flt))
        states = {r.name.rsplit("-", 1)[0]: (r.state.name if r.state else None) for r in runs}
        if all(states.get(n) in ("Completed", "Cached") for n in expected) or time.monotonic() > deadline:
            return states
        time.sleep(0.5)


def _cli_run(*params: str) -> str:
    """``prefect deployment run full-car/full-car -p k=v ...``; returns the new flow run's id."""
    prefect = Path(sys.executable).with_name("prefect")
    cmd = [str(prefect), "deployment", "run", "full-car/full-car"]
    for p in params:
        cmd += ["-p", p]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=90, env=dict(os.environ))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    m = re.search(r"UUID:\s*([0-9a-f-]{36})", proc.stdout)
    assert m, proc.stdout
    return m.group(1)


@pytest.fixture(scope="module")
def served(prefect_server, reference_car_built, tmp_path_factory):
    """The deployments served by one process; yields (output root, serve log)."""
    root = tmp_path_factory.mktemp("served")
    out, log = root / "out", root / "serve.log"
    files_port = _free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with open(log, "w") as f:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "deployments.serve",
                "--car",
                str(reference_car_built),
                "--out",
                str(out),
                "--poll",
                "1",
                "--jobs",
                "1",
                "--files-port",
                str(files_port),
            ],
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=env,
        )
    try:
        names = ("full-car/full-car", "full-car/nightly", "full-car/on-change")
        deadline = time.monotonic() + WAIT_S
        while "being served" not in log.read_text():
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.5)
        deps = {n: _api(lambda c, n=n: c.read_deployment_by_name(n)) for n in names}
        _SERVED["files_port"] = files_port
        yield out, log, deps
    finally:
        _stop(proc)
        for dep in locals().get("deps", {}).values():  # leave no trigger behind for the other test modules
            try:
                _api(lambda c, d=dep: c.delete_deployment(d.id))
            except Exception:  # noqa: BLE001 - best effort cleanup
                pass


def test_deployments_are_served_with_schedule_and_trigger(served):
    out, _, deps = served
    nightly = deps["full-car/nightly"]
    assert [s.schedule.cron for s in nightly.schedules] == ["0 2 * * *"]
    assert all(s.active for s in nightly.schedules)
    on_change = deps["full-car/on-change"]
    automations = _api(lambda c: c.read_automations_by_name("carparam car content changed"))
    assert automations and automations[0].trigger.expect == {"carparam.car.changed"}
    assert automations[0].actions[0].parameters == {"car": "{{ event.resource['carparam.car-dir'] }}"}
    assert automations[0].actions[0].deployment_id == on_change.id
    assert deps["full-car/full-car"].parameters["out"] == str(out)
    props = deps["full-car/full-car"].parameter_openapi_schema["properties"]
    assert set(props) == {"car", "out", "n_jobs", "dask_address", "stages", "concurrent", "track"}
    assert all(len(p.get("description") or "") > 20 for p in props.values()), props


@pytest.fixture
def short_car(car_copy):
    """A copy of the reference car with a short aero training: the deployment's runs are tested, not the
    network (the same content in both tests that run it, so the second one's baseline is cached)."""
    short_training(car_copy)
    return car_copy


def test_cli_run_writes_the_workbook(served, short_car):
    from openpyxl import load_workbook

    out, log, deps = served
    run_id = _cli_run(f"car={short_car}")
    fr = _wait_final(run_id, log)
    assert fr.state.type.value == "COMPLETED", fr.state.message
    assert fr.deployment_id == deps["full-car/full-car"].id and fr.parameters["car"] == str(short_car)
    wb = load_workbook(out / "f3-ref" / "parameters.xlsx", read_only=True)
    rows = {r[0]: r for r in wb["braking"].iter_rows(values_only=True)}
    # 2 BB p A R mu by hand
    assert rows["max_brake_torque_front"][1] == pytest.approx(2 * 0.6 * 120e5 * 4072e-6 * 0.115 * 0.45, rel=1e-12)
    prov = {r[0]: r[1] for r in wb["Provenance"].iter_rows(values_only=True)}
    assert prov["input:vehicle_xml"] == _sha(short_car / "vehicle.xml")
    # the UI's link to the report points at the output file server (127.0.0.1), which serves it
    import urllib.request

    art = _api(lambda c: c.read_latest_artifacts())
    data = next(a.data for a in art if a.key == "f3-ref-outputs-report")
    # this run's report: in its committed run folder (runs/<id>/, carparam.runs.commit), which the stable
    # name out/f3-ref/report.html points at while it is the latest
    m = re.search(rf"http://127\.0\.0\.1:{_SERVED['files_port']}/f3-ref/runs/([^/)]+)/report\.html", data)
    assert m, data
    assert (out / "f3-ref" / "current").resolve().name == m.group(1)
    for link in (m.group(0), f"http://127.0.0.1:{_SERVED['files_port']}/f3-ref/report.html"):
        with urllib.request.urlopen(link, timeout=10) as r:
            assert r.status == 200 and b"<h1>f3-ref: parameters" in r.read()


def test_missing_car_folder_fails_fast_with_the_message(served, tmp_path):
    _, log, _ = served
    missing = tmp_path / "no-such-car"
    fr = _wait_final(_cli_run(f"car={missing}"), log)
    assert fr.state.type.value == "FAILED"
    assert f"{missing}: car folder does not exist; expected a folder with car.toml" in fr.state.message
    assert (fr.end_time - fr.start_time).total_seconds() < 30


def test_watcher_edit_starts_a_run_of_only_the_dependent_stages(served, short_car, tmp_path):
    out, log, deps = served
    # baseline (cached when an earlier test ran the same content)
    assert _wait_final(_cli_run(f"car={short_car}"), log).state.type.value == "COMPLETED"
    before = json.loads((out / "f3-ref" / "parameters.json").read_text())
    wlog = tmp_path / "watch.log"
    with open(wlog, "w") as f:
        watcher = subprocess.Popen(
            [sys.executable, "-m", "deployments.watch", str(short_car), "--state", str(tmp_path / "watch-state.json")],
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=dict(os.environ),
        )
    try:
        deadline = time.monotonic() + WAIT_S
        while "watching 1 car(s)" not in wlog.read_text():
            assert watcher.poll() is None and time.monotonic() < deadline, wlog.read_text()
            time.sleep(0.2)
        xml = short_car / "vehicle.xml"
        text = xml.read_text()
        assert text.count(EDIT[0]) == 2
        xml.write_text(text.replace(*EDIT, 1))
        from prefect.client.schemas.filters import DeploymentFilter, DeploymentFilterId

        flt = DeploymentFilter(id=DeploymentFilterId(any_=[deps["full-car/on-change"].id]))
        runs: list = []
        deadline = time.monotonic() + WAIT_S
        while not runs and time.monotonic() < deadline:
            time.sleep(1)
            runs = _api(lambda c: c.read_flow_runs(deployment_filter=flt))
        assert len(runs) == 1, (runs, wlog.read_text())
        fr = _wait_final(runs[0].id, log)
    finally:
        _stop(watcher)
    assert fr.state.type.value == "COMPLETED", fr.state.message
    assert fr.parameters["car"] == str(short_car.resolve())
    states = _task_states(fr.id)
    # only braking reads the brake pads' friction (stages are keyed on the vehicle values they read)
    assert (states["static"], states["braking"], states["tyre"]) == ("Cached", "Completed", "Cached")
    after = json.loads((out / "f3-ref" / "parameters.json").read_text())
    ratio = (
        after["stages"]["braking"]["max_brake_torque_front"]["value"]
        / before["stages"]["braking"]["max_brake_torque_front"]["value"]
    )
    assert ratio == pytest.approx(0.50 / 0.45, rel=1e-12)
    assert after["inputs"]["vehicle_xml"] == _sha(short_car / "vehicle.xml")
