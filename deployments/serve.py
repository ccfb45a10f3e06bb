"""Serve the carparam deployments from one process (no work pool needed).

    python -m deployments.serve [--car data/cars/f3-ref ...] [--out out] [--cron "0 2 * * *"] [--timezone UTC]
    make serve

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

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("PREFECT_HOME", str(REPO / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")

__all__ = ["DEFAULTS", "build_deployments", "main"]

#: serving settings (one place)
DEFAULTS = {
    "car": "data/cars/f3-ref",
    "out": "out",
    "cron": "0 2 * * *",
    "timezone": "UTC",
    "limit": 1,          # runs at a time (runs of one car share an output folder)
    "poll_s": 5.0,       # how often the runner asks the server for scheduled runs
    "event": "carparam.car.changed",
}

TAGS = ["carparam"]


def build_deployments(*, cars: list[str], out: str, cron: str = DEFAULTS["cron"],
                      timezone: str = DEFAULTS["timezone"], n_jobs: int = 2, trigger: bool = True) -> list:
    """The RunnerDeployments served: ``full-car``, ``nightly`` (one cron schedule per car), ``on-change``."""
    from prefect.events import DeploymentEventTrigger
    from prefect.schedules import Schedule

    from flows.full_car import full_car

    cars = [str(Path(c).resolve()) for c in cars]
    out = str(Path(out).resolve())
    base = {"car": cars[0], "out": out, "n_jobs": n_jobs}
    deps = [
        full_car.to_deployment(name="full-car", parameters=base, tags=TAGS,
                               description="Derive the parameters of one car on demand (set `car` to its folder)."),
        full_car.to_deployment(
            name="nightly", parameters=base, tags=TAGS, paused=False,
            schedules=[Schedule(cron=cron, timezone=timezone, parameters={"car": c}, slug=f"nightly-{Path(c).name}")
                       for c in cars],
            description=f"Scheduled rerun ({cron}, {timezone}) of every served car; cached stages cost nothing."),
    ]
    if trigger:
        deps.append(full_car.to_deployment(
            name="on-change", parameters=base, tags=TAGS,
            triggers=[DeploymentEventTrigger(
                name="carparam car content changed", expect={DEFAULTS["event"]},
                match={"prefect.resource.id": "carparam.car.*"},
                parameters={"car": "{{ event.resource['carparam.car-dir'] }}"})],
            description="Started by the watcher's carparam.car.changed event, with the changed car as `car`."))
    return deps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m deployments.serve", description=__doc__.splitlines()[0])
    ap.add_argument("--car", action="append", default=None,
                    help="car folder (repeatable; the first is the default of full-car; default: %s)"
                    % DEFAULTS["car"])
    ap.add_argument("--out", default=DEFAULTS["out"], help="output root (default: %(default)s)")
    ap.add_argument("--cron", default=DEFAULTS["cron"], help="nightly schedule (default: %(default)r)")
    ap.add_argument("--timezone", default=DEFAULTS["timezone"], help="schedule time zone (default: %(default)s)")
    ap.add_argument("--jobs", type=int, default=2, help="n_jobs default of the runs (default: %(default)s)")
    ap.add_argument("--limit", type=int, default=DEFAULTS["limit"],
                    help="flow runs at a time (default: %(default)s)")
    ap.add_argument("--poll", type=float, default=DEFAULTS["poll_s"],
                    help="seconds between queries for scheduled runs (default: %(default)s)")
    ap.add_argument("--no-trigger", action="store_true", help="do not serve the on-change deployment")
    args = ap.parse_args(argv)
    cars = args.car or [DEFAULTS["car"]]
    missing = [c for c in cars if not (Path(c) / "car.toml").is_file()]
    if missing:
        print(f"carparam serve: error: no car.toml in {', '.join(missing)}; expected car folders", file=sys.stderr)
        return 2
    if not os.environ.get("PREFECT_API_URL"):
        print("carparam serve: error: PREFECT_API_URL is not set (start a server: make server)", file=sys.stderr)
        return 2
    from prefect import serve

    deps = build_deployments(cars=cars, out=args.out, cron=args.cron, timezone=args.timezone, n_jobs=args.jobs,
                             trigger=not args.no_trigger)
    serve(*deps, limit=args.limit, query_seconds=args.poll)
    return 0


if __name__ == "__main__":
    sys.exit(main())
