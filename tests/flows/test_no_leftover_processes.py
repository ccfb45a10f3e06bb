"""Test processes never outlive the tests: SIGTERM or SIGINT to pytest stops the Prefect server and
the Dask scheduler and workers its fixtures started."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
WAITER = REPO / "tests" / "resources" / "signals" / "wait_for_signal.py"


def _alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_pytest_stops_its_server_and_cluster(tmp_path, signum):
    ready = tmp_path / "ready.json"
    env = dict(os.environ, CARPARAM_TEST_READY=str(ready))
    for k in ("PREFECT_HOME", "PREFECT_API_URL"):  # the inner session picks its own (tests/conftest.py)
        env.pop(k, None)
    proc = subprocess.Popen(
        [sys.executable, "-m", "pytest", str(WAITER), "-q", "-p", "no:cacheprovider"],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 240
        while not ready.exists():
            assert proc.poll() is None, proc.communicate()[0][-3000:]
            assert time.monotonic() < deadline, "the server and the cluster did not come up in 240 s"
            time.sleep(0.5)
        time.sleep(0.5)
        info = json.loads(ready.read_text())
        groups = info["groups"]
        assert len(groups) == 4 and all(_alive(g) for g in groups)  # server, scheduler, 2 workers
        os.kill(proc.pid, signum)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    deadline = time.monotonic() + 15
    while any(_alive(g) for g in groups) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert [g for g in groups if _alive(g)] == []
    if signum == signal.SIGTERM:
        assert proc.returncode == -signal.SIGTERM  # pytest ended as the signal ends it
