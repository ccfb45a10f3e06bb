"""The full-car flow: every stage of carparam for one car, cached on content.

    python -m flows.full_car [--car data/cars/f3-ref] [--out out] [--sequential]

``STAGES`` (:mod:`carparam.registry`) is the ordered list of stages (each names the stages it
reads in its ``upstream``). A stage whose experiment the car lacks is skipped with the reason logged; the
others run through the one generic task (``tasks.stage_task.run_stage``), independent stages
concurrently. Writes ``<out>/<car id>/parameters.xlsx``, ``parameters.json``, ``aero_nn.json`` and
``report.html`` as one committed set (a run folder ``runs/<id>`` made ``current`` by one rename, the
stable names symlinks through it: :mod:`carparam.runs.commit`) and the stage artefacts under
``<out>/<car id>/artefacts``. Stages whose inputs (file
contents, options, the carparam modules they import) did not change are taken from the cache.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# one BLAS thread per process (set before numpy loads): the model's and the network's matrix
# products are small, the stages already run side by side and the FMU sweeps in worker processes;
# OpenBLAS's own threads only spin against them on a busy machine (the consistency stage: 11 s
# instead of 1.5 s at a load of 8 on 2 cores, bench/bench_consistency.py)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
if __name__ == "__main__" and not os.environ.get("CARPARAM_SUPERVISED"):
    # the command runs in a watched child: whatever kills it, its server, workers and temp files go too
    from flows.terminal import run_command_supervised

    sys.exit(run_command_supervised("flows.full_car", sys.argv[1:]))
os.environ.setdefault("PREFECT_HOME", str(REPO / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("PREFECT_UI_ENABLED", "true")
if __name__ == "__main__":  # plain flow command: this project's running server, else a temporary one with its own DB
    from deployments.server import configure_plain_run

    configure_plain_run()

from prefect import flow, get_run_logger  # noqa: E402
from prefect.futures import PrefectFuture  # noqa: E402
from prefect.settings import PREFECT_API_URL, PREFECT_UI_API_URL, temporary_settings  # noqa: E402
from prefect.utilities.annotations import quote  # noqa: E402

from carparam.carfolder.check import check_car  # noqa: E402
from carparam.fmu.pool import run_pool, use_pool  # noqa: E402
from carparam.inputs import CarInputs  # noqa: E402
from carparam.registry import STAGES, plan_stages  # noqa: E402
from carparam.runs.artefacts import code_version  # noqa: E402
from carparam.runs.cluster import check_dask_scheduler  # noqa: E402
from carparam.runs.commit import check_writable  # noqa: E402
from carparam.runs.diff import vehicle_snapshot  # noqa: E402
from carparam.runs.retention import run_lock  # noqa: E402
from carparam.stages.reference_lap import check_track_file, with_track, without_track  # noqa: E402
from flows.parameters import (  # noqa: E402
    CarFolder,
    Concurrent,
    DaskAddress,
    Jobs,
    OutputRoot,
    StageNames,
    TrackFile,
    resolve_project_path,
)
from flows.terminal import report_error, setup_terminal_logging  # noqa: E402
from tasks.publish import write_outputs_task  # noqa: E402
from tasks.stage_task import run_stage  # noqa: E402

DEFAULT_CAR = "data/cars/f3-ref"
#: where a run of selected stages (``--stage``) commits its outputs, inside the car's output folder:
#: the full set beside it stays as it is
SELECTED_STAGES_DIR = "selected_stages"

#: exit status of a run that published every parameter but whose checks (``Stage.check``) failed;
#: 1 is a run that failed (nothing published)
EXIT_CHECKS_FAILED = 3
#: ``--track none``: no driven lap this run, whatever car.toml names
NO_TRACK = "none"


def run_name() -> str:
    """The flow run's name: the car's id and the local start time, e.g. ``f3-ref 2026-12-23 22:15``."""
    import tomllib
    from datetime import datetime

    from prefect.runtime import flow_run

    folder = Path(resolve_project_path(str(flow_run.parameters.get("car") or DEFAULT_CAR)))
    try:
        car_id = tomllib.loads((folder / "car.toml").read_text())["car"]["id"]
    except (OSError, KeyError, TypeError, ValueError):  # the run itself reports a bad car.toml
        car_id = folder.name
    return f"{car_id} {datetime.now():%Y-%m-%d %H:%M}"


@flow(
    name="full-car",
    flow_run_name=run_name,
    log_prints=True,
    description="Derive every parameter of the simple lap-time model for one car (workbook, JSON, report).",
)
def full_car(
    car: CarFolder = DEFAULT_CAR,
    out: OutputRoot = "out",
    n_jobs: Jobs = 2,
    dask_address: DaskAddress = None,
    stages: StageNames = None,
    concurrent: Concurrent = True,
    track: TrackFile = None,
) -> dict:
    """Derive every parameter of the simple lap-time model for one car.

    Parameters
    ----------
    car : str
        Car folder (with ``car.toml``); relative to the project root unless absolute.
    out : str
        Output root; results go to ``<out>/<car id>``; relative to the project root unless absolute.
    n_jobs : int
        Local worker processes for FMU sweeps.
    dask_address : str, optional
        ``tcp://host:port`` of a Dask scheduler for the sweeps; parsed and reached before any stage.
    stages : list of str, optional
        Run only these stages (and what they need); default all of ``STAGES``. Their outputs are
        committed as a set of their own in ``<out>/<car id>/selected_stages`` (workbook, JSON, report,
        history for ``carparam diff``): the full set of the last full run stays as it is.
    concurrent : bool
        Submit independent stages concurrently (Prefect's thread pool) instead of one after another.
    track : str, optional
        Track CSV of the driven lap (``reference_lap``) instead of car.toml's
        ``[options.reference_lap] track``; relative to the project root unless absolute. Read before
        any stage runs. ``"none"``: no driven lap (``reference_lap`` skipped, said so).
    """
    car, out = resolve_project_path(car), resolve_project_path(out)
    check_writable(out)  # a read-only --out: one message at the start, not after the whole computation
    if dask_address:
        check_dask_scheduler(dask_address)  # malformed or unreachable: one message, before any stage
    logger = get_run_logger()
    checked = check_car(car, STAGES, plan_stages)
    checked.raise_if_problems()  # every problem of the car at once, before any stage
    if _rebuild_stale(car, logger):  # a reference FMU built from older car files: the truth follows the car
        checked = check_car(car, STAGES, plan_stages)
        checked.raise_if_problems()
    inputs = CarInputs.from_folder(car)
    if track == NO_TRACK:
        inputs = without_track(inputs)
    elif track:
        inputs = with_track(inputs, resolve_project_path(track))
    out_dir = str((Path(out) / inputs.id).resolve())
    check_writable(out_dir)
    to_run, skipped = plan_stages(inputs, STAGES, stages)
    for name, reason in skipped.items():
        logger.warning("stage %s skipped: %s", name, reason)
    warnings = {e: w for e, w in checked.warnings.items() if any(e in s.experiments for s in to_run)}
    for message in (w for ws in warnings.values() for w in ws):  # e.g. an FMU value the workbook also publishes
        logger.warning(message)
    from prefect.runtime import flow_run

    holder = f"run of {inputs.id} (flow run {flow_run.name}, {flow_run.id})"
    with run_lock(out_dir, what=holder, on_wait=logger.info), _workers(n_jobs, dask_address):  # gc waits meanwhile
        ordered, checks_failed = _run_stages(to_run, inputs, out_dir, n_jobs, dask_address, concurrent, logger)
        paths = write_outputs_task(
            inputs.id,
            out_dir,
            inputs.hashes(),
            ordered,
            code_version(),
            tuple(s.published_name for s in to_run if s.workbook_columns),
            vehicle_inputs=vehicle_snapshot(inputs.vehicle, inputs.vehicle_overrides),
            skipped=skipped,
            warnings=warnings,
            defaulted={name: inputs.vehicle[name] for name in inputs.vehicle.defaulted},
            checks_failed=checks_failed,
            publish_dir=None if stages is None else str(Path(out_dir) / SELECTED_STAGES_DIR),
        )
    _log_outcome(logger, stages, out_dir, paths, checks_failed)
    return {"car": inputs.id, "out_dir": out_dir, "skipped": skipped, "checks_failed": checks_failed, **paths}


def _log_outcome(logger, stages: list[str] | None, out_dir: str, paths: dict, checks_failed: dict) -> None:
    """Say where the outputs went (a run of selected stages: beside the full set) and which checks failed."""
    if stages is not None:
        logger.warning(
            "a run of selected stages (%s): its outputs are under %s; the full set in %s is unchanged",
            ", ".join(stages),
            Path(out_dir) / SELECTED_STAGES_DIR,
            out_dir,
        )
    logger.info("parameters written: %s", paths["xlsx"])
    for name, why in checks_failed.items():
        logger.error("check %s failed (parameters published): %s", name, why)


def _rebuild_stale(car: str, logger) -> list[str]:
    """Rebuild the car's stale reference FMUs (their build records say how); the experiments rebuilt."""
    from carparam.io.car import load_car
    from carparam.runs.stale import rebuild_stale_fmus

    config = load_car(car)
    return rebuild_stale_fmus(config.folder, config.id, config.experiments, say=logger.warning)


@contextlib.contextmanager
def _workers(n_jobs: int, dask_address: str | None):
    """One pool of FMU worker processes for the whole run, shared by every stage that fans out.

    Started on first use: a run whose FMU stages all come from the cache (an XML edit that touches
    braking only) never pays for the workers' start. A long-lived process that runs many flow runs
    (the watcher's ``--run``) keeps the started workers and their open FMUs for the next run
    (:func:`carparam.fmu.pool.keep_run_pools`).
    """
    if n_jobs <= 1 or dask_address:
        yield None
        return
    with run_pool(n_jobs) as pool, use_pool(pool):
        yield pool


def _run_stages(to_run, inputs, out_dir, n_jobs, dask_address, concurrent, logger) -> tuple[list[dict], dict]:
    """Run the planned stages through the generic task.

    Returns
    -------
    results, checks_failed
        The results of the stages that ran, in registry order; check stage (``Stage.check``) ->
        why it failed, did not run (an upstream check failed) or reported ``check_failed``. A
        failed parameter stage raises (nothing is published).
    """
    futures: dict[str, PrefectFuture[dict]] = {}
    results: dict[str, dict] = {}
    failed: dict[str, str] = {}
    deps = {s.name: s.upstream_for(inputs) for s in to_run}  # declared + mapping-source upstreams
    for s in to_run:
        task = run_stage.with_options(name=s.name, result_storage=Path(out_dir) / ".cache")
        args = dict(stage=quote(s), car=quote(inputs), out_dir=out_dir, n_jobs=n_jobs, dask_address=dask_address)
        if concurrent:
            futures[s.name] = task.submit(upstream={u: futures[u] for u in deps[s.name]}, **args)
        elif not any(u in failed for u in deps[s.name]):
            try:
                results[s.name] = task(upstream={u: results[u] for u in deps[s.name]}, **args)
            except Exception as exc:
                _stage_failed(s, exc, failed, to_run, deps, logger)
    for name, fut in futures.items():
        try:
            results[name] = fut.result()
        except Exception as exc:
            _stage_failed(next(s for s in to_run if s.name == name), exc, failed, to_run, deps, logger)
    for s in to_run:
        up = [u for u in deps[s.name] if u in failed]
        if s.name not in results and s.name not in failed and up:
            failed[s.name] = f"not run: its upstream check {', '.join(up)} failed"
        elif s.name in results and s.check:
            reported = (results[s.name]["result"].get("metrics") or {}).get("check_failed")
            if reported:
                failed[s.name] = str(reported)
    return [results[s.name] for s in to_run if s.name in results], failed


def _stage_failed(stage, exc: Exception, failed: dict, to_run, deps, logger) -> None:
    """Record a failed check stage (its message); re-raise a failed parameter stage's error."""
    after = [s.name for s in to_run if stage.name in _all_upstream(s.name, deps)]
    if not stage.check or any(not s.check for s in to_run if s.name in after):
        if after:
            logger.error("stage %s failed; not run because of it: %s", stage.name, ", ".join(after))
        raise exc
    if any(u in failed for u in deps[stage.name]):
        return  # not run because of an upstream check: said after the loop
    failed[stage.name] = " ".join(str(exc).split())
    logger.error("check %s failed; the parameters are published: %s", stage.name, failed[stage.name])


def _all_upstream(name: str, deps: dict) -> set:
    out, todo = set(), list(deps.get(name, ()))
    while todo:
        n = todo.pop()
        if n not in out:
            out.add(n)
            todo += list(deps.get(n, ()))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m flows.full_car", description=__doc__.splitlines()[0])
    ap.add_argument("--car", default=DEFAULT_CAR, help="car folder with car.toml (default: %(default)s)")
    ap.add_argument("--out", default="out", help="output root (default: %(default)s)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for FMU sweeps (default: %(default)s)")
    ap.add_argument("--dask-address", default=None, help="tcp://host:port of a Dask scheduler for the sweeps")
    ap.add_argument(
        "--stage",
        action="append",
        default=None,
        dest="stages",
        help="run only this stage (and what it needs); repeatable; outputs go to <out>/<car>/selected_stages, "
        "the full set stays",
    )
    ap.add_argument(
        "--track",
        default=None,
        help="track CSV the full vehicle drives the model's lap on (stage reference_lap), instead of the one "
        "car.toml names (default: car.toml's; none: no driven lap)",
    )
    ap.add_argument("--sequential", action="store_true", help="run the stages one after another")
    ap.add_argument("--debug", action="store_true", help="tracebacks and Prefect's own log lines on the terminal")
    args = ap.parse_args(argv)
    setup_terminal_logging(args.debug)  # progress on stdout; errors: one line on stderr, tracebacks in the log
    server = None
    try:
        check_writable(Path(args.out).resolve())  # before the flow (and a temporary server) starts
        if args.dask_address:  # before the flow starts: one message, no flow-run traceback
            check_dask_scheduler(args.dask_address)
        track = args.track if args.track in (None, NO_TRACK) else str(check_track_file(args.track))  # shell-relative
        server, url = _server()
        # command-line paths are relative to the shell's folder
        with temporary_settings(updates={PREFECT_API_URL: url, PREFECT_UI_API_URL: url}):
            try:
                result = full_car(
                    car=str(Path(args.car).resolve()),
                    out=str(Path(args.out).resolve()),
                    n_jobs=args.jobs,
                    dask_address=args.dask_address,
                    stages=args.stages,
                    concurrent=not args.sequential,
                    track=track,
                )
            finally:
                _flush_to_server()  # while the server is up: its logs and events are sent before it stops
    except KeyboardInterrupt:
        print("carparam: error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # any error: one line (a CarparamError names file, field, value, expectation)
        return report_error(exc, debug=args.debug)
    finally:
        if server is not None:
            from deployments.server import stop_process

            stop_process(server)
    print(f"\nparameters: {result['xlsx']}\n            {result['json']}")
    for name, why in result["checks_failed"].items():
        print(f"carparam: check failed: {name}: {why}", file=sys.stderr)
    if result["checks_failed"]:
        print(
            f"carparam: parameters published, {len(result['checks_failed'])} check(s) failed "
            f"(exit status {EXIT_CHECKS_FAILED})",
            file=sys.stderr,
        )
        return EXIT_CHECKS_FAILED
    return 0


def _flush_to_server() -> None:
    from prefect.events.worker import EventsWorker
    from prefect.logging.handlers import APILogWorker

    try:
        APILogWorker.drain_all(timeout=10.0)
        EventsWorker.drain_all(timeout=10.0)
    except Exception:  # noqa: BLE001 - best effort: a log line not sent never fails the run
        logging.getLogger("carparam").warning("logs or events not sent to the server", exc_info=True)


def _server():
    """The server the run talks to, said on the terminal: ``PREFECT_API_URL``'s (checked to answer),
    or a temporary one started now (its start waited for, saying so); ``(process or None, API URL)``."""
    from deployments.server import check_reachable, start_temporary, talking_to

    url = os.environ.get("PREFECT_API_URL")
    if url:
        check_reachable(url)
        print(talking_to(), flush=True)
        return None, url
    t0 = time.monotonic()
    proc, url = start_temporary()
    db = os.environ.get("PREFECT_SERVER_DATABASE_CONNECTION_URL", "").removeprefix("sqlite+aiosqlite:///")
    print(
        f"talking to the temporary Prefect server {url} (up after {time.monotonic() - t0:.0f} s; database {db}; "
        "its UI lasts as long as the run)",
        flush=True,
    )
    return proc, url


if __name__ == "__main__":
    sys.exit(main())
