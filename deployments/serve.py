"""Serve the carparam deployments from one process (no work pool needed).

    python -m deployments.serve [--car data/cars/f3-ref ...] [--out out] [--cron "0 2 * * *"] [--timezone UTC]
    make serve

Without ``--car`` the cars (and ``out``, ``cron``, ``timezone``) come from the serve configuration
``deployments/serve.toml`` (default: every car under ``data/cars/``), one nightly schedule per car.

Three deployments of the ``full-car`` flow:

* ``full-car/full-car``: on demand (UI "Run" button or ``prefect deployment run full-car/full-car
  -p car=data/cars/my-car``); parameters ``car``, ``out``, ``n_jobs``, ``dask_address``.
* ``full-car/nightly``: a cron schedule (default nightly, 02:00) per ``--car``; thanks to the content
  cache a rerun with nothing changed takes seconds.
* ``full-car/on-change``: a trigger on the watcher's ``carparam.car.changed`` event
  (``python -m deployments.watch``), run with the changed car's folder as ``car``.

Relative ``--car`` / ``--out`` paths are made absolute here (runs do not depend on a working folder).
Stop with SIGINT or SIGTERM: the runner pauses the nightly schedule while it is down (``paused=False``
re-activates it at the next start) and cancels the runs it had started.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("PREFECT_HOME", str(REPO / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")

__all__ = ["DEFAULTS", "build_deployments", "main"]

#: serving settings (one place)
DEFAULTS: dict[str, Any] = {
    "car": "data/cars/f3-ref",
    "out": "out",
    "cron": "0 2 * * *",
    "timezone": "UTC",
    "limit": 1,  # runs at a time (runs of one car share an output folder)
    "poll_s": 5.0,  # how often the runner asks the server for scheduled runs
    "event": "carparam.car.changed",
}

TAGS = ["carparam"]

from deployments.files import DEFAULTS as FILES  # noqa: E402


def build_deployments(
    *,
    cars: list[str],
    out: str,
    cron: str = DEFAULTS["cron"],
    timezone: str = DEFAULTS["timezone"],
    n_jobs: int = 2,
    trigger: bool = True,
) -> list:
    """The RunnerDeployments served: ``full-car``, ``nightly`` (one cron schedule per car), ``on-change``."""
    from prefect.events import DeploymentEventTrigger
    from prefect.schedules import Schedule

    from flows.full_car import full_car

    cars = [str(Path(c).resolve()) for c in cars]
    out = str(Path(out).resolve())
    base = {"car": cars[0], "out": out, "n_jobs": n_jobs}
    deps = [
        full_car.to_deployment(
            name="full-car",
            parameters=base,
            tags=TAGS,
            description="Derive the parameters of one car on demand (set `car` to its folder).",
        ),
        full_car.to_deployment(
            name="nightly",
            parameters=base,
            tags=TAGS,
            paused=False,
            schedules=[
                Schedule(cron=cron, timezone=timezone, parameters={"car": c}, slug=f"nightly-{Path(c).name}")
                for c in cars
            ],
            description=f"Scheduled rerun ({cron}, {timezone}) of every served car; cached stages cost nothing.",
        ),
    ]
    if trigger:
        deps.append(
            full_car.to_deployment(
                name="on-change",
                parameters=base,
                tags=TAGS,
                triggers=[
                    DeploymentEventTrigger(
                        name="carparam car content changed",
                        expect={DEFAULTS["event"]},
                        match={"prefect.resource.id": "carparam.car.*"},
                        parameters={"car": "{{ event.resource['carparam.car-dir'] }}"},
                    )
                ],
                description="Started by the watcher's carparam.car.changed event, with the changed car as `car`.",
            )
        )
    return deps


def _parser() -> argparse.ArgumentParser:
    """The command line of ``python -m deployments.serve``."""
    ap = argparse.ArgumentParser(prog="python -m deployments.serve", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--car",
        action="append",
        default=None,
        help="car folder (repeatable; the first is the default of full-car; default: the cars of "
        "deployments/serve.toml)",
    )
    ap.add_argument("--config", default=None, help="serve configuration (default: deployments/serve.toml)")
    ap.add_argument("--out", default=None, help="output root (default: the configuration's, out)")
    ap.add_argument("--cron", default=None, help="nightly schedule (default: the configuration's, '0 2 * * *')")
    ap.add_argument("--timezone", default=None, help="schedule time zone (default: the configuration's, UTC)")
    ap.add_argument("--jobs", type=int, default=2, help="n_jobs default of the runs (default: %(default)s)")
    ap.add_argument("--limit", type=int, default=DEFAULTS["limit"], help="flow runs at a time (default: %(default)s)")
    ap.add_argument(
        "--poll",
        type=float,
        default=DEFAULTS["poll_s"],
        help="seconds between queries for scheduled runs (default: %(default)s)",
    )
    ap.add_argument("--no-trigger", action="store_true", help="do not serve the on-change deployment")
    ap.add_argument(
        "--files-host",
        default=FILES["host"],
        help="address of the output file server, which UI links point at (default: %(default)s)",
    )
    ap.add_argument(
        "--files-port",
        type=int,
        default=FILES["port"],
        help="port of the output file server; 0 = none, links are file:// (default: %(default)s)",
    )
    return ap


def _checked_cars(args) -> list[str] | int:
    """The car folders to serve, ``args`` completed from the serve configuration; an exit code on an error."""
    from carparam.errors import CarparamError
    from deployments.config import read_serve_config

    try:
        cfg = read_serve_config(args.config)
    except CarparamError as exc:
        print(f"carparam serve: error: {exc}", file=sys.stderr)
        return 2
    cars = args.car or [str(c) for c in cfg["cars"]]
    args.out = args.out or str(cfg["out"])
    args.cron = args.cron or cfg["cron"]
    args.timezone = args.timezone or cfg["timezone"]
    missing = [c for c in cars if not (Path(c) / "car.toml").is_file()]
    if missing:
        print(f"carparam serve: error: no car.toml in {', '.join(missing)}; expected car folders", file=sys.stderr)
        return 2
    if not os.environ.get("PREFECT_API_URL"):
        print("carparam serve: error: PREFECT_API_URL is not set (start a server: make server)", file=sys.stderr)
        return 2
    return cars


def _start_file_server(args):
    """The output file server (``--files-port``; None for 0), started; an exit code when it cannot bind."""
    files = None
    if args.files_port:
        from deployments.files import FileServer

        try:
            files = FileServer(args.out, args.files_host, args.files_port).start()
        except OSError as exc:
            print(
                f"carparam serve: error: output file server cannot bind {args.files_host}:{args.files_port}: "
                f"{exc} (another --files-port, or 0 for none)",
                file=sys.stderr,
            )
            return 2
        os.environ.update(files.environment())  # inherited by the flow-run processes: links use this address
        print(f"output files served at {files.base_url} (root {files.root})", flush=True)
    return files


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    cars = _checked_cars(args)
    if isinstance(cars, int):
        return cars
    from deployments.server import talking_to
    from deployments.setup_kind import EXIT_OTHER, other_setup_message

    print(f"carparam serve: {talking_to()}", flush=True)
    other = other_setup_message("serve")  # never take over the worker set-up's deployments
    if other:
        print(f"carparam serve: error: {other}", file=sys.stderr)
        return EXIT_OTHER
    files = _start_file_server(args)
    if isinstance(files, int):
        return files
    from prefect import serve

    deps = build_deployments(
        cars=cars, out=args.out, cron=args.cron, timezone=args.timezone, n_jobs=args.jobs, trigger=not args.no_trigger
    )
    try:
        serve(*deps, limit=args.limit, query_seconds=args.poll)
    finally:
        if files is not None:
            files.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
