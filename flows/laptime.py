"""The lap-time flow: the simplified model from a car's workbook, its g-g-v envelope and a QSS lap.

    python -m flows.laptime --car <car folder or its out folder> --track <file> [--out out]
                            [--smoothing 0.5] [--spacing 1.0] [--sectors 1200,3400]

Reads ``parameters.json`` (+ ``aero_nn.json``) of the car's output folder (``<out>/<car id>`` for a car
folder), builds the envelope, laps the track and writes ``laptime/<track>/`` beside the workbook:
``lap.csv`` (distance, time, speed, ax, ay, gear), ``envelope.csv``, ``summary.json`` (lap and sector
times), ``speed_trace.png`` and ``ggv.png``. Method: ``docs/laptime.md``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("PREFECT_HOME", str(REPO / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")

from prefect import flow, get_run_logger, task  # noqa: E402

from carparam.errors import CarparamError, InputFileError  # noqa: E402

if TYPE_CHECKING:  # imported inside the tasks (a light CLI import)
    from carparam.laptime.qss import LapResult
    from carparam.laptime.track import Track
    from carparam.model import DoubleTrackModel, GGVEnvelope

__all__ = ["laptime", "resolve_output_folder", "main"]


def resolve_output_folder(car: str, out: str = "out") -> Path:
    """The folder holding ``parameters.json``: ``car`` itself, or ``<out>/<id>`` of a car folder."""
    p = Path(car)
    if (p / "parameters.json").is_file():
        return p.resolve()
    if (p / "car.toml").is_file():
        from carparam.car import load_car

        folder = Path(out) / load_car(p).id
        if not (folder / "parameters.json").is_file():
            raise InputFileError(
                f"no parameters.json; run `python -m flows.full_car --car {car} --out {out}` first", folder
            )
        return folder.resolve()
    raise InputFileError("neither a car output folder (parameters.json) nor a car folder (car.toml)", p)


@task(name="laptime-model")
def _model(folder: str) -> DoubleTrackModel:
    from carparam.model import DoubleTrackModel, read_model_parameters

    return DoubleTrackModel(read_model_parameters(folder))


@task(name="laptime-envelope")
def _envelope(model, n_speeds: int, n_directions: int) -> GGVEnvelope:
    from carparam.model import build_envelope

    return build_envelope(model, n_speeds=n_speeds, n_directions=n_directions)


@task(name="laptime-track")
def _track(path: str, smoothing_m: float, spacing_m: float) -> Track:
    from carparam.laptime.track import read_track

    return read_track(path, smoothing_m=smoothing_m, spacing_m=spacing_m)


@task(name="laptime-lap")
def _lap(envelope, track, model, sectors_m) -> LapResult:
    from carparam.laptime.qss import simulate_lap

    p = model.params
    return simulate_lap(
        envelope, track, sectors_m=sectors_m, shift_speed_m_s=p.shift_wheel_speed_rad_s * p.rolling_radius_rear_m
    )


@task(name="laptime-outputs")
def _write(lap, track, envelope, model, folder: str) -> dict:
    from carparam.laptime.outputs import write_lap_outputs

    return write_lap_outputs(
        lap,
        track,
        envelope,
        folder,
        assumptions=model.params.assumptions,
        extra={"options": {k: getattr(model.options, k) for k in model.options.__dataclass_fields__}},
    )


@flow(name="laptime", log_prints=True)
def laptime(
    car: str,
    track: str,
    out: str = "out",
    smoothing_m: float = 0.5,
    spacing_m: float = 1.0,
    sectors_m: list[float] | None = None,
    n_speeds: int = 20,
    n_directions: int = 36,
) -> dict:
    """Lap time of one car on one track from the car's workbook.

    Parameters
    ----------
    car : str
        Car output folder (with ``parameters.json``) or car folder (with ``car.toml``).
    track : str
        Track CSV (centre line ``x_m,y_m,w_tr_right_m,w_tr_left_m`` or ``s_m,kappa_1pm``).
    out : str
        Output root of a car folder's results.
    smoothing_m : float
        RMS deviation the centre-line spline may keep from the points [m].
    spacing_m : float
        Lap grid spacing [m].
    sectors_m : list of float, optional
        Sector boundaries [m] (default: thirds).
    n_speeds, n_directions : int
        Envelope grid.
    """
    logger = get_run_logger()
    folder = str(resolve_output_folder(car, out))
    model = _model(folder)
    env = _envelope(model, n_speeds, n_directions)
    trk = _track(track, smoothing_m, spacing_m)
    lap = _lap(env, trk, model, sectors_m)
    paths = _write(lap, trk, env, model, folder)
    logger.info(
        "lap %.3f s on %s (sectors %s s)", lap.lap_time_s, trk.name, ", ".join(f"{t:.3f}" for t in lap.sector_times_s)
    )
    return {"lap_time_s": lap.lap_time_s, "sector_times_s": list(lap.sector_times_s), **paths}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m flows.laptime", description=__doc__.splitlines()[0])
    ap.add_argument("--car", required=True, help="car output folder (parameters.json) or car folder (car.toml)")
    ap.add_argument("--track", required=True, help="track CSV file")
    ap.add_argument("--out", default="out", help="output root for a car folder (default: %(default)s)")
    ap.add_argument("--smoothing", type=float, default=0.5, help="centre-line smoothing [m] (default: %(default)s)")
    ap.add_argument("--spacing", type=float, default=1.0, help="lap grid spacing [m] (default: %(default)s)")
    ap.add_argument("--sectors", default=None, help="sector boundaries [m], comma-separated (default: thirds)")
    args = ap.parse_args(argv)
    sectors = None if args.sectors is None else [float(x) for x in args.sectors.split(",")]
    try:
        result = laptime(
            car=args.car,
            track=args.track,
            out=args.out,
            smoothing_m=args.smoothing,
            spacing_m=args.spacing,
            sectors_m=sectors,
        )
    except (CarparamError, ValueError) as exc:
        print(f"\ncarparam: error: {exc}", file=sys.stderr)
        return 1
    print(
        f"\nlap time {result['lap_time_s']:.3f} s (sectors "
        + ", ".join(f"{t:.3f}" for t in result["sector_times_s"])
        + f" s)\n  {result['summary']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
