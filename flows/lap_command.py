"""The lap-time command: ``carparam laptime`` and ``python -m flows.laptime``.

    carparam laptime --car <car folder or its out folder> --track <file> [--out out]
                     [--smoothing M] [--spacing 1.0] [--sectors 1200,3400] [--standing-start]
                     [--grip 0.95] [--sector-grip 1,0.9,1] [--compare OTHER_OUT]
                     [--line centre|min-curvature|min-time] [--line-margin M] [--prefect]

By default the lap runs as plain Python (``carparam.laptime.pipeline.run_laptime``): no Prefect
import, no server. ``--prefect`` runs the Prefect flow ``flows/laptime.py:laptime`` instead, on a
running server (``PREFECT_API_URL``, else this project's server on ``$PREFECT_PORT`` or 4200, refused
when the server there is not this project's); with no server answering it stops with one line saying
which address was tried and how to start one: it never waits on a server's start-up. Nothing here
imports Prefect.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import urllib.request
from pathlib import Path

# the lap's matrix products are small (thousands x 5 @ 5 x 100): BLAS threads only contend for the cores
# (measured: the energy step's state solve 1.2 s CPU with OpenBLAS threads, 0.04 s with one); set before
# numpy is first imported, a value the user set is kept
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from carparam.errors import CarparamError, InputFileError  # noqa: E402

__all__ = ["main", "resolve_output_folder", "PrefectServerUnavailable", "prefect_server_url"]

#: how long a server may take to answer its health check [s]
HEALTH_TIMEOUT_S = 2.0


class PrefectServerUnavailable(CarparamError, RuntimeError):
    """``--prefect`` was asked and no Prefect server answers."""


def resolve_output_folder(car: str, out: str = "out") -> Path:
    """The folder holding ``parameters.json``: ``car`` itself, or ``<out>/<id>`` of a car folder."""
    p = Path(car)
    if (p / "parameters.json").is_file():
        return p.resolve()
    if (p / "car.toml").is_file():
        from carparam.io.car import load_car

        folder = Path(out) / load_car(p).id
        if not (folder / "parameters.json").is_file():
            raise InputFileError(
                f"no parameters.json; run `python -m flows.full_car --car {car} --out {out}` first", folder
            )
        return folder.resolve()
    raise InputFileError("neither a car output folder (parameters.json) nor a car folder (car.toml)", p)


def _floats(text: str | None, what: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise CarparamError(f"{what} {text!r}; expected comma-separated numbers, e.g. 1500,3400") from None


def parser(prog: str = "carparam laptime") -> argparse.ArgumentParser:
    """The command's arguments (``--line``/``--line-margin`` choose the line: ``pipeline.line_track``)."""
    from carparam.laptime.pipeline import LINES

    ap = argparse.ArgumentParser(prog=prog, description="Lap time of a car's workbook on a track file.")
    ap.add_argument("--car", required=True, help="car output folder (parameters.json) or car folder (car.toml)")
    ap.add_argument("--track", required=True, help="track CSV file")
    ap.add_argument("--out", default="out", help="output root for a car folder (default: %(default)s)")
    ap.add_argument(
        "--smoothing",
        type=float,
        default=None,
        help="survey noise of the centre-line points [m] (default: the reader's, 0.05)",
    )
    ap.add_argument("--spacing", type=float, default=1.0, help="lap grid spacing [m] (default: %(default)s)")
    ap.add_argument("--sectors", default=None, help="sector boundaries [m], comma-separated (default: thirds)")
    ap.add_argument("--standing-start", action="store_true", help="start from standstill at the line")
    ap.add_argument("--grip", type=float, default=1.0, help="tyre friction factor, whole lap (default: %(default)s)")
    ap.add_argument("--sector-grip", default=None, help="tyre friction factor per sector, comma-separated")
    ap.add_argument("--compare", default=None, metavar="OTHER_OUT", help="overlay the lap of another output folder")
    ap.add_argument("--line", choices=LINES, default="centre", help="the line driven (default: %(default)s)")
    ap.add_argument("--line-margin", type=float, default=None, help="racing line's distance from the edges [m]")
    ap.add_argument("--prefect", action="store_true", help="run the Prefect flow on a running server")
    return ap


def prefect_server_url(environ=os.environ) -> str:
    """The API URL ``--prefect`` uses: ``PREFECT_API_URL``, else this project's server's port on 127.0.0.1."""
    url = environ.get("PREFECT_API_URL")
    if url:
        return url.rstrip("/")
    return f"http://127.0.0.1:{int(environ.get('PREFECT_PORT') or 4200)}/api"


def _require_server(url: str) -> None:
    try:
        with urllib.request.urlopen(f"{url}/health", timeout=HEALTH_TIMEOUT_S) as r:
            ok = r.status == 200 and json.loads(r.read() or b"true") is True
    except (OSError, ValueError) as exc:
        ok, why = False, str(getattr(exc, "reason", exc))
    else:
        why = "unhealthy"
    if not ok:
        raise PrefectServerUnavailable(
            f"--prefect: no Prefect server answers at {url} ({why}); start this project's server with "
            "`make server` (127.0.0.1:4200) or set PREFECT_API_URL to a running one, or run without --prefect "
            "(the lap runs as plain Python)"
        )


def _run_prefect(args, options) -> dict:
    url = prefect_server_url()
    _require_server(url)
    if not os.environ.get("PREFECT_API_URL"):  # the default address: only this project's server
        from deployments.server import foreign_message, is_ours

        port = int(url.rsplit(":", 1)[1].split("/")[0])
        if not is_ours(port):
            raise PrefectServerUnavailable(f"--prefect: {foreign_message(port)}")
    os.environ["PREFECT_API_URL"] = url
    from dataclasses import asdict

    from flows.laptime import laptime  # imports Prefect

    return laptime(car=args.car, track=args.track, out=args.out, **asdict(options))


def _run_plain(args, options) -> dict:
    from carparam.laptime.pipeline import run_laptime

    run = run_laptime(resolve_output_folder(args.car, args.out), args.track, options)
    cached = "read from the cache" if all(run.envelope_cache_hits) else "built and cached"
    return {
        "lap_time_s": run.lap.lap_time_s,
        "sector_times_s": list(run.lap.sector_times_s),
        "envelope_source": cached,
        **run.paths,
    }


def main(argv=None, prog: str = "carparam laptime") -> int:
    args = parser(prog).parse_args(argv)
    try:
        from carparam.laptime.pipeline import LapOptions

        options = LapOptions(
            smoothing_m=args.smoothing,
            spacing_m=args.spacing,
            sectors_m=_floats(args.sectors, "--sectors"),
            standing_start=args.standing_start,
            grip_scale=args.grip,
            sector_grip=_floats(args.sector_grip, "--sector-grip"),
            line=args.line,
            line_margin_m=args.line_margin,
            compare=args.compare,
        )
        result = _run_prefect(args, options) if args.prefect else _run_plain(args, options)
    except (CarparamError, ValueError) as exc:
        print(f"carparam: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    envelope = f"; envelope {result['envelope_source']}" if "envelope_source" in result else ""
    print(
        f"lap time {result['lap_time_s']:.3f} s (sectors "
        + ", ".join(f"{t:.3f}" for t in result["sector_times_s"])
        + f" s){envelope}\n  {result['summary']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m flows.lap_command"))
