"""Track files: a closed circuit as distance and curvature on a uniform grid.

Two CSV formats (``#`` starts a comment line; the TUMFTM header ``# x_m,y_m,...`` is read as the
header):

* centre line ``x_m,y_m,w_tr_right_m,w_tr_left_m`` (the TUMFTM racetrack-database format): points
  along the centre line [m], first point not repeated (a last point equal to the first is accepted
  as the closure). Heading and curvature come from a fit of the chords' directions with a penalty
  on the curvature's jumps (:mod:`carparam.laptime.curvature`): ``smoothing_m`` is the survey noise
  of the points (their standard deviation about the true line) [m];
* distance/curvature ``s_m,kappa_1pm``: distance from the start [m], strictly increasing from 0,
  curvature [1/m] (left turn +); the last row is the closure (its ``s_m`` the lap length, its
  curvature the first row's). Checked for closure by integrating heading and position.

:func:`read_track` opens a file; :func:`parse_track` does the work on its text.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from carparam.errors import InputFileError
from carparam.laptime.curvature import centre_line_positions, fit_centre_line

__all__ = ["Track", "read_track", "parse_track", "track_from_centre_line", "TRACK_DEFAULTS"]

TRACK_DEFAULTS = {
    "spacing_m": 1.0,  # output grid [m]
    "smoothing_m": 0.05,  # survey noise of the centre-line points (standard deviation) [m]
    "closure_gap_factor": 3.0,  # a closing gap above this x median spacing: an open line
    "heading_tolerance_rad": 0.05,  # distance/curvature files: |total heading - 2 pi|
    "position_tolerance_m": 5.0,  # distance/curvature files: integrated closing gap
    "duplicate_m": 1e-3,  # consecutive points closer than this: duplicates
}

CENTRE_COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")
CURVATURE_COLUMNS = ("s_m", "kappa_1pm")


@dataclass(frozen=True)
class Track:
    """A closed circuit on a uniform distance grid (SI).

    Attributes
    ----------
    name : str
    s_m : ndarray, shape (n,)
        Distance of each point from the start line [m]; the lap closes at ``length_m``.
    kappa_1pm : ndarray, shape (n,)
        Curvature [1/m] (left +).
    x_m, y_m : ndarray, shape (n,)
        Positions (from the file or integrated) [m].
    length_m : float
    smoothing_m : float or None
        Survey noise the curvature fit assumed [m] (None: curvature given).
    width_right_m, width_left_m : ndarray, shape (n,), or None
        Track half-widths right and left of the line [m] (None: the file has none).
    """

    name: str
    s_m: np.ndarray
    kappa_1pm: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    length_m: float
    smoothing_m: float | None = None
    width_right_m: np.ndarray | None = None
    width_left_m: np.ndarray | None = None

    @property
    def spacing_m(self) -> float:
        return float(self.length_m / len(self.s_m))


def _read_columns(text: str, where) -> tuple[list[str], np.ndarray]:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    header, start = None, 0
    for i, ln in enumerate(lines):
        s = ln.strip()
        if s.startswith("#"):
            cand = [c.strip() for c in s.lstrip("#").split(",")]
            if set(cand) & set(CENTRE_COLUMNS + CURVATURE_COLUMNS):
                header = cand
            continue
        if header is None:
            header = [c.strip() for c in s.split(",")]
            start = i + 1
        else:
            start = i
        break
    else:
        raise InputFileError("no data rows; expected a header and at least 4 points", where)
    if header is None:
        raise InputFileError("no header; expected x_m,y_m,w_tr_right_m,w_tr_left_m or s_m,kappa_1pm", where)
    rows = []
    for k, ln in enumerate(lines[start:], start=start):
        if ln.strip().startswith("#"):
            continue
        parts = [p.strip() for p in ln.split(",")]
        if len(parts) != len(header):
            raise InputFileError(
                f"row {k + 1} has {len(parts)} fields; expected {len(header)} ({','.join(header)})", where
            )
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise InputFileError(f"row {k + 1} = {ln.strip()!r}; expected numbers", where) from None
    return header, np.array(rows, dtype=float).reshape(-1, len(header))


def _segments_intersect(x, y, where, closed=True):
    """Raise if two non-adjacent segments of the (closed) polyline cross."""
    px, py = x, y
    qx, qy = np.roll(x, -1), np.roll(y, -1)
    n = len(x) if closed else len(x) - 1
    px, py, qx, qy = px[:n], py[:n], qx[:n], qy[:n]
    s_along = np.concatenate([[0.0], np.cumsum(np.hypot(qx - px, qy - py))])
    chunk = 400
    for i0 in range(0, n, chunk):
        i = np.arange(i0, min(n, i0 + chunk))[:, None]
        j = np.arange(n)[None, :]
        a1x, a1y, a2x, a2y = px[i], py[i], qx[i], qy[i]
        b1x, b1y, b2x, b2y = px[j], py[j], qx[j], qy[j]

        def orient(ax_, ay_, bx_, by_, cx_, cy_):
            return (bx_ - ax_) * (cy_ - ay_) - (by_ - ay_) * (cx_ - ax_)

        d1 = orient(a1x, a1y, a2x, a2y, b1x, b1y)
        d2 = orient(a1x, a1y, a2x, a2y, b2x, b2y)
        d3 = orient(b1x, b1y, b2x, b2y, a1x, a1y)
        d4 = orient(b1x, b1y, b2x, b2y, a2x, a2y)
        cross = (d1 * d2 < 0) & (d3 * d4 < 0)
        gap = np.abs(i - j)
        adjacent = (gap <= 1) | (gap >= n - 1) if closed else (gap <= 1)
        cross &= ~adjacent & (j > i)
        if cross.any():
            a, b = np.argwhere(cross)[0]
            a += i0
            raise InputFileError(
                f"the line crosses itself: segment at s = {s_along[a]:.1f} m crosses the one at "
                f"s = {s_along[b]:.1f} m; expected a simple closed circuit",
                where,
            )


def track_from_centre_line(
    x,
    y,
    *,
    name: str = "track",
    smoothing_m: float | None = None,
    spacing_m: float | None = None,
    where=None,
    width_right_m=None,
    width_left_m=None,
) -> Track:
    """Build a :class:`Track` from centre-line points (closed, first point not repeated) [m].

    Heading and curvature come from :func:`carparam.laptime.curvature.fit_centre_line` with the
    survey noise ``smoothing_m`` [m]; positions are the fitted line's; the widths [m] (per point,
    optional) are interpolated along it.

    Raises
    ------
    InputFileError
        NaN, fewer than 4 points, duplicate consecutive points, an open line (closing gap above
        ``closure_gap_factor`` x the median spacing), a self-intersecting line.
    """
    d = TRACK_DEFAULTS
    smoothing_m = d["smoothing_m"] if smoothing_m is None else float(smoothing_m)
    spacing_m = d["spacing_m"] if spacing_m is None else float(spacing_m)
    where = where or name
    x, y = np.asarray(x, float), np.asarray(y, float)
    if smoothing_m < 0 or not spacing_m > 0:
        raise InputFileError(f"smoothing_m = {smoothing_m}, spacing_m = {spacing_m}; expected >= 0 and > 0", where)
    bad = ~(np.isfinite(x) & np.isfinite(y))
    if bad.any():
        raise InputFileError(f"NaN or non-finite coordinate at row {int(np.argmax(bad)) + 1}; expected numbers", where)
    if len(x) >= 2 and np.hypot(x[-1] - x[0], y[-1] - y[0]) < d["duplicate_m"]:
        x, y = x[:-1], y[:-1]  # closure point repeated
        width_right_m = None if width_right_m is None else width_right_m[:-1]
        width_left_m = None if width_left_m is None else width_left_m[:-1]
    if len(x) < 4:
        raise InputFileError(f"{len(x)} points; expected at least 4", where)
    seg = np.hypot(np.diff(x), np.diff(y))
    s_pts = np.concatenate([[0.0], np.cumsum(seg)])
    dup = np.nonzero(seg < d["duplicate_m"])[0]
    if len(dup):
        k = int(dup[0])
        raise InputFileError(
            f"duplicate points: rows {k + 1} and {k + 2} at ({x[k]:.3f}, {y[k]:.3f}) m "
            f"(s = {s_pts[k]:.1f} m); expected distinct consecutive points",
            where,
        )
    gap = float(np.hypot(x[0] - x[-1], y[0] - y[-1]))
    med = float(np.median(seg))
    if gap > d["closure_gap_factor"] * med:
        raise InputFileError(
            f"open line: the gap from the last point back to the first is {gap:.1f} m against a "
            f"median spacing of {med:.1f} m; expected a closed circuit (first point not repeated)",
            where,
        )
    _segments_intersect(x, y, where)
    fit = fit_centre_line(x, y, noise_m=smoothing_m)
    length = fit.length_m
    n = max(4, int(round(length / spacing_m)))
    s = np.arange(n) * (length / n)
    kappa = fit.curvature(s)
    px, py = centre_line_positions(fit, x, y, s)
    widths = {}
    if width_right_m is not None and width_left_m is not None:
        for key, w in (("width_right_m", width_right_m), ("width_left_m", width_left_m)):
            w = np.asarray(w, float)[: len(fit.point_s_m)]
            widths[key] = np.interp(s, fit.point_s_m, w, period=length)
    return Track(name, s, kappa, np.asarray(px), np.asarray(py), length, smoothing_m, **widths)


def _track_from_curvature(s, kappa, *, name, spacing_m, where) -> Track:
    d = TRACK_DEFAULTS
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(kappa))):
        k = int(np.argmax(~(np.isfinite(s) & np.isfinite(kappa))))
        raise InputFileError(f"NaN or non-finite value at row {k + 1}; expected numbers", where)
    if len(s) < 4:
        raise InputFileError(f"{len(s)} rows; expected at least 4", where)
    if s[0] != 0.0:
        raise InputFileError(f"first s_m = {s[0]}; expected 0", where)
    ds = np.diff(s)
    if np.any(ds <= 0):
        k = int(np.argmax(ds <= 0))
        raise InputFileError(
            f"s_m not strictly increasing at rows {k + 1}-{k + 2} ({s[k]} m, {s[k + 1]} m): duplicate "
            "or reversed points; expected increasing distance",
            where,
        )
    length = float(s[-1])
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    x = np.concatenate([[0.0], np.cumsum(np.cos(0.5 * (heading[1:] + heading[:-1])) * ds)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(0.5 * (heading[1:] + heading[:-1])) * ds)])
    turn = heading[-1]
    gap = float(np.hypot(x[-1], y[-1]))
    if abs(abs(turn) - 2 * np.pi) > d["heading_tolerance_rad"] or gap > d["position_tolerance_m"]:
        raise InputFileError(
            f"open line: the curvature turns the heading by {np.degrees(turn):.1f} deg and ends "
            f"{gap:.1f} m from the start; expected a closed circuit (+-360 deg, back at the start "
            f"within {d['position_tolerance_m']} m)",
            where,
        )
    _segments_intersect(x[:-1], y[:-1], where)
    n = max(4, int(round(length / spacing_m)))
    sg = np.arange(n) * (length / n)
    return Track(name, sg, np.interp(sg, s, kappa), np.interp(sg, s, x), np.interp(sg, s, y), length, None)


def parse_track(
    text: str, *, name: str = "track", smoothing_m: float | None = None, spacing_m: float | None = None, where=None
) -> Track:
    """Parse a track CSV (either format, see the module docstring).

    Raises
    ------
    InputFileError
        Missing columns, NaN, duplicate points, an open or self-intersecting line.
    """
    where = where or name
    header, data = _read_columns(text, where)
    spacing = TRACK_DEFAULTS["spacing_m"] if spacing_m is None else spacing_m
    if set(CENTRE_COLUMNS[:2]) <= set(header):
        missing = [c for c in CENTRE_COLUMNS if c not in header]
        if missing:
            raise InputFileError(f"columns {header} lack {missing}; expected {','.join(CENTRE_COLUMNS)}", where)
        return track_from_centre_line(
            data[:, header.index("x_m")],
            data[:, header.index("y_m")],
            name=name,
            smoothing_m=smoothing_m,
            spacing_m=spacing,
            where=where,
            width_right_m=data[:, header.index("w_tr_right_m")],
            width_left_m=data[:, header.index("w_tr_left_m")],
        )
    if set(CURVATURE_COLUMNS) <= set(header):
        return _track_from_curvature(
            data[:, header.index("s_m")], data[:, header.index("kappa_1pm")], name=name, spacing_m=spacing, where=where
        )
    raise InputFileError(
        f"columns {header}; expected {','.join(CENTRE_COLUMNS)} (centre line) or "
        f"{','.join(CURVATURE_COLUMNS)} (distance/curvature)",
        where,
    )


def read_track(path: str | os.PathLike, *, smoothing_m: float | None = None, spacing_m: float | None = None) -> Track:
    """Read a track CSV file (see :func:`parse_track`)."""
    p = Path(path)
    if not p.is_file():
        raise InputFileError("track file not found", p)
    return parse_track(p.read_text(), name=p.stem, smoothing_m=smoothing_m, spacing_m=spacing_m, where=str(p))


def write_curvature_csv(track: Track) -> str:
    """The track as a distance/curvature CSV text (the closure row included)."""
    buf = io.StringIO()
    buf.write("s_m,kappa_1pm\n")
    for s, k in zip(track.s_m, track.kappa_1pm):
        buf.write(f"{s:.4f},{k:.8f}\n")
    buf.write(f"{track.length_m:.4f},{track.kappa_1pm[0]:.8f}\n")
    return buf.getvalue()
