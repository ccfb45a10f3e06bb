"""Server identity (deployments.server): ``ensure`` refuses a server that is not this project's; the plain
flow command picks this project's server or a temporary one with its own database.

The foreign server is a real HTTP server that answers ``/api/health`` like Prefect does (a healthy
server of someone else); this project's server is the test session's real Prefect server, started by
``deployments.server.start`` and therefore marked.
"""

from __future__ import annotations

import http.server
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from deployments import server


class _Health(http.server.BaseHTTPRequestHandler):
    def do_GET(self):  # noqa: N802 - http.server API
        if self.path == "/api/health":
            body, code = b"true", 200
        else:
            body, code = b'{"detail":"Not Found"}', 404
        self.send_response(code)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass


@pytest.fixture
def foreign_server():
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Health)
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    try:
        yield httpd.server_address[1]
    finally:
        httpd.shutdown()
        httpd.server_close()
        t.join(10)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ensure_refuses_a_foreign_server(foreign_server, repo_root):
    proc = subprocess.run(
        [sys.executable, "-m", "deployments.server", "ensure", "--port", str(foreign_server)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=repo_root,
    )
    assert proc.returncode == server.EXIT_FOREIGN, proc.stdout + proc.stderr
    assert f"a Prefect server on 127.0.0.1:{foreign_server} is not this project's (no carparam marker" in proc.stderr
    assert "Use another port" in proc.stderr and "Traceback" not in proc.stderr
    assert not server.is_ours(foreign_server)


@pytest.mark.slow
def test_ensure_accepts_this_projects_marked_server(prefect_server, repo_root):
    port = int(prefect_server.rsplit(":", 1)[1].split("/")[0])
    assert server.read_marker(port) == server.project_marker()
    proc = subprocess.run(
        [sys.executable, "-m", "deployments.server", "ensure", "--port", str(port)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=repo_root,
    )
    assert proc.returncode == 0 and "already up" in proc.stdout, proc.stderr
    env = {"PREFECT_PORT": str(port)}
    assert server.configure_plain_run(environ=env) == "project"
    assert env["PREFECT_API_URL"] == f"http://127.0.0.1:{port}/api"


def test_plain_run_without_project_server_gets_its_own_database(foreign_server):
    given = {"PREFECT_API_URL": "http://example.invalid/api"}
    assert server.configure_plain_run(environ=given) == "given" and set(given) == {"PREFECT_API_URL"}
    for port in (foreign_server, _free_port()):  # a foreign server, or none: never used
        env: dict[str, str] = {}
        assert server.configure_plain_run(port, environ=env) == "temporary"
        assert "PREFECT_API_URL" not in env
        url = env["PREFECT_SERVER_DATABASE_CONNECTION_URL"]
        db = Path(url.removeprefix("sqlite+aiosqlite:///"))
        # its own file, not the persistent server's prefect.db of this PREFECT_HOME
        assert db == Path(os.environ["PREFECT_HOME"]).resolve() / "plain-runs.db" and db.parent.is_dir()
