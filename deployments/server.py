"""Start (if none answers) or stop this project's Prefect server on 127.0.0.1 (SQLite under PREFECT_HOME).

    python -m deployments.server ensure [--port 4200]
    python -m deployments.server stop   [--port 4200]
    python -m deployments.server status [--port 4200]

Server identity: a server started here gets a marker, the Prefect variable ``carparam-server`` whose value
names this project's PREFECT_HOME (where its database lives). ``ensure`` accepts a healthy server on the
port only when it carries this project's marker; a server without it (a colleague's, another project's)
is refused with exit status 3 and a message saying what to do, so runs are never sent to someone else's
server. :func:`configure_plain_run` is what the plain flow command (``python -m flows.full_car`` without
``PREFECT_API_URL``) uses: this project's server when it is up, otherwise a temporary server with its own
database (``$PREFECT_HOME/plain-runs.db``, never the SQLite file a persistent server is using).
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
from typing import Any

from carparam.errors import CarparamError

REPO = Path(__file__).resolve().parents[1]

#: server settings (one place)
DEFAULTS: dict[str, Any] = {
    "port": 4200,
    "marker_variable": "carparam-server",  # Prefect variable holding the project marker
    "http_timeout_s": 2.0,
    # a temporary server creates its database first (migrations): Prefect's 20 s default is too short on a
    # loaded 2-core machine (measured: timed out at load 6)
    "temporary_startup_timeout_s": 180,
    "plain_run_db": "plain-runs.db",  # database of the plain flow command's temporary servers, in PREFECT_HOME
    "wait_report_s": 15.0,  # a waiting command says so this often [s]
}

#: exit status of ``ensure`` when a server that is not this project's holds the port
EXIT_FOREIGN = 3


def _home() -> Path:
    return Path(os.environ.get("PREFECT_HOME", REPO / ".prefect")).resolve()


def project_marker() -> str:
    """This project's marker: ``carparam:<resolved PREFECT_HOME>`` (the home holds the server's database)."""
    return f"carparam:{_home()}"


def _request(url: str, *, method: str = "GET", body: dict | None = None, timeout: float = DEFAULTS["http_timeout_s"]):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=timeout) as r:
        return json.loads(r.read() or b"null")


def read_marker(port: int, host: str = "127.0.0.1") -> str | None:
    """The ``carparam-server`` marker of the server on host:port, or None when it has none (or no API)."""
    try:
        var = _request(f"http://{host}:{port}/api/variables/name/{DEFAULTS['marker_variable']}")
    except (OSError, ValueError):
        return None
    return var.get("value") if isinstance(var, dict) else None


def write_marker(port: int, host: str = "127.0.0.1") -> None:
    """Mark the server on host:port as this project's (creates the ``carparam-server`` variable)."""
    if read_marker(port, host) is not None:
        return
    _request(
        f"http://{host}:{port}/api/variables/",
        method="POST",
        body={"name": DEFAULTS["marker_variable"], "value": project_marker(), "tags": ["carparam"]},
    )


def _started_here(port: int) -> bool:
    """True when this PREFECT_HOME's pid file names a live process (a server started by an older carparam)."""
    try:
        os.kill(int((_home() / f"server-{port}.pid").read_text()), 0)
        return True
    except (OSError, ValueError):
        return False


def is_ours(port: int, host: str = "127.0.0.1") -> bool:
    """True when a healthy server on host:port carries this project's marker."""
    return healthy(port, host) and read_marker(port, host) == project_marker()


def foreign_message(port: int, host: str = "127.0.0.1") -> str:
    marker = read_marker(port, host)
    whose = "no carparam marker" if marker is None else f"the marker {marker!r}"
    return (
        f"a Prefect server on {host}:{port} is not this project's ({whose}; this project's is "
        f"{project_marker()!r}). Runs are not sent there. Use another port (make server PREFECT_PORT=4300, "
        f"or --port), or ask its owner to stop it; to use that server on purpose, set PREFECT_API_URL="
        f"http://{host}:{port}/api yourself."
    )


