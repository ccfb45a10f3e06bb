"""SIGTERM stops a worker taking new runs at once (``python -m deployments.worker``): a run it has taken
finishes, a run created after the signal stays Scheduled, and the worker exits."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from uuid import UUID

import pytest

from tests import processes

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
POOL = "worker-stop-test"


def _state(client, run_id) -> str:
    return client.read_flow_run(run_id).state.type.value


def _wait_for(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, what
        time.sleep(0.5)


def test_sigterm_stops_taking_runs_at_once(prefect_server, tmp_path):
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.actions import WorkPoolCreate
    from prefect.deployments.runner import RunnerDeployment

    from tests.flows.sample_flows import sleepy

    with get_client(sync_client=True) as client:
        client.create_work_pool(WorkPoolCreate(name=POOL, type="process"), overwrite=True)
        deployment = sleepy.to_deployment(name="sleepy", job_variables={"working_dir": str(REPO)})
        assert isinstance(deployment, RunnerDeployment)  # the sync call of a sync/async method
        dep = deployment.apply(work_pool_name=POOL)
        assert isinstance(dep, UUID)
        env = dict(os.environ, PREFECT_WORKER_QUERY_SECONDS="1", PREFECT_WORKER_PREFETCH_SECONDS="0")
        log = open(tmp_path / "worker.log", "w")
        proc = processes.track(
            subprocess.Popen(
                [sys.executable, "-m", "deployments.worker", "--pool", POOL, "--limit", "1"],
                cwd=REPO,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            ),
            "worker",
        )
        try:
            first = client.create_flow_run_from_deployment(dep, parameters={"seconds": 6.0}).id
            _wait_for(lambda: _state(client, first) in ("PENDING", "RUNNING"), 120, "the worker took no run")
            proc.send_signal(signal.SIGTERM)
            t_signal = time.monotonic()
            second = client.create_flow_run_from_deployment(dep).id
            proc.wait(timeout=90)  # the run in progress finishes, then the worker exits
            assert proc.returncode == 0, (tmp_path / "worker.log").read_text()[-3000:]
            assert _state(client, first) == "COMPLETED"
            assert time.monotonic() - t_signal > 3  # it waited for the run in progress
            assert _state(client, second) == "SCHEDULED"  # never taken, though the worker polled on for seconds
            text = (tmp_path / "worker.log").read_text()
            assert "carparam worker: SIGTERM: taking no new runs; 1 in progress finish first" in text, text[-3000:]
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            processes.untrack(proc)
