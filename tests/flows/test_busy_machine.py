"""A busy machine is not an error: the full-car command says it waits for its temporary server, and a
server it cannot start or reach is one ``carparam: error:`` line naming the server, its address and
what to do (no traceback, no server left running)."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FLOW = [sys.executable, "-m", "flows.full_car", "--car", str(REPO / "data" / "cars" / "f3-ref"), "--stage", "braking"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(tmp_path: Path, **env) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if k not in ("PREFECT_API_URL", "PREFECT_UI_API_URL")}
    e.update(PREFECT_HOME=str(tmp_path / "home"), PREFECT_PORT=str(_free_port()), **env)
    return subprocess.run(
        [*FLOW, "--out", str(tmp_path / "out")], cwd=REPO, env=e, capture_output=True, text=True, timeout=300
    )


def _servers_on(port: str) -> list[str]:
    """Command lines of the processes still running ``prefect server start`` on that port."""
    out = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    return [line for line in out.splitlines() if "server start" in line and f"--port {port}" in line]


def test_a_temporary_server_too_slow_to_start_is_one_error_line(tmp_path):
    # a start the machine cannot finish in time (1 s: less than the server's own start), as on a loaded machine
    res = _run(tmp_path, PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS="1")
    assert res.returncode == 1
    assert re.match(
        r"starting the temporary Prefect server on 127\.0\.0\.1:(\d+) \(waiting up to 1 s; machine load ", res.stdout
    ), res.stdout
    started = re.match(r".*127\.0\.0\.1:(\d+)", res.stdout)
    assert started is not None, res.stdout
    port = started.group(1)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith(
        f"carparam: error: the temporary Prefect server on 127.0.0.1:{port} did not answer within 1 s (machine load"
    )
    assert "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS=600" in lines[0] and "make server" in lines[0]
    assert not (tmp_path / "out" / "f3-ref" / "parameters.json").exists()
    assert _servers_on(port) == []  # the server that was still starting is stopped


def test_a_given_server_that_does_not_answer_is_one_error_line(tmp_path):
    port = _free_port()  # nothing listens there
    res = _run(tmp_path, PREFECT_API_URL=f"http://127.0.0.1:{port}/api")
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert lines == [
        f"carparam: error: the Prefect server at http://127.0.0.1:{port}/api (PREFECT_API_URL) does not answer "
        + lines[0].split("does not answer ", 1)[1]
    ]
    assert "start it (make server PREFECT_PORT=<its port>), or unset PREFECT_API_URL" in lines[0]
