"""The team setup, end to end: a process work pool, ``deployments/prefect.yaml`` deployed to it, a real
worker subprocess and the real watcher process, against the session's real Prefect server.

One module-scoped setup (pool, deploy, worker) serves the tests, in order:

1. the deployment's parameter schema, read through the API: every parameter described;
2. a run triggered through the API completes under the worker (reduced car: static, braking, tyre,
   engine, acceleration, traction), and a car folder that does not exist fails with the message;
3. an XML edit seen by the watcher starts an ``on-change`` run under the worker;
4. schedules survive a worker outage: the worker is stopped (bounded, by signals), a short interval
   schedule falls due while no worker is up, the run waits as Scheduled/Late, and runs when a new
   worker starts.

Every wait is bounded; processes are stopped (SIGTERM, a second SIGTERM, then SIGKILL) even on failure.
Outputs go to a temporary folder (the deployments' ``out`` default is patched through the API).
"""

from __future__ import annotations

import datetime as dt
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
# a cold run of the reference car on two busy cores (a run-harness bound, not a speed target: make bench)
WAIT_S = 400
FINAL = {"COMPLETED", "FAILED", "CRASHED", "CANCELLED"}
EDIT = ('<brake_pad friction="0.45"/>', '<brake_pad friction="0.50"/>')
NAMES = ("full-car/full-car", "full-car/nightly", "full-car/on-change")
POOL = "carparam"
# experiments (and their options) left out of the reduced test car: the sweeps and the full vehicle's
# manoeuvres are tested elsewhere (the vehicle-dynamics experiment would be most of each run, and the
# tests' pad-friction edits rerun it)
DROPPED = (
    "experiments.aero_map",
    "options.aero_",
    "experiments.suspension_",
    "options.suspension",
    "experiments.vehicle_dynamics",
    "options.reference_",
)


def _api(fn):
    import anyio
    from prefect.client.orchestration import get_client

    async def go():
        async with get_client() as client:
            return await fn(client)

    return anyio.run(go)


def _env() -> dict:
    return dict(
        os.environ,
        PYTHONUNBUFFERED="1",
        PREFECT_WORKER_QUERY_SECONDS="1",
        PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]),
    )


