"""No run lost to a crash (docs/operations.md, "No run lost to a crash"): a real server, the
``deployments/prefect.yaml`` deployments in a process pool, a real ``python -m deployments.worker``
(which installs the recovery automations of :mod:`deployments.recovery`), and faults injected
mid-run after an edit of the car's XML:

1. the flow process killed (SIGKILL): the worker reports Crashed, the rerun automation schedules
   the run again, the same worker runs it (attempt 2);
2. the worker killed (SIGKILL) and restarted, as systemd does: the flow process goes on by itself;
3. both killed, the worker restarted: the run is a zombie (Running, no process); without
   heartbeats it is crashed by the zombie automation, then rerun under the new worker.

Each time nobody acts on the run, and the published ``parameters.json`` ends with the edited
friction: the outputs catch up with the inputs. Reduced car (no aero, no suspension) and a
heartbeat every 30 s (Prefect's minimum), a zombie after 40 s without one.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from tests import processes
from tests.flows.test_workpool import FINAL, POOL, _api, _prefect, _reduced_car, stop_process

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
WAIT_S = 400  # a cold run of the reduced car on two busy cores (a harness bound, not a speed target)
HEARTBEAT_S = 30
ZOMBIE_AFTER_S = 40


def _env() -> dict:
    return dict(
        os.environ,
        PYTHONUNBUFFERED="1",
        PREFECT_WORKER_QUERY_SECONDS="1",
        PREFECT_FLOWS_HEARTBEAT_FREQUENCY=str(HEARTBEAT_S),
        PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]),
    )


def _start_worker(log: Path) -> subprocess.Popen:
    with open(log, "a") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "deployments.worker", "--pool", POOL, "--zombie-after", str(ZOMBIE_AFTER_S)],
            cwd=REPO,
            env=_env(),
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    processes.track(proc, "prefect worker")
    deadline = time.monotonic() + WAIT_S
    while "started!" not in log.read_text():
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()[-3000:]
        time.sleep(0.5)
    return proc


@pytest.fixture(scope="module")
def pool(prefect_server, reference_car_built, tmp_path_factory):
    from prefect.client.schemas.actions import WorkPoolCreate

    root = tmp_path_factory.mktemp("recovery")
    car = _reduced_car(reference_car_built, root / "f3-ref")
    _api(lambda c: c.create_work_pool(WorkPoolCreate(name=POOL, type="process")))
    _prefect("deploy", "--prefect-file", "deployments/prefect.yaml", "--all", timeout=180)
    dep = _api(lambda c: c.read_deployment_by_name("full-car/full-car"))
    state = {"root": root, "car": car, "dep": dep, "log": root / "worker.log"}
    try:
        state["worker"] = _start_worker(state["log"])
        yield state
    finally:
        if "worker" in state:
            stop_process(state["worker"])
            processes.untrack(state["worker"])
        for name in ("full-car/full-car", "full-car/nightly", "full-car/on-change", "laptime/laptime"):
            try:
                d = _api(lambda c, n=name: c.read_deployment_by_name(n))
                _api(lambda c, d=d: c.delete_deployment(d.id))
            except Exception:  # noqa: BLE001 - best effort cleanup
                pass
        _api(lambda c: c.delete_work_pool(POOL))


def _edit_friction(car: Path, value: str) -> None:
    xml = car / "vehicle.xml"
    text = xml.read_text()
    old = text.split('<brake_pad friction="', 1)[1].split('"', 1)[0]
    xml.write_text(text.replace(f'<brake_pad friction="{old}"/>', f'<brake_pad friction="{value}"/>'))


def _flow_process(worker: subprocess.Popen, run_id) -> psutil.Process:
    """The worker's child running the flow run (its environment names the run)."""
    for child in psutil.Process(worker.pid).children(recursive=True):
        try:
            if child.environ().get("PREFECT__FLOW_RUN_ID") == str(run_id):
                return child
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    raise LookupError(run_id)


