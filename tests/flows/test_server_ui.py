"""A team server cannot act on someone else's: two project servers on two ports (two PREFECT_HOMEs,
as two colleagues' would be), each UI wired to its own API; ``ensure`` says which server it is."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest

from tests import processes

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
PORTS = (4351, 4352)


def _ensure(home: Path, port: int) -> subprocess.CompletedProcess:
    env = dict(os.environ, PREFECT_HOME=str(home))
    env.pop("PREFECT_API_URL", None)  # as a shell without it (the test session sets its own)
    env.pop("PREFECT_UI_API_URL", None)
    return subprocess.run(
        [sys.executable, "-m", "deployments.server", "ensure", "--port", str(port)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _ui_settings(port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/ui-settings", timeout=10) as r:
        return json.loads(r.read())


def test_each_servers_ui_reads_its_own_api(tmp_path):
    homes = [tmp_path / "alice", tmp_path / "bob"]
    pids = []
    try:
        for home, port in zip(homes, PORTS):
            res = _ensure(home, port)
            assert res.returncode == 0, res.stderr
            pid = int((home / f"server-{port}.pid").read_text())
            pids.append(pid)
            processes.track_group(pid, "prefect server")  # its own group: stopped on SIGTERM / SIGINT too
            assert res.stdout.startswith(
                f"started: Prefect server http://127.0.0.1:{port}/api (this project's, PREFECT_HOME={home.resolve()}; "
                f"UI http://127.0.0.1:{port})"
            ), res.stdout
        for port in PORTS:
            assert _ui_settings(port)["api_url"] == f"http://127.0.0.1:{port}/api"
        # ensure again: says which server it found, whose it is, and that its UI reads itself
        again = _ensure(homes[0], PORTS[0])
        assert again.returncode == 0 and again.stdout.startswith(
            f"already up: Prefect server http://127.0.0.1:{PORTS[0]}/api (this project's"
        )
        assert "WARNING" not in again.stdout and again.stderr == ""
        # alice's ensure on bob's port: refused, nothing sent there
        foreign = _ensure(homes[0], PORTS[1])
        assert foreign.returncode == 3 and "is not this project's" in foreign.stderr
    finally:
        for pid in pids:
            try:
                os.killpg(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            processes.untrack(pid)
