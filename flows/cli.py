"""The ``carparam`` command.

    carparam run    [--car DIR] [--out out] [--jobs N] [--dask-address tcp://...]   (= python -m flows.full_car)
    carparam diff   RUN_A RUN_B [--json]                                              (= python -m flows.diff)
    carparam watch  DIR... [--state FILE] [--poll S] [--once]                         (= python -m deployments.watch)
    carparam serve  [--car DIR ...] [--out out] [--cron "0 2 * * *"]                  (= python -m deployments.serve)
    carparam report [OUT_CAR_DIR]       rewrite out/<car>/report.html from its parameters.json

Prefect is imported only by the subcommands that need it (``diff`` and ``report`` work offline).
"""

from __future__ import annotations

import sys

__all__ = ["main"]

_USAGE = __doc__.split("\n\n")[1]


def _report(argv) -> int:
    import argparse

    from carparam.errors import CarparamError
    from carparam.report import write_report
    from carparam.rundiff import load_run

    ap = argparse.ArgumentParser(prog="carparam report",
                                 description="Write out/<car>/report.html from the folder's parameters.json.")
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


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print("usage:\n" + _USAGE)
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd == "run":
        from deployments.server import configure_plain_run

        configure_plain_run()  # before prefect is imported
        from flows.full_car import main as run
    elif cmd == "diff":
        from flows.diff import main as run
    elif cmd == "watch":
        from deployments.watch import main as run
    elif cmd == "serve":
        from deployments.serve import main as run
    elif cmd == "report":
        run = _report
    else:
        print(f"carparam: unknown command {cmd!r}\nusage:\n{_USAGE}", file=sys.stderr)
        return 2
    return run(rest)


if __name__ == "__main__":
    sys.exit(main())
