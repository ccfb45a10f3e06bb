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

Either format may add ``z_m`` (elevation [m]) and ``banking_rad`` (cross slope [rad], > 0 when the
road's left edge is lower); both are resampled onto the lap grid. Every row error names its line in
the file as an editor counts it (comments, blank and header lines included), and a file written
with decimal commas (``12,5;3,0;...``) gets a hint.

:func:`read_track` opens a file; :func:`parse_track` does the work on its text.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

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
#: optional columns of either format: elevation [m] and banking (cross slope; > 0: the road's left edge
#: lower than its right, which helps a left turn) [rad]
OPTIONAL_COLUMNS = ("z_m", "banking_rad")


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
    elevation_m : ndarray, shape (n,), optional
        Height of each point (``z_m`` column) [m]; None: flat.
    banking_rad : ndarray, shape (n,), optional
        Cross slope of the road (``banking_rad`` column; > 0 helps a left turn) [rad]; None: level.
    source : str, optional
        The file read (errors name it).
    point_line : ndarray of int, shape (n,), optional
        Line in the file of the point nearest each grid point (1-based).
    point_radius_m : ndarray, shape (n,), optional
        Radius as read there [m]: of the circle through the file's three points around it
        (centre-line files) or ``1 / |kappa_1pm|`` of the row (curvature files); inf on a straight.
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
    elevation_m: np.ndarray | None = None
    banking_rad: np.ndarray | None = None
    source: str | None = None
    point_line: np.ndarray | None = None
    point_radius_m: np.ndarray | None = None
    width_right_m: np.ndarray | None = None
    width_left_m: np.ndarray | None = None

    @property
    def spacing_m(self) -> float:
        return float(self.length_m / len(self.s_m))

    @property
    def slope_rad(self) -> np.ndarray:
        """Road slope at each point, ``atan(dz/ds)`` (periodic central difference; > 0 uphill) [rad]."""
        if self.elevation_m is None:
            return np.zeros(len(self.s_m))
        z = self.elevation_m
        return np.arctan((np.roll(z, -1) - np.roll(z, 1)) / (2.0 * self.spacing_m))


_DECIMAL_COMMA = re.compile(r"\d,\d")


def _decimal_comma_hint(line: str, *, header: bool = False) -> str:
    """A hint for a line written with decimal commas (``;``- or tab-separated), else ''."""
    if (";" in line or "\t" in line) and (header or _DECIMAL_COMMA.search(line)):
        return (
            " (it looks like decimal commas: write numbers with a '.' decimal point and separate the "
            "columns with ',', e.g. 12.5,3.0,5.0,5.0)"
        )
    return ""


@dataclass(frozen=True)
class _Columns:
    """The data of a track CSV: header, one row per point and each row's line in the file (1-based)."""

    header: list[str]
    data: np.ndarray
    line: np.ndarray


def _read_columns(text: str, where) -> _Columns:
    """Header and data rows; every line number counts as an editor does (comments, blanks, header)."""
    header: list[str] | None = None
    rows: list[list[float]] = []
    line_no: list[int] = []
    known = set(CENTRE_COLUMNS + CURVATURE_COLUMNS + OPTIONAL_COLUMNS)
    for k, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            cand = [c.strip() for c in s.lstrip("#").split(",")]
            if header is None and set(cand) & known:
                header = cand
            continue
        if header is None:
            header = [c.strip() for c in s.split(",")]
            if not set(header) & known and _decimal_comma_hint(s, header=True):
                raise InputFileError(
                    f"header {s!r}; expected the columns x_m,y_m,w_tr_right_m,w_tr_left_m (centre line) or "
                    f"s_m,kappa_1pm (distance/curvature){_decimal_comma_hint(s, header=True)}",
                    where,
                    line=k,
                )
            continue
        parts = [p.strip() for p in s.split(",")]
        if len(parts) != len(header):
            raise InputFileError(
                f"{len(parts)} fields in {s!r}; expected {len(header)} ({','.join(header)}){_decimal_comma_hint(s)}",
                where,
                line=k,
            )
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise InputFileError(f"{s!r}; expected numbers{_decimal_comma_hint(s)}", where, line=k) from None
        line_no.append(k)
    if header is None or not rows:
        raise InputFileError("no data rows; expected a header and at least 4 points", where)
    return _Columns(header, np.array(rows, dtype=float).reshape(-1, len(header)), np.array(line_no, dtype=int))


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


def _track_from_curvature(s, kappa, *, name, spacing_m, where, lines=None) -> Track:
    d = TRACK_DEFAULTS
    lines = np.arange(1, len(s) + 1) if lines is None else lines
    if len(s) < 4:
        raise InputFileError(f"{len(s)} rows; expected at least 4", where)
    if s[0] != 0.0:
        raise InputFileError(f"first s_m = {s[0]}; expected 0", where, line=int(lines[0]))
    ds = np.diff(s)
    if np.any(ds <= 0):
        k = int(np.argmax(ds <= 0))
        raise InputFileError(
            f"s_m not strictly increasing at lines {lines[k]}-{lines[k + 1]} ({s[k]} m, {s[k + 1]} m): duplicate "
            "or reversed points; expected increasing distance",
            where,
            line=int(lines[k + 1]),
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


def _check_rows(cols: _Columns, where, *, centre: bool) -> None:
    """Non-finite values and repeated consecutive points, each at its line in the file."""
    bad = ~np.isfinite(cols.data).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        col = cols.header[int(np.argmax(~np.isfinite(cols.data[k])))]
        raise InputFileError(
            f"NaN or non-finite value in {col} = {cols.data[k, cols.header.index(col)]}; expected numbers",
            where,
            line=int(cols.line[k]),
        )
    if not centre:
        return
    x, y = cols.data[:, cols.header.index("x_m")], cols.data[:, cols.header.index("y_m")]
    dup = np.nonzero(np.hypot(np.diff(x), np.diff(y)) < TRACK_DEFAULTS["duplicate_m"])[0]
    if len(dup):
        k = int(dup[0])
        raise InputFileError(
            f"duplicate points: lines {cols.line[k]} and {cols.line[k + 1]} at ({x[k]:.3f}, {y[k]:.3f}) m; "
            "expected distinct consecutive points",
            where,
            line=int(cols.line[k + 1]),
        )


def _three_point_radius(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Radius of the circle through each point and its two neighbours on the closed line [m] (inf: straight)."""
    ax, ay = np.roll(x, 1) - x, np.roll(y, 1) - y
    bx, by = np.roll(x, -1) - x, np.roll(y, -1) - y
    cross = np.abs(ax * by - ay * bx)  # twice the triangle's area
    sides = np.hypot(ax, ay) * np.hypot(bx, by) * np.hypot(bx - ax, by - ay)
    with np.errstate(divide="ignore"):
        return np.where(cross > 1e-12 * sides ** (2 / 3), sides / np.maximum(2.0 * cross, 1e-300), np.inf)


def _with_profile(track: Track, cols: _Columns, s_rows: np.ndarray, radius_rows: np.ndarray, where) -> Track:
    """The track with what the file says at each grid point: optional ``z_m`` / ``banking_rad``, the
    nearest row's line and radius as read (rows at distances ``s_rows`` [m])."""
    nearest = np.searchsorted(s_rows, track.s_m, side="right") - 1
    up = np.minimum(nearest + 1, len(s_rows) - 1)
    nearest = np.where(np.abs(s_rows[up] - track.s_m) < np.abs(track.s_m - s_rows[nearest]), up, nearest)
    out: dict[str, Any] = {"point_line": cols.line[nearest], "point_radius_m": radius_rows[nearest]}
    for col, field in (("z_m", "elevation_m"), ("banking_rad", "banking_rad")):
        if col not in cols.header:
            continue
        vals = cols.data[: len(s_rows), cols.header.index(col)]
        if col == "banking_rad" and np.any(np.abs(vals) >= np.pi / 4):
            k = int(np.argmax(np.abs(vals) >= np.pi / 4))
            raise InputFileError(
                f"banking_rad = {vals[k]}; expected a cross slope in radians, |banking| < pi/4 (45 deg)",
                where,
                line=int(cols.line[k]),
            )
        out[field] = np.interp(track.s_m, s_rows, vals, period=track.length_m)
    return replace(track, **out)


def parse_track(
    text: str, *, name: str = "track", smoothing_m: float | None = None, spacing_m: float | None = None, where=None
) -> Track:
    """Parse a track CSV (either format, see the module docstring).

    Raises
    ------
    InputFileError
        Missing columns, NaN, duplicate points, an open or self-intersecting line; a row error names
        its line in the file (1-based, comment and header lines counted).
    """
    where = where or name
    cols = _read_columns(text, where)
    header, data = cols.header, cols.data
    spacing = TRACK_DEFAULTS["spacing_m"] if spacing_m is None else spacing_m
    if set(CENTRE_COLUMNS[:2]) <= set(header):
        missing = [c for c in CENTRE_COLUMNS if c not in header]
        if missing:
            raise InputFileError(f"columns {header} lack {missing}; expected {','.join(CENTRE_COLUMNS)}", where)
        _check_rows(cols, where, centre=True)
        x, y = data[:, header.index("x_m")], data[:, header.index("y_m")]
        track = track_from_centre_line(
            x,
            y,
            name=name,
            smoothing_m=smoothing_m,
            spacing_m=spacing,
            where=where,
            width_right_m=data[:, header.index("w_tr_right_m")],
            width_left_m=data[:, header.index("w_tr_left_m")],
        )
        chord = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
        closing = float(np.hypot(x[0] - x[-1], y[0] - y[-1]))
        s_rows = chord * track.length_m / (chord[-1] + closing)
        return _with_profile(track, cols, s_rows, _three_point_radius(x, y), where)
    if set(CURVATURE_COLUMNS) <= set(header):
        _check_rows(cols, where, centre=False)
        s = data[:, header.index("s_m")]
        track = _track_from_curvature(
            s, data[:, header.index("kappa_1pm")], name=name, spacing_m=spacing, where=where, lines=cols.line
        )
        kappa = np.abs(data[:-1, header.index("kappa_1pm")])
        with np.errstate(divide="ignore"):
            return _with_profile(track, cols, s[:-1], np.where(kappa > 0, 1.0 / kappa, np.inf), where)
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
    track = parse_track(p.read_text(), name=p.stem, smoothing_m=smoothing_m, spacing_m=spacing_m, where=str(p))
    return replace(track, source=str(p))


def write_curvature_csv(track: Track) -> str:
    """The track as a distance/curvature CSV text (the closure row included)."""
    buf = io.StringIO()
    buf.write("s_m,kappa_1pm\n")
    for s, k in zip(track.s_m, track.kappa_1pm):
        buf.write(f"{s:.4f},{k:.8f}\n")
    buf.write(f"{track.length_m:.4f},{track.kappa_1pm[0]:.8f}\n")
    return buf.getvalue()
