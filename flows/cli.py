"""The ``carparam`` command.

    carparam [--debug] COMMAND ...      --debug: tracebacks on the terminal (else in .prefect/logs/carparam.log)
    carparam run    [--car DIR] [--out out] [--jobs N] [--dask-address tcp://...]   (= python -m flows.full_car)
    carparam diff   RUN_A RUN_B [--json]                                              (= python -m flows.diff)
    carparam watch  DIR... [--state FILE] [--poll S] [--once]                         (= python -m deployments.watch)
    carparam serve  [--car DIR ...] [--out out] [--cron "0 2 * * *"]                  (= python -m deployments.serve)
    carparam laptime --car DIR --track CSV [--standing-start] [--grip F] [--compare OTHER_OUT] [--prefect]
                                        lap time of a car's workbook; plain Python, no server (= python -m flows.laptime)
    carparam report [OUT_CAR_DIR]       rewrite out/<car>/report.html from its parameters.json
    carparam check  [DIR]               validate a car folder (every problem at once, the stages that run); exit 0/1
    carparam new-car DIR --xml X [--fmu EXPERIMENT=F ...] [--tir front=T --tir rear=T] [--csv ...] [--force]
                                        scaffold a car folder: car.toml and mapping skeletons to confirm
    carparam gc     [OUT_CAR_DIR ...] [--keep N] [--car DIR ...] [--wait S] [--dry-run]
                                        prune history, unused artefacts and cache entries

Prefect is imported only by the subcommands that need it (``diff`` and ``report`` work offline).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

__all__ = ["main"]

_USAGE = __doc__.split("\n\n")[1]


def _report(argv) -> int:
    import argparse

    from carparam.errors import CarparamError
    from carparam.runs.diff import load_run
    from carparam.runs.report import write_report

    ap = argparse.ArgumentParser(
        prog="carparam report", description="Write out/<car>/report.html from the folder's parameters.json."
    )
    ap.add_argument("folder", nargs="?", default="out/f3-ref", help="car output folder (default: %(default)s)")
    ap.add_argument("--previous", default=None, help="a previous run's parameters.json to show the changes from")
    args = ap.parse_args(argv)
    try:
        doc = load_run(args.folder)
        previous = load_run(args.previous) if args.previous else None
        from pathlib import Path

        folder = Path(args.folder)
        folder = folder if (folder / "parameters.json").is_file() else next(folder.glob("*/parameters.json")).parent
        path = write_report(folder, doc, previous=previous)
    except CarparamError as exc:
        print(f"carparam report: error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


def _pairs(items, what: str) -> dict:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise SystemExit(f"carparam new-car: error: {what} {item!r}; expected NAME=PATH")
        out[key] = value
    return out


def _new_car(argv) -> int:
    import argparse

    from carparam.carfolder.scaffold import CONFIRM, scaffold_car
    from carparam.errors import CarparamError

    ap = argparse.ArgumentParser(
        prog="carparam new-car",
        description="Scaffold a car folder from your XML, FMUs and .tir files: copies "
        "them in and writes car.toml and mapping skeletons whose suggestions "
        f"('{CONFIRM.strip()}' lines) you check and uncomment.",
    )
    ap.add_argument("folder", help="the car folder to create")
    ap.add_argument("--xml", required=True, help="your vehicle parameters XML")
    ap.add_argument(
        "--fmu",
        action="append",
        metavar="EXPERIMENT=PATH",
        help="an experiment FMU: static, acceleration, suspension_front, suspension_rear, aero_map, vehicle_dynamics",
    )
    ap.add_argument("--tir", action="append", metavar="AXLE=PATH", help="a tyre file: front=... and rear=...")
    ap.add_argument(
        "--csv",
        action="append",
        metavar="EXPERIMENT=PATH",
        help="suspension sweep results instead of an FMU: suspension_front=..., suspension_rear=...",
    )
    ap.add_argument("--id", default=None, help="[car] id (default: the folder's name)")
    ap.add_argument("--force", action="store_true", help="write into an existing folder")
    args = ap.parse_args(argv)
    try:
        result = scaffold_car(
            args.folder,
            xml=args.xml,
            fmus=_pairs(args.fmu, "--fmu"),
            tyres=_pairs(args.tir, "--tir"),
            csvs=_pairs(args.csv, "--csv"),
            car_id=args.id,
            force=args.force,
        )
    except CarparamError as exc:
        print(f"carparam new-car: error: {exc}", file=sys.stderr)
        return 2
    for f in result.files:
        print(f"wrote {f}")
    for note in result.notes:
        print(f"note: {note}")
    print(
        f"{result.to_confirm} suggestions to check in {result.folder}: lines starting with '{CONFIRM.strip()}' "
        "(delete the prefix to accept one); then run: carparam run --car " + str(result.folder)
    )
    return 0


def _gc(argv) -> int:
    """``carparam gc``: prune car output folders (see :mod:`carparam.runs.retention`)."""
    import argparse
    from pathlib import Path

    from carparam.errors import CarparamError
    from carparam.runs.retention import DEFAULTS, RunInProgress, collect_garbage

    ap = argparse.ArgumentParser(
        prog="carparam gc",
        description="Prune history, unused artefacts and cache "
        "entries of car output folders (never what the latest outputs reference).",
    )
    ap.add_argument(
        "folders",
        nargs="*",
        metavar="OUT_CAR_DIR",
        help="car output folders (default: every out/<car> with a parameters.json)",
    )
    ap.add_argument("--out", default="out", help="output root (default: %(default)s)")
    ap.add_argument(
        "--car",
        action="append",
        default=[],
        metavar="DIR",
        help="car folder: prune <out>/<car id> with its car.toml [retention] keep_runs",
    )
    ap.add_argument(
        "--keep",
        type=int,
        default=None,
        help=f"archived runs kept per car (default: car.toml [retention] keep_runs, else {DEFAULTS['keep']})",
    )
    ap.add_argument(
        "--wait",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for a run in progress (default: refuse at once)",
    )
    ap.add_argument("--dry-run", action="store_true", help="list what would go, remove nothing")
    args = ap.parse_args(argv)
    if args.keep is not None and args.keep < 0:
        print(f"carparam gc: error: --keep {args.keep}; expected an integer >= 0", file=sys.stderr)
        return 2
    try:
        targets = [(Path(f), args.keep) for f in args.folders]
        for car in args.car:
            from carparam.io.car import load_car

            cfg = load_car(car)
            keep = DEFAULTS["keep"] if cfg.keep_runs is None else cfg.keep_runs  # checked by load_car
            targets.append((Path(args.out) / cfg.id, args.keep if args.keep is not None else keep))
        if not targets:
            targets = [(p.parent, args.keep) for p in sorted(Path(args.out).glob("*/parameters.json"))]
        status = 0
        for folder, keep in targets:
            try:
                plan = collect_garbage(
                    folder, DEFAULTS["keep"] if keep is None else keep, wait_s=args.wait, dry_run=args.dry_run
                )
            except RunInProgress as exc:
                print(f"carparam gc: refused: {exc}", file=sys.stderr)
                status = 3
                continue
            verb = "would remove" if args.dry_run else "removed"
            print(
                f"{folder}: {verb} {len(plan.history)} archived run(s), {len(plan.run_folders)} run folder(s), {len(plan.artefacts)} artefact file(s), "
                f"{len(plan.cache)} cache entr(y/ies); kept {len(plan.kept_runs)} run(s)"
            )
        return status
    except CarparamError as exc:
        print(f"carparam gc: error: {exc}", file=sys.stderr)
        return 2


def _check(argv) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="carparam check",
        description="Validate a car folder without running anything heavy: car.toml, the "
        "XML through its mapping, every experiment mapping against its FMU's "
        "model description, the .tir files, CSVs and options.",
    )
    ap.add_argument("folder", nargs="?", default="data/cars/f3-ref", help="car folder (default: %(default)s)")
    args = ap.parse_args(argv)
    from carparam.carfolder.check import check_car
    from flows.full_car import STAGES, plan_stages

    result = check_car(args.folder, STAGES, plan_stages)
    print(result.summary(), file=sys.stdout if result.ok else sys.stderr)
    return 0 if result.ok else 1


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = bool(argv) and argv[0] == "--debug"  # `carparam --debug CMD ...`: tracebacks on the terminal
    if debug:
        argv = argv[1:]
    if not argv or argv[0] in ("-h", "--help", "help"):
        print("usage:\n" + _USAGE)
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    run: Callable[[list[str]], int]
    if cmd == "run":
        import os

        from flows.terminal import SUPERVISED_ENV, run_command_supervised

        if debug and "--debug" not in rest:
            rest = [*rest, "--debug"]
        if not os.environ.get(SUPERVISED_ENV):  # a watched child: its server, workers, temp files go with it
            return run_command_supervised("flows.full_car", rest)
        from deployments.server import configure_plain_run

        configure_plain_run()  # before prefect is imported
        from flows.full_car import main as run
    elif cmd == "laptime":
        from flows.lap_command import main as run
    elif cmd == "diff":
        from flows.diff import main as run
    elif cmd == "watch":
        from deployments.watch import main as run
    elif cmd == "serve":
        from deployments.serve import main as run
    elif cmd == "report":
        run = _report
    elif cmd == "check":
        run = _check
    elif cmd == "new-car":
        run = _new_car
    elif cmd == "gc":
        run = _gc
    else:
        print(f"carparam: unknown command {cmd!r}\nusage:\n{_USAGE}", file=sys.stderr)
        return 2
    try:
        return run(rest)
    except Exception as exc:  # an error no subcommand turned into its message: still one line
        from flows.terminal import report_error

        return report_error(exc, debug=debug)


if __name__ == "__main__":
    sys.exit(main())
