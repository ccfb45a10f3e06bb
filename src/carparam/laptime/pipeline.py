"""One lap from a car's output folder, as plain Python: track, line, model, envelope (cached), lap, outputs.

:func:`run_laptime` is what ``carparam laptime`` / ``python -m flows.laptime`` run (no Prefect); the
Prefect flow ``flows/laptime.py:laptime`` calls the same steps as tasks. The order is the user's:
the track file is read and checked first (its errors come before any model work), then the model,
the envelope (from the cache of :mod:`carparam.laptime.envelope` when the workbook is unchanged),
the lap and its outputs.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from carparam.errors import InputFileError, StageError
from carparam.laptime.compare import OtherLap, read_other_lap
from carparam.laptime.envelope import ENVELOPE_DEFAULTS, CachedEnvelope, cached_envelope
from carparam.laptime.qss import LapResult, Upshifts, simulate_lap
from carparam.laptime.racing_line import LINE_METHODS, RacingLine
from carparam.laptime.track import Track, read_track
from carparam.model.vehicle import DoubleTrackModel

__all__ = [
    "LapOptions",
    "LapRun",
    "read_lap_track",
    "line_track",
    "load_model",
    "lap_envelopes",
    "drive_lap",
    "write_outputs",
    "run_laptime",
    "LINES",
]

#: the lines a lap can run on (:func:`line_track`)
LINES = LINE_METHODS


@dataclass(frozen=True)
class LapOptions:
    """Options of one lap (SI).

    Parameters
    ----------
    smoothing_m : float, optional
        Survey noise of the centre-line points [m] (None: the track reader's default).
    spacing_m : float
        Lap grid spacing [m].
    sectors_m : tuple of float, optional
        Sector boundaries [m] (None: thirds).
    n_speeds, n_directions : int
        Envelope grid.
    standing_start : bool
        From 0 m/s at the start line instead of a flying lap.
    grip_scale : float
        Tyre friction factor on the whole lap.
    sector_grip : tuple of float, optional
        Tyre friction factor per sector (one per sector, times ``grip_scale``).
    line : str
        The line the lap runs on (:data:`LINES`).
    line_margin_m : float, optional
        Distance a racing line keeps from the track edges [m] (None: the line's default).
    compare : str, optional
        Another output folder (or lap folder) whose lap on the same track to overlay.
    """

    smoothing_m: float | None = None
    spacing_m: float = 1.0
    sectors_m: tuple[float, ...] | None = None
    n_speeds: int = ENVELOPE_DEFAULTS["n_speeds"]
    n_directions: int = ENVELOPE_DEFAULTS["n_directions"]
    standing_start: bool = False
    grip_scale: float = 1.0
    sector_grip: tuple[float, ...] | None = None
    line: str = "centre"
    line_margin_m: float | None = None
    compare: str | None = None

    def __post_init__(self):
        problems = []
        if not self.spacing_m > 0:
            problems.append(f"spacing {self.spacing_m} m; expected > 0")
        n_sectors = 3 if self.sectors_m is None else len(self.sectors_m) + 1
        if self.sector_grip is not None and len(self.sector_grip) != n_sectors:
            problems.append(f"{len(self.sector_grip)} sector grip factors for {n_sectors} sectors; expected one each")
        for g in (self.grip_scale, *(self.sector_grip or ())):
            if not (math.isfinite(g) and 0.0 < g <= 3.0):
                problems.append(f"grip factor {g}; expected a factor in (0, 3] on the tyres' friction")
        if self.line not in LINES:
            problems.append(f"line {self.line!r}; expected one of {', '.join(LINES)}")
        if problems:
            raise StageError("lap options: " + "; ".join(problems))


@dataclass(frozen=True)
class LapRun:
    """What :func:`run_laptime` did.

    Attributes
    ----------
    lap : LapResult
    track : Track
        The track the lap ran on (the chosen line).
    paths : dict
        Output name -> path.
    envelope_cache_hits : tuple of bool
        Per envelope used (one, or one per distinct sector grip): read from the cache.
    """

    lap: LapResult
    track: Track
    paths: dict
    envelope_cache_hits: tuple[bool, ...] = field(default=())


def read_lap_track(path: str | os.PathLike, options: LapOptions) -> Track:
    """The track file, read and checked (every track error, before any model work; a line option
    other than ``centre`` needs the track's widths)."""
    from carparam.laptime.racing_line import require_widths

    track = read_track(path, smoothing_m=options.smoothing_m, spacing_m=options.spacing_m)
    require_widths(track, options.line)
    return track


def line_track(
    track: Track, line: str = "centre", *, margin_m: float | None = None, envelope=None, params=None
) -> RacingLine:
    """The line the lap drives: the centre line, or a racing line inside the track widths.

    ``margin_m`` [m] from the edges (None: half the car's track plus a safety margin from
    ``params``, :func:`carparam.laptime.racing_line.default_line_margin_m`); ``envelope`` for the
    minimum-time line. The lap runs on ``.track`` of the result.
    """
    from carparam.laptime.racing_line import compute_racing_line, default_line_margin_m

    if margin_m is None:
        margin_m = 0.0 if params is None else default_line_margin_m(params)
    car_width = None if params is None else max(params.track_front_m, params.track_rear_m)
    return compute_racing_line(track, line, margin_m=margin_m, car_width_m=car_width, envelope=envelope)


def load_model(folder: str | os.PathLike) -> DoubleTrackModel:
    """The simplified model from the workbook in ``folder``."""
    from carparam.model.parameters import read_model_parameters

    return DoubleTrackModel(read_model_parameters(folder))


def lap_envelopes(model: DoubleTrackModel, folder, options: LapOptions) -> list[CachedEnvelope]:
    """The envelopes the lap needs: one at ``grip_scale``, or one per sector with ``sector_grip``."""
    scales = (
        [options.grip_scale] if options.sector_grip is None else [options.grip_scale * g for g in options.sector_grip]
    )
    built: dict[float, CachedEnvelope] = {}
    out = []
    for g in scales:
        if g not in built:
            built[g] = cached_envelope(
                model, folder, n_speeds=options.n_speeds, n_directions=options.n_directions, grip_scale=g
            )
        out.append(built[g])
    return out


def drive_lap(envelopes: list[CachedEnvelope], track: Track, model: DoubleTrackModel, options: LapOptions) -> LapResult:
    """The QSS lap on ``track`` with the envelopes of :func:`lap_envelopes`.

    A hybrid's motor (the workbook's ``motor_*`` keys) deploys by its rule until its energy budget is
    spent (:mod:`carparam.laptime.deployment`; the engine-only envelope is built on the same grid).

    Raises
    ------
    StageError
        Per-sector grip on a car with a motor (the budgeted lap runs on one grip).
    """
    p = model.params
    upshifts = Upshifts.from_model(model, top_speed_m_s=envelopes[0].envelope.top_speed_m_s)
    if p.motor is not None:
        from carparam.laptime.deployment import budgeted_lap

        if options.sector_grip is not None:
            raise StageError(
                f"sector_grip {list(options.sector_grip)} on a car with an electric motor: the lap under the "
                "motor's energy budget runs on one grip; expected no sector_grip (use grip_scale)"
            )
        deployed = budgeted_lap(
            model,
            envelopes[0].envelope,
            track,
            n_speeds=options.n_speeds,
            n_directions=options.n_directions,
            sectors_m=options.sectors_m,
            shift_speed_m_s=p.shift_wheel_speed_rad_s * p.rolling_radius_rear_m,
            standing_start=options.standing_start,
            upshifts=upshifts,
        )
        assert deployed is not None  # the model has a motor
        return deployed.lap
    return simulate_lap(
        envelopes[0].envelope,
        track,
        sectors_m=options.sectors_m,
        shift_speed_m_s=p.shift_wheel_speed_rad_s * p.rolling_radius_rear_m,
        standing_start=options.standing_start,
        upshifts=upshifts,
        sector_envelopes=None if options.sector_grip is None else [e.envelope for e in envelopes],
    )


def _file_sha256(path: str | None) -> str | None:
    return None if path is None else hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_compare(options: LapOptions, track: Track) -> OtherLap | None:
    """The lap of ``options.compare`` on the same track (refused if it is on another), or None."""
    if options.compare is None:
        return None
    return read_other_lap(
        options.compare, track=track.name, length_m=track.length_m, track_sha256=_file_sha256(track.source)
    )


def write_outputs(
    lap, track, envelopes, model, folder, options: LapOptions, other: OtherLap | None, racing: RacingLine | None = None
) -> dict:
    """The lap's files beside the workbook (``carparam.laptime.outputs``), energy and the line included."""
    from carparam.laptime.energy import lap_energy, workbook_drivetrain_efficiency
    from carparam.laptime.outputs import write_lap_outputs

    energy = lap_energy(model, lap, drivetrain_efficiency=workbook_drivetrain_efficiency(folder))
    extra = {
        "track_file": track.source,
        "track_sha256": _file_sha256(track.source),
        "line": options.line,
        **({} if racing is None else racing_line_summary(racing)),
        "standing_start": options.standing_start,
        "grip_scale": options.grip_scale,
        "sector_grip": None if options.sector_grip is None else list(options.sector_grip),
        "elevation": track.elevation_m is not None,
        "banking": track.banking_rad is not None,
        "envelope_cache": [str(e.path) for e in envelopes],
        "options": {k: getattr(model.options, k) for k in model.options.__dataclass_fields__},
    }
    paths = write_lap_outputs(
        lap,
        track,
        envelopes[0].envelope,
        folder,
        assumptions=model.params.assumptions,
        extra=extra,
        energy=energy,
        other=other,
    )
    if racing is not None and racing.method != "centre":
        from carparam.laptime.line_outputs import write_line_outputs

        paths.update(write_line_outputs(racing, Path(paths["summary"]).parent))
    return paths


def racing_line_summary(racing: RacingLine) -> dict:
    """The line's entries of ``summary.json``: margin, largest offset, solver statistics."""
    return {
        "line_margin_m": racing.margin_m,
        "line_max_offset_m": racing.max_offset_m,
        "line_length_m": racing.track.length_m,
        "line_stats": racing.stats,
    }


def run_laptime(folder: str | os.PathLike, track_path: str | os.PathLike, options: LapOptions = LapOptions()) -> LapRun:
    """One lap of the car whose workbook is in ``folder`` on the track file ``track_path``.

    Raises
    ------
    InputFileError
        Bad track file (first), missing workbook files, a ``--compare`` folder on another track.
    StageError
        Bad options, a point where the car cannot hold a speed.
    """
    folder = Path(folder)
    if not (folder / "parameters.json").is_file():
        raise InputFileError("no parameters.json; expected a car output folder", folder)
    centre = read_lap_track(track_path, options)
    other = read_compare(options, centre)
    model = load_model(folder)
    envelopes = lap_envelopes(model, folder, options)
    racing = line_track(
        centre, options.line, margin_m=options.line_margin_m, envelope=envelopes[0].envelope, params=model.params
    )
    track = racing.track
    lap = drive_lap(envelopes, track, model, options)
    paths = write_outputs(lap, track, envelopes, model, folder, options, other, racing)
    return LapRun(lap, track, paths, tuple(e.hit for e in envelopes))
