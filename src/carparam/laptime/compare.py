"""Two laps on one track: read another output folder's lap and the time delta over distance.

``--compare OTHER_OUT`` names another car's output folder, or the same car's folder before a setup
change (a copy of it), or the lap folder itself (``<out>/<car>/laptime/<track>``). Its lap must be
on the same track: the same track file content (sha256 in ``summary.json``), or, for a copy of the
file, the same name and a length within ``COMPARE_DEFAULTS["length_tolerance"]``; anything else is
refused with both tracks named.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from carparam.errors import InputFileError
from carparam.laptime.qss import LapResult

__all__ = ["COMPARE_DEFAULTS", "OtherLap", "read_other_lap", "time_delta"]

COMPARE_DEFAULTS = {"length_tolerance": 0.005}  # relative lap-length difference of a copied track file


@dataclass(frozen=True)
class OtherLap:
    """The lap of another output folder (SI).

    Attributes
    ----------
    label : str
        Its folder, for legends.
    folder : Path
        Its lap folder.
    s_m, time_s, speed_m_s : ndarray
    lap_time_s : float
    """

    label: str
    folder: Path
    s_m: np.ndarray
    time_s: np.ndarray
    speed_m_s: np.ndarray
    lap_time_s: float


def _lap_folder(other: Path, track: str) -> Path:
    if (other / "summary.json").is_file() and (other / "lap.csv").is_file():
        return other
    candidate = other / "laptime" / track
    if (candidate / "summary.json").is_file():
        return candidate
    laps = sorted(p.parent.name for p in other.glob("laptime/*/summary.json"))
    if laps:
        raise InputFileError(
            f"--compare: its laps are on {', '.join(repr(t) for t in laps)}, not on {track!r}; expected a lap "
            f"on the same track (run the lap of that folder's car on {track!r} first)",
            other,
        )
    raise InputFileError(
        f"--compare: no lap here (no laptime/{track}/summary.json); expected a car output folder with a lap on "
        f"{track!r} or its lap folder",
        other,
    )


def read_other_lap(other: str | os.PathLike, *, track: str, length_m: float, track_sha256: str | None) -> OtherLap:
    """The lap in ``other`` on the track ``track`` (length ``length_m`` [m], file sha256).

    Raises
    ------
    InputFileError
        No lap there, or a lap on another track (names both).
    """
    folder = _lap_folder(Path(other), track)
    summary = json.loads((folder / "summary.json").read_text())
    same_file = track_sha256 is not None and summary.get("track_sha256") == track_sha256
    tol = COMPARE_DEFAULTS["length_tolerance"]
    same_copy = summary.get("track") == track and abs(float(summary.get("length", 0.0)) / length_m - 1.0) <= tol
    if not (same_file or same_copy):
        raise InputFileError(
            f"--compare: its lap is on track {summary.get('track')!r} ({float(summary.get('length', 0.0)):.1f} m), "
            f"this one on {track!r} ({length_m:.1f} m); expected a lap on the same track (the same file, or "
            f"the same name and a length within {tol * 100:g} %)",
            folder,
        )
    data = np.genfromtxt(folder / "lap.csv", delimiter=",", names=True)
    return OtherLap(str(other), folder, data["s_m"], data["time_s"], data["speed_m_s"], float(summary["lap_time"]))


def time_delta(lap: LapResult, other: OtherLap, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """This lap's elapsed time minus the other's at each of this lap's points [s] (and the other's speed).

    The other lap is read at the same fraction of its own length (copies of a track may differ in
    length by the spline's resampling); the finish line closes both at their lap times.
    """
    other_len = float(other.s_m[-1] + (other.s_m[1] - other.s_m[0]))
    frac = np.append(other.s_m, other_len) / other_len
    t_other = np.interp(lap.s_m / length_m, frac, np.append(other.time_s, other.lap_time_s))
    v_other = np.interp(lap.s_m / length_m, frac[:-1], other.speed_m_s)
    return lap.time_s - t_other, v_other