def _prefect(*args, timeout=120) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("prefect")
    proc = subprocess.run(
        [str(exe), "--no-prompt", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO, env=_env()
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def stop_process(proc: subprocess.Popen, *, grace_s: float = 15.0) -> str:
    """SIGTERM; after ``grace_s`` a second SIGTERM (a Prefect worker needs it); after another, SIGKILL.

    Returns how it ended: ``"exited"`` (before the call), ``"first"``, ``"second"`` or ``"killed"``.
    """
    if proc.poll() is not None:
        return "exited"
    for attempt in ("first", "second"):
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            return attempt
        try:
            proc.wait(grace_s)
            return attempt
        except subprocess.TimeoutExpired:
            pass
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)
    return "killed"


def _start_worker(log: Path) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("prefect")
    f = open(log, "a")
    proc = subprocess.Popen(
        [str(exe), "worker", "start", "--pool", POOL, "--limit", "1"],
        cwd=REPO,
        env=_env(),
        stdout=f,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    f.close()
    deadline = time.monotonic() + WAIT_S
    while "started!" not in log.read_text():
        assert proc.poll() is None, log.read_text()[-3000:]
        assert time.monotonic() < deadline, log.read_text()[-3000:]
        time.sleep(0.5)
    return proc


def _wait_final(run_id, log: Path, wait_s: float = WAIT_S):
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        fr = _api(lambda c: c.read_flow_run(run_id))
        if fr.state is not None and fr.state.type.value in FINAL:
            return fr
        time.sleep(1)
    raise AssertionError(f"flow run {run_id} not finished after {wait_s} s; worker log:\n{log.read_text()[-4000:]}")


def _runs_of(dep_id):
    from prefect.client.schemas.filters import DeploymentFilter, DeploymentFilterId

    flt = DeploymentFilter(id=DeploymentFilterId(any_=[dep_id]))
    return _api(lambda c: c.read_flow_runs(deployment_filter=flt))


def _reduced_car(src: Path, dst: Path, dropped: tuple[str, ...] = DROPPED) -> Path:
    """A copy of the car folder ``src`` at ``dst`` without the car.toml tables that start with ``dropped``."""
    shutil.copytree(src, dst)
    text = (dst / "car.toml").read_text()
    blocks = re.split(r"(?m)^(?=\[)", text)
    keep = [b for b in blocks if not any(b.startswith(f"[{d}") for d in dropped)]
    (dst / "car.toml").write_text("".join(keep))
    return dst


@pytest.fixture(scope="module")
def pool(prefect_server, reference_car_built, tmp_path_factory):
    """Work pool + deployments from prefect.yaml + a worker; yields a dict of what the tests need."""
    from prefect.client.schemas.actions import DeploymentUpdate

    root = tmp_path_factory.mktemp("workpool")
    out, log = root / "out", root / "worker.log"
    car = _reduced_car(reference_car_built, root / "f3-ref")
    from prefect.client.schemas.actions import WorkPoolCreate

    _api(lambda c: c.create_work_pool(WorkPoolCreate(name=POOL, type="process")))  # = prefect work-pool create
    _prefect("deploy", "--prefect-file", "deployments/prefect.yaml", "--all", timeout=180)
    deps = {n: _api(lambda c, n=n: c.read_deployment_by_name(n)) for n in NAMES}
    try:
        for d in deps.values():
            params = {**d.parameters, "car": str(car), "out": str(out), "n_jobs": 1}
            _api(lambda c, d=d, p=params: c.update_deployment(d.id, DeploymentUpdate(parameters=p)))
        state = {"root": root, "out": out, "log": log, "car": car, "deps": deps, "worker": _start_worker(log)}
        yield state
    finally:
        if "state" in locals():
            stop_process(state["worker"])
        for d in deps.values():  # leave no deployment or trigger behind for other modules
            try:
                _api(lambda c, d=d: c.delete_deployment(d.id))
            except Exception:  # noqa: BLE001 - best effort cleanup
                pass
        try:
            _api(lambda c: c.delete_work_pool(POOL))
        except Exception:  # noqa: BLE001
            pass


def test_every_parameter_is_described_in_the_deployment_schema(pool):
    dep = _api(lambda c: c.read_deployment(pool["deps"]["full-car/full-car"].id))
    props = dep.parameter_openapi_schema["properties"]
    assert set(props) == {"car", "out", "n_jobs", "dask_address", "stages", "concurrent", "track"}
    for name, p in props.items():
        assert len(p.get("description") or "") > 20, (name, p)
    assert "relative to the project root" in props["car"]["description"]
    assert props["n_jobs"]["minimum"] == 1
    assert dep.work_pool_name == POOL
    nightly = pool["deps"]["full-car/nightly"]
    assert sorted((s.schedule.cron, (s.parameters or {}).get("car")) for s in nightly.schedules) == [
        ("0 2 * * *", "data/cars/f3-ref"),
        ("0 2 * * *", "data/cars/f3-ref-hybrid"),
    ]


def test_api_run_under_the_worker_and_a_missing_car(pool, tmp_path):
    dep = pool["deps"]["full-car/full-car"]
    fr = _api(lambda c: c.create_flow_run_from_deployment(dep.id))
    fr = _wait_final(fr.id, pool["log"])
    assert fr.state.type.value == "COMPLETED", (fr.state.message, pool["log"].read_text()[-3000:])
    doc = (pool["out"] / "f3-ref" / "parameters.json").read_text()
    assert '"max_brake_torque_front"' in doc and '"vehicle_inputs"' in doc
    missing = tmp_path / "no-such-car"
    fr = _api(lambda c: c.create_flow_run_from_deployment(dep.id, parameters={"car": str(missing)}))
    fr = _wait_final(fr.id, pool["log"])
    assert fr.state.type.value == "FAILED"
    assert f"{missing}: car folder does not exist; expected a folder with car.toml" in fr.state.message


def test_file_edit_seen_by_the_watcher_runs_under_the_worker(pool, tmp_path):
    car, log = pool["car"], tmp_path / "watch.log"
    on_change = pool["deps"]["full-car/on-change"]
    with open(log, "w") as f:
        watcher = subprocess.Popen(
            [sys.executable, "-m", "deployments.watch", str(car), "--state", str(tmp_path / "state.json")],
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=_env(),
            cwd=REPO,
        )
    try:
        deadline = time.monotonic() + WAIT_S
        while "watching 1 car(s)" not in log.read_text():
            assert watcher.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.2)
        xml = car / "vehicle.xml"
        xml.write_text(xml.read_text().replace(*EDIT, 1))
        runs: list = []
        deadline = time.monotonic() + WAIT_S
        while not runs and time.monotonic() < deadline:
            time.sleep(1)
            runs = _runs_of(on_change.id)
        assert len(runs) == 1, (runs, log.read_text())
        fr = _wait_final(runs[0].id, pool["log"])
    finally:
        ended = stop_process(watcher)
    assert ended == "first" and watcher.returncode == 0, log.read_text()  # one SIGTERM: clean exit
    assert fr.state.type.value == "COMPLETED", fr.state.message
    assert fr.parameters["car"] == str(car.resolve())
    doc = (pool["out"] / "f3-ref" / "parameters.json").read_text()
    assert '"value": 0.5' in doc  # the new friction is in the run's vehicle snapshot


def test_a_run_that_falls_due_while_no_worker_is_up_runs_when_it_returns(pool):
    from prefect.client.schemas.schedules import IntervalSchedule

    ended = stop_process(pool["worker"])
    assert ended in ("first", "second"), ended  # stopped by its signals, not killed
    dep = pool["deps"]["full-car/nightly"]
    from prefect.client.schemas.actions import DeploymentUpdate

    before = {r.id for r in _runs_of(dep.id)}
    due = dt.datetime.now(dt.UTC) + dt.timedelta(seconds=12)
    (sched,) = _api(
        lambda c: c.create_deployment_schedules(
            dep.id, [(IntervalSchedule(interval=dt.timedelta(seconds=60), anchor_date=due), True)]
        )
    )
    # the server's recent-deployments scheduler (every 5 s) looks at deployments updated lately: touch it
    current = _api(lambda c: c.read_deployment(dep.id)).parameters
    _api(lambda c: c.update_deployment(dep.id, DeploymentUpdate(parameters=current)))
    try:
        # the server's scheduler creates the run; it falls due while no worker is up, and waits
        deadline, new = time.monotonic() + 45, []
        while time.monotonic() < deadline:
            new = [
                r
                for r in _runs_of(dep.id)
                if r.id not in before and r.expected_start_time <= due + dt.timedelta(seconds=1)
            ]
            if new and dt.datetime.now(dt.UTC) > due + dt.timedelta(seconds=3):
                break
            time.sleep(1)
        assert new, "the scheduler created no run for the interval schedule"
        (run,) = new
        assert _api(lambda c: c.read_flow_run(run.id)).state.type.value == "SCHEDULED"  # waiting (Late)
        pool["worker"] = _start_worker(pool["log"])
        fr = _wait_final(run.id, pool["log"])
        assert fr.state.type.value == "COMPLETED", fr.state.message
        assert fr.start_time > due  # it ran after the worker came back
    finally:
        _api(lambda c: c.delete_deployment_schedule(dep.id, sched.id))
