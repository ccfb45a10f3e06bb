"""Serve the output root over HTTP (read-only), so links in the Prefect UI open on any machine.

    python -m deployments.files [--root out] [--host 127.0.0.1] [--port 4280]

Bound to 127.0.0.1 by default: a colleague opens the links through a forwarded port
(``ssh -L 4280:127.0.0.1:4280 server``), or the service binds another address on purpose (``--host``).
``make serve`` starts this server inside its process; as a service it runs beside the worker, whose runs
then need ``CARPARAM_LINKS_BASE_URL`` and ``CARPARAM_LINKS_ROOT`` (see :mod:`carparam.runs.links` and
``docs/operations.md``). Only GET and HEAD are answered; nothing outside the root is served.
"""

from __future__ import annotations

import argparse
import functools
import http.server
import signal
import sys
import threading
from pathlib import Path
from typing import Any, cast

from carparam.runs.links import ENV_BASE_URL, ENV_ROOT

__all__ = ["DEFAULTS", "FileServer", "main"]

#: file server settings (one place)
DEFAULTS: dict[str, Any] = {"host": "127.0.0.1", "port": 4280}


class _Handler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):  # quiet: one line per request would flood the serve log
        pass


class FileServer:
    """A threaded read-only HTTP server of one folder; ``start()`` / ``stop()``."""

    def __init__(self, root: str | Path, host: str = DEFAULTS["host"], port: int = DEFAULTS["port"]):
        self.root = Path(root).resolve()
        self.root.mkdir(parents=True, exist_ok=True)
        handler = functools.partial(_Handler, directory=str(self.root))
        self.httpd = http.server.ThreadingHTTPServer((host, port), handler)
        self.httpd.daemon_threads = True
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="carparam-files", daemon=True)

    @property
    def base_url(self) -> str:
        host, port = cast("tuple[str, int]", self.httpd.server_address[:2])  # an AF_INET server
        return f"http://{host}:{port}/"

    def environment(self) -> dict:
        """The variables runs need for their links to point here."""
        return {ENV_BASE_URL: self.base_url, ENV_ROOT: str(self.root)}

    def start(self) -> FileServer:
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self._thread.join(timeout_s)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m deployments.files", description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="out", help="folder to serve (default: %(default)s)")
    ap.add_argument("--host", default=DEFAULTS["host"], help="address to bind (default: %(default)s)")
    ap.add_argument("--port", type=int, default=DEFAULTS["port"], help="port (default: %(default)s)")
    args = ap.parse_args(argv)
    try:
        srv = FileServer(args.root, args.host, args.port)
    except OSError as exc:
        print(f"carparam files: error: cannot bind {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    srv.start()
    print(f"serving {srv.root} at {srv.base_url}", flush=True)
    stop.wait()
    srv.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
