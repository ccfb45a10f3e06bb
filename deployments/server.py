"""Start (if none answers) or stop a local Prefect server on 127.0.0.1 (SQLite under PREFECT_HOME).

    python -m deployments.server ensure [--port 4200]
    python -m deployments.server stop   [--port 4200]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _home() -> Path:
    return Path(os.environ.get("PREFECT_HOME", REPO / ".prefect"))


def healthy(port: int, host: str = "127.0.0.1", timeout: float = 2.0) -> bool:
    """True when a Prefect server answers /api/health on host:port."""
    try:
        with urllib.request.urlopen(f"http://{host}:{port}/api/health", timeout=timeout) as r:
            return r.status == 200 and json.loads(r.read() or b"true") is True
    except (OSError, ValueError):
        return False


def start(port: int, host: str = "127.0.0.1", wait_s: float = 90.0, log: Path | None = None) -> subprocess.Popen:
    """Start ``prefect server start`` detached; wait until it is healthy."""
    home = _home()
    home.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PREFECT_HOME=str(home), PREFECT_SERVER_ANALYTICS_ENABLED="false")
    env.pop("PREFECT_API_URL", None)
    log = log or home / f"server-{port}.log"
    prefect = Path(sys.executable).with_name("prefect")
    cmd = [str(prefect) if prefect.exists() else "prefect", "server", "start", "--host", host, "--port", str(port)]
    with open(log, "ab") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True)
    (home / f"server-{port}.pid").write_text(str(proc.pid))
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if healthy(port, host):
            return proc
        if proc.poll() is not None:
            raise RuntimeError(f"prefect server exited with {proc.returncode}; see {log}")
        time.sleep(0.5)
    proc.terminate()
    raise RuntimeError(f"prefect server not healthy on {host}:{port} after {wait_s:g} s; see {log}")


def stop(port: int) -> bool:
    pidfile = _home() / f"server-{port}.pid"
    if not pidfile.exists():
        return False
    pid = int(pidfile.read_text())
    try:
        os.killpg(pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    pidfile.unlink(missing_ok=True)
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["ensure", "stop", "status"])
    ap.add_argument("--port", type=int, default=4200)
    args = ap.parse_args(argv)
    if args.action == "status":
        print("up" if healthy(args.port) else "down")
        return 0
    if args.action == "stop":
        print("stopped" if stop(args.port) else "no server started by carparam on that port")
        return 0
    if healthy(args.port):
        print(f"Prefect server already up: http://127.0.0.1:{args.port}")
        return 0
    try:
        start(args.port)
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"Prefect server started: http://127.0.0.1:{args.port} (stop: make stop-server)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
