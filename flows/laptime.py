"""The lap-time flow: the simplified model from a car's workbook, its g-g-v envelope and a QSS lap.

    python -m flows.laptime --car <car folder or its out folder> --track <file> [options]   (= carparam laptime)

The command (``flows/lap_command.py``) runs the lap as plain Python, no Prefect server; this module's
Prefect flow ``laptime`` (the deployment ``laptime`` of ``deployments/prefect.yaml``, ``--prefect``)
runs the same steps of ``carparam.laptime.pipeline`` as tasks, for the UI and schedules. Both read
``parameters.json`` (+ ``aero_nn.json``) of the car's output folder (``<out>/<car id>`` for a car
folder), take the envelope from its cache (``laptime/envelope-cache/``) or build it, lap the track
and write ``laptime/<track>/`` beside the workbook. Method: ``docs/laptime.md``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

if __name__ == "__main__":  # `python -m flows.laptime`: the plain command; Prefect is not imported
    from flows.lap_command import main as _main  # first: it sets the BLAS threads before numpy loads

    sys.exit(_main(prog="python -m flows.laptime"))

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("PREFECT_HOME", str(REPO / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")

from prefect import flow, get_run_logger, task  # noqa: E402

from carparam.laptime import pipeline  # noqa: E402
from flows.lap_command import resolve_output_folder  # noqa: E402

__all__ = ["laptime", "resolve_output_folder"]

_track = task(name="laptime-track")(pipeline.read_lap_track)
_compare = task(name="laptime-compare")(pipeline.read_compare)
_model = task(name="laptime-model")(pipeline.load_model)
_envelopes = task(name="laptime-envelope")(pipeline.lap_envelopes)
_line = task(name="laptime-line")(pipeline.line_track)
_lap = task(name="laptime-lap")(pipeline.drive_lap)
_write = task(name="laptime-outputs")(pipeline.write_outputs)


@flow(name="laptime", log_prints=True)
def laptime(
    car: str,
    track: str,
    out: str = "out",
    smoothing_m: float | None = None,
    spacing_m: float = 1.0,
    sectors_m: list[float] | None = None,
    n_speeds: int = 20,
    n_directions: int = 36,
    standing_start: bool = False,
    grip_scale: float = 1.0,
    sector_grip: list[float] | None = None,
    line: str = "centre",
    line_margin_m: float | None = None,
    compare: str | None = None,
) -> dict:
    """Lap time of one car on one track from the car's workbook.

    Parameters
    ----------
    car : str
        Car output folder (with ``parameters.json``) or car folder (with ``car.toml``).
    track : str
        Track CSV (centre line ``x_m,y_m,w_tr_right_m,w_tr_left_m`` or ``s_m,kappa_1pm``; optional
        ``z_m``, ``banking_rad``).
    out : str
        Output root of a car folder's results.
    smoothing_m : float, optional
        Centre-line smoothing [m] (default: the track reader's).
    spacing_m : float
        Lap grid spacing [m].
    sectors_m : list of float, optional
        Sector boundaries [m] (default: thirds).
    n_speeds, n_directions : int
        Envelope grid.
    standing_start : bool
        From standstill at the start line instead of a flying lap.
    grip_scale : float
        Tyre friction factor on the whole lap.
    sector_grip : list of float, optional
        Tyre friction factor per sector.
    line : str
        The line driven (``centre``).
    line_margin_m : float, optional
        A racing line's distance from the track edges [m].
    compare : str, optional
        Another output folder whose lap on the same track to overlay.
    """
    logger = get_run_logger()
    options = pipeline.LapOptions(
        smoothing_m=smoothing_m,
        spacing_m=spacing_m,
        sectors_m=None if sectors_m is None else tuple(sectors_m),
        n_speeds=n_speeds,
        n_directions=n_directions,
        standing_start=standing_start,
        grip_scale=grip_scale,
        sector_grip=None if sector_grip is None else tuple(sector_grip),
        line=line,
        line_margin_m=line_margin_m,
        compare=compare,
    )
    folder = str(resolve_output_folder(car, out))
    centre = _track(track, options)
    other = _compare(options, centre)
    model = _model(folder)
    envs = _envelopes(model, folder, options)
    racing = _line(centre, line, margin_m=line_margin_m, envelope=envs[0].envelope, params=model.params)
    trk = racing.track
    lap = _lap(envs, trk, model, options)
    paths = _write(lap, trk, envs, model, folder, options, other, racing)
    logger.info(
        "lap %.3f s on %s (sectors %s s)", lap.lap_time_s, trk.name, ", ".join(f"{t:.3f}" for t in lap.sector_times_s)
    )
    return {"lap_time_s": lap.lap_time_s, "sector_times_s": list(lap.sector_times_s), **paths}