def configure_plain_run(port: int | None = None, environ=os.environ) -> str:
    """Choose the server of a plain flow command (call before prefect is imported).

    * ``PREFECT_API_URL`` set: left alone (``"given"``);
    * this project's server up on ``port`` (default ``$PREFECT_PORT`` or 4200): ``PREFECT_API_URL``
      points at it (``"project"``);
    * otherwise: no API URL; the command starts a temporary server (:func:`start_temporary`: it says
      it waits, and waits :func:`startup_timeout_s`), here with its own SQLite database
      ``$PREFECT_HOME/plain-runs.db`` (``PREFECT_SERVER_DATABASE_CONNECTION_URL``), never the file a
      persistent server of this PREFECT_HOME uses (``prefect.db``, or the one its settings name);
      kept between commands, so only the first one pays for creating it (``"temporary"``).

    Returns
    -------
    str
        ``"given"``, ``"project"`` or ``"temporary"``.
    """
    if environ.get("PREFECT_API_URL"):
        return "given"
    port = int(port or environ.get("PREFECT_PORT") or DEFAULTS["port"])
    if is_ours(port):
        environ["PREFECT_API_URL"] = f"http://127.0.0.1:{port}/api"
        return "project"
    home = Path(environ.get("PREFECT_HOME") or _home()).resolve()
    home.mkdir(parents=True, exist_ok=True)
    environ["PREFECT_SERVER_DATABASE_CONNECTION_URL"] = f"sqlite+aiosqlite:///{home / DEFAULTS['plain_run_db']}"
    environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", str(DEFAULTS["temporary_startup_timeout_s"]))
    return "temporary"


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
    env.update(server_environment(port, host))  # the UI reads this server's API, never a default port's
    log = log or home / f"server-{port}.log"
    prefect = Path(sys.executable).with_name("prefect")
    cmd = [str(prefect) if prefect.exists() else "prefect", "server", "start", "--host", host, "--port", str(port)]
    with open(log, "ab") as out:
        proc = subprocess.Popen(
            cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, start_new_session=True
        )
    (home / f"server-{port}.pid").write_text(str(proc.pid))
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if healthy(port, host):
            try:
                write_marker(port, host)
            except BaseException:  # a server nobody will own: stop it before the error goes up
                proc.terminate()
                raise
            return proc
        if proc.poll() is not None:
            raise RuntimeError(f"prefect server exited with {proc.returncode}; see {log}")
        time.sleep(0.5)
    proc.terminate()
    raise RuntimeError(f"prefect server not healthy on {host}:{port} after {wait_s:g} s; see {log}")


def api_url(port: int, host: str = "127.0.0.1") -> str:
    """The API address of the server on host:port."""
    return f"http://{host}:{port}/api"


def server_environment(port: int, host: str = "127.0.0.1") -> dict[str, str]:
    """The settings a server started on host:port gets: its own API address, for itself and for its UI.

    Without ``PREFECT_UI_API_URL`` (and the API host / port settings) Prefect's UI takes its API
    address from ``PREFECT_API_URL`` or the default port 4200: a server started on another port
    would show, and act on, whatever server answers there.
    """
    url = api_url(port, host)
    return {
        "PREFECT_API_URL": url,
        "PREFECT_UI_API_URL": url,
        "PREFECT_SERVER_API_HOST": host,
        "PREFECT_SERVER_API_PORT": str(port),
    }


def ui_api_url(port: int, host: str = "127.0.0.1") -> str | None:
    """The API address the UI of the server on host:port uses (its ``/ui-settings``), or None."""
    try:
        settings = _request(f"http://{host}:{port}/ui-settings")
    except (OSError, ValueError):
        return None
    return settings.get("api_url") if isinstance(settings, dict) else None


def describe(port: int, host: str = "127.0.0.1") -> str:
    """Which server this is, for every command's first line: address, whose, and what its UI reads."""
    if not healthy(port, host):
        return f"Prefect server {api_url(port, host)} (not answering)"
    ours = read_marker(port, host) == project_marker()
    whose = f"this project's, PREFECT_HOME={_home()}" if ours else "NOT this project's"
    ui = ui_api_url(port, host)
    ui_text = "" if ui in (None, api_url(port, host)) else f"; WARNING: its UI acts on {ui}, another server"
    return f"Prefect server {api_url(port, host)} ({whose}; UI http://{host}:{port}){ui_text}"


def describe_url(url: str) -> str:
    """:func:`describe` of the server a ``PREFECT_API_URL`` names (any other address: the address as is)."""
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    if parts.scheme == "http" and parts.hostname and parts.port and parts.path.rstrip("/") == "/api":
        return describe(parts.port, parts.hostname)
    return f"Prefect server {url}"


def talking_to(environ=os.environ) -> str:
    """The line a command prints first: the server it talks to (``PREFECT_API_URL``), or a temporary one."""
    url = environ.get("PREFECT_API_URL")
    if url:
        return f"talking to {describe_url(url)}"
    db = environ.get("PREFECT_SERVER_DATABASE_CONNECTION_URL", "").removeprefix("sqlite+aiosqlite:///")
    return (
        "talking to a temporary Prefect server started for this command"
        + (f" (database {db})" if db else "")
        + f"; its UI goes with it: for a standing one, make server and PREFECT_API_URL={api_url(DEFAULTS['port'])}"
    )


class ServerUnavailable(CarparamError, RuntimeError):
    """A Prefect server a command needs could not be started or reached (which one, where, what to do)."""


def _free_port(host: str = "127.0.0.1") -> int:
    import socket

    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def _load() -> str:
    try:
        return f"machine load {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    except OSError:  # pragma: no cover - no load average on this platform
        return "machine load unknown"