def _start_and_reach_a_stage(pool, out: Path):
    """Start a run; return it and its flow process once its first stage result is written."""
    params = {"car": str(pool["car"]), "out": str(out), "n_jobs": 1}
    fr = _api(lambda c: c.create_flow_run_from_deployment(pool["dep"].id, parameters=params))
    art = out / "f3-ref" / "artefacts"
    deadline = time.monotonic() + WAIT_S
    while not (art.is_dir() and any(art.glob("*/parameters__*.json"))):
        state = _api(lambda c: c.read_flow_run(fr.id)).state
        assert state is None or state.type.value not in FINAL, (state, pool["log"].read_text()[-3000:])
        assert time.monotonic() < deadline, pool["log"].read_text()[-3000:]
        time.sleep(0.2)
    return fr, _flow_process(pool["worker"], fr.id)


def _kill_group(proc: psutil.Process) -> None:
    """SIGKILL a flow process and its FMU workers (it runs in a session of its own)."""
    os.killpg(proc.pid, signal.SIGKILL)


def _caught_up(pool, run_id, out: Path, friction: float, *, wait_s: float = WAIT_S):
    """Wait for the run to complete, with the edited friction published; the run and its state names."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        fr = _api(lambda c: c.read_flow_run(run_id))
        if fr.state is not None and fr.state.type.value == "COMPLETED":
            break
        time.sleep(1)
    history = _api(lambda c: c.read_flow_run_states(run_id))
    states = [(s.name, s.message) for s in history]
    assert fr.state is not None and fr.state.type.value == "COMPLETED", (states, pool["log"].read_text()[-4000:])
    doc = json.loads((out / "f3-ref" / "parameters.json").read_text())
    assert doc["vehicle_inputs"]["front.brake_pad_friction"]["value"] == friction
    return fr, states


def _crashed_then_rerun_once(fr, states) -> list:
    """Crashed in the first attempt, then one more attempt that completed; the Crashed states' messages.

    (Prefect 3.9's worker and its runner may both report the killed process: two Crashed states
    of the first attempt, each answered by the rerun automation before the one rerun starts.)
    """
    names = [n for n, _ in states]
    assert names.count("Running") == 2 and fr.run_count == 2, states
    second = len(names) - 1 - names[::-1].index("Running")
    crashed = [m for n, m in states[:second] if n == "Crashed"]
    assert crashed and "Crashed" not in names[second:], states
    return crashed


def test_flow_process_killed_is_rerun_once(pool):
    _edit_friction(pool["car"], "0.5")
    out = pool["root"] / "out-flow"
    fr, flow = _start_and_reach_a_stage(pool, out)
    _kill_group(flow)
    fr, states = _caught_up(pool, fr.id, out, 0.5)
    _crashed_then_rerun_once(fr, states)


def test_worker_killed_and_restarted(pool):
    _edit_friction(pool["car"], "0.55")
    out = pool["root"] / "out-worker"
    fr, _flow = _start_and_reach_a_stage(pool, out)
    os.kill(pool["worker"].pid, signal.SIGKILL)
    pool["worker"].wait(10)
    processes.untrack(pool["worker"])
    pool["worker"] = _start_worker(pool["log"])  # systemd's Restart=always
    _caught_up(pool, fr.id, out, 0.55)


def test_worker_and_flow_killed_zombie_is_crashed_and_rerun(pool):
    _edit_friction(pool["car"], "0.6")
    out = pool["root"] / "out-both"
    fr, flow = _start_and_reach_a_stage(pool, out)
    os.kill(pool["worker"].pid, signal.SIGKILL)
    _kill_group(flow)
    pool["worker"].wait(10)
    processes.untrack(pool["worker"])
    assert _api(lambda c: c.read_flow_run(fr.id)).state.name == "Running"  # a zombie: nobody reports it
    pool["worker"] = _start_worker(pool["log"])
    fr, states = _caught_up(pool, fr.id, out, 0.6)
    crashed = _crashed_then_rerun_once(fr, states)
    assert "no heartbeat" in (crashed[0] or ""), states  # the zombie automation's message