def startup_timeout_s(environ=os.environ) -> float:
    """How long a temporary server may take to answer [s]: ``PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS``."""
    raw = environ.get("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS") or DEFAULTS["temporary_startup_timeout_s"]
    try:
        return float(raw)
    except ValueError:
        raise ServerUnavailable(
            f"PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS = {raw!r}; expected a number of seconds"
        ) from None


def start_temporary(environ=os.environ, *, say=print) -> tuple[subprocess.Popen, str]:
    """Start a temporary server for one command on a free port; wait for it, saying so; ``(process, API URL)``.

    Its database is the one :func:`configure_plain_run` chose (``PREFECT_SERVER_DATABASE_CONNECTION_URL``).
    The wait is :func:`startup_timeout_s` (180 s by default: the first start creates the database, tens
    of seconds on a loaded machine); every ``DEFAULTS["wait_report_s"]`` a line says it still waits.

    Raises
    ------
    ServerUnavailable
        It exited or did not answer in time: the address, its log, the load and what to do.
    """
    port, wait_s = _free_port(), startup_timeout_s(environ)
    home = Path(environ.get("PREFECT_HOME") or _home()).resolve()
    (home / "logs").mkdir(parents=True, exist_ok=True)
    log = home / "logs" / "temporary-server.log"
    env = dict(environ, PREFECT_SERVER_ANALYTICS_ENABLED="false", **server_environment(port))
    prefect = Path(sys.executable).with_name("prefect")
    cmd = [
        str(prefect) if prefect.exists() else "prefect",
        "server",
        "start",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
    ]
    with open(log, "ab") as out:
        proc = subprocess.Popen(
            cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, start_new_session=True
        )
    what = f"the temporary Prefect server on 127.0.0.1:{port}"
    say(f"starting {what} (waiting up to {wait_s:g} s; {_load()})", flush=True)
    t0 = time.monotonic()
    next_report = t0 + DEFAULTS["wait_report_s"]
    while not healthy(port, timeout=DEFAULTS["http_timeout_s"]):
        now = time.monotonic()
        if proc.poll() is not None or now - t0 > wait_s:
            why = (
                f"exited with status {proc.returncode}"
                if proc.poll() is not None
                else f"did not answer within {wait_s:g} s ({_load()})"
            )
            stop_process(proc)
            raise ServerUnavailable(
                f"{what} {why}; its log: {log}. Rerun when the machine is less busy, allow longer with "
                "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS=600, or start a standing server once "
                f"(make server) and rerun with PREFECT_API_URL={api_url(DEFAULTS['port'])}"
            )
        if now >= next_report:
            say(f"still waiting for {what}: {now - t0:.0f} s of at most {wait_s:g} s ({_load()})", flush=True)
            next_report = now + DEFAULTS["wait_report_s"]
        time.sleep(0.5)
    return proc, api_url(port)


def stop_process(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """Stop a server started here (its whole process group): SIGTERM, then SIGKILL after ``grace_s``."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=grace_s)
            return
        except subprocess.TimeoutExpired:
            continue


def check_reachable(url: str, *, attempts: int = 3) -> None:
    """Raise :class:`ServerUnavailable` unless the server ``PREFECT_API_URL`` names answers (a busy one: retried)."""
    for k in range(attempts):
        try:
            with urllib.request.urlopen(url.rstrip("/") + "/health", timeout=10.0) as r:
                if r.status == 200:
                    return
        except (OSError, ValueError):
            pass
        time.sleep(1.0 + k)
    raise ServerUnavailable(
        f"the Prefect server at {url} (PREFECT_API_URL) does not answer ({_load()}); start it "
        "(make server PREFECT_PORT=<its port>), or unset PREFECT_API_URL to run with a temporary server"
    )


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
    ap.add_argument("--port", type=int, default=DEFAULTS["port"])
    args = ap.parse_args(argv)
    if args.action == "status":
        print(
            f"up: {describe(args.port)}" if healthy(args.port) else f"down: no Prefect server on 127.0.0.1:{args.port}"
        )
        return 0
    if args.action == "stop":
        print("stopped" if stop(args.port) else "no server started by carparam on that port")
        return 0
    if healthy(args.port):
        if read_marker(args.port) is None and _started_here(args.port):
            write_marker(args.port)  # started from this home before markers existed
        if read_marker(args.port) != project_marker():
            print(f"carparam server: error: {foreign_message(args.port)}", file=sys.stderr)
            return EXIT_FOREIGN
        print(f"already up: {describe(args.port)}")
        ui = ui_api_url(args.port)
        if ui is not None and ui != api_url(args.port):
            print(
                f"carparam server: warning: the UI of this server acts on {ui}, not on itself (started "
                "without PREFECT_UI_API_URL); restart it: make stop-server && make server "
                f"PREFECT_PORT={args.port}",
                file=sys.stderr,
            )
        return 0
    try:
        start(args.port)
    except RuntimeError as exc:
        print(f"carparam server: error: {exc}", file=sys.stderr)
        return 1
    print(f"started: {describe(args.port)} (stop: make stop-server PREFECT_PORT={args.port})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
