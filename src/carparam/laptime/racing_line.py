"""Racing lines inside the track widths: centre line, minimum curvature, minimum time.

A line is the centre line shifted along its left normal by an offset ``n(s)`` [m] (left +), inside
``-(w_right - margin) <= n <= w_left - margin`` (the widths of the track file less the margin: half
the car's track plus a safety distance, :func:`default_line_margin_m`).

* ``centre``: ``n = 0``.
* ``min-curvature`` (Heilmeier et al. 2019, their formulation on a uniform grid of step ``h``): the
  line's points ``r_i = p_i + n_i N_i`` (``p`` centre line, ``N`` unit left normal), curvature
  ``kappa_i = (r'_i x r''_i) / |r'_i|^3`` with central differences ``r'_i = (r_{i+1} - r_{i-1}) / 2h``,
  ``r''_i = (r_{i+1} - 2 r_i + r_{i-1}) / h^2``, minimise ``sum kappa_i^2`` inside the bounds. Linearised
  about the current line (each ``kappa_i`` depends on three offsets: a sparse Jacobian, all of it;
  holding ``r'`` fixed as in the paper reads an offset outwards on a circle as more curved and
  drives the line to the inside), that is a QP with box bounds only, solved by projected Newton (:func:`solve_box_qp`: sparse, about 10 steps; on the
  shipped circuit CasADi's OSQP did not converge in 2e5 iterations and HiGHS took 30 s for the same
  QP, qrqp stopped 5 % above the optimum); ``r'`` is then updated from the new line and the QP solved
  again until the offsets move less than ``tolerance_m`` (their "iterative QP").
* ``min-time``: :mod:`carparam.laptime.min_time` (optimal control on the QSS lap's envelope
  tables, started from the minimum-curvature line), then a line search on the QSS lap time between
  the two lines (:func:`_min_time_line`): the published line is never slower than the
  minimum-curvature line, and ``stats`` say which weight was kept, the lap of every weight tried,
  the optimiser's line's own lap and whether IPOPT converged.

The line becomes a :class:`~carparam.laptime.track.Track` of its own (its own distance and
curvature, by the centre-line fit of :mod:`carparam.laptime.curvature` on exact points), which
:func:`carparam.laptime.qss.simulate_lap` laps.

References
----------
A. Heilmeier, A. Wischnewski, L. Hermansdorfer, J. Betz, M. Lienkamp, B. Lohmann, "Minimum curvature
trajectory planning and control for an autonomous race car", Vehicle System Dynamics 58(10), 2020
(online 2019), doi:10.1080/00423114.2019.1631455.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from carparam.errors import InputFileError
from carparam.laptime.track import Track, track_from_centre_line

__all__ = [
    "LINE_DEFAULTS",
    "LINE_METHODS",
    "RacingLine",
    "compute_racing_line",
    "require_widths",
    "default_line_margin_m",
    "line_frame",
]

LINE_METHODS = ("centre", "min-curvature", "min-time")

LINE_DEFAULTS: dict[str, Any] = {
    "safety_m": 0.5,  # distance kept from the track edge beyond half the car's track [m]
    "step_m": 2.5,  # grid of the line optimisation [m]
    "iterations": 8,  # most re-linearisations of the minimum-curvature QP
    "tolerance_m": 0.01,  # the QP iteration stops when no offset moves more than this [m]
    "min_time_step_m": 5.0,  # grid of the minimum-time problem [m]
    "blend": (0.5, 0.75, 0.9, 1.0),  # weights of the optimiser's lines against min-curvature in the line search
}


@dataclass(frozen=True)
class RacingLine:
    """A racing line (SI).

    Attributes
    ----------
    method : str
        One of :data:`LINE_METHODS`.
    offset_m : ndarray, shape (n,)
        Lateral offset from the centre line at each point of the centre-line track [m] (left +).
    x_m, y_m : ndarray, shape (n,)
        The line's position at those points [m].
    track : Track
        The line as a track (its own distance, curvature and positions), for ``simulate_lap``.
    margin_m : float
        Distance kept from each track edge [m].
    max_offset_m : float
        Largest |offset| [m].
    stats : dict
        Solver statistics (iterations, status, objective); no timings.
    centre : Track or None
        The centre-line track the offsets are measured from (its ``s_m``, ``x_m``, ``y_m``).
    """

    method: str
    offset_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    track: Track
    margin_m: float
    max_offset_m: float
    stats: dict = field(default_factory=dict)
    centre: Track | None = None


def default_line_margin_m(params, safety_m: float | None = None) -> float:
    """Half the car's wider track plus ``safety_m`` [m] (``params``: ``ModelParameters``)."""
    safety = LINE_DEFAULTS["safety_m"] if safety_m is None else float(safety_m)
    return 0.5 * max(params.track_front_m, params.track_rear_m) + safety


@dataclass(frozen=True)
class LineFrame:
    """The centre line on the optimisation grid: points, unit left normals, bounds (SI)."""

    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    normal_x: np.ndarray
    normal_y: np.ndarray
    heading_rad: np.ndarray
    kappa_1pm: np.ndarray
    lower_m: np.ndarray  # most negative offset (right) [m]
    upper_m: np.ndarray  # most positive offset (left) [m]
    step_m: float
    length_m: float


def _heading(track: Track) -> np.ndarray:
    x, y = track.x_m, track.y_m
    dx = np.roll(x, -1) - np.roll(x, 1)
    dy = np.roll(y, -1) - np.roll(y, 1)
    return np.unwrap(np.arctan2(dy, dx))


def require_widths(track: Track, method: str) -> None:
    """Refuse a line ``method`` other than ``centre`` on a track without widths (its file named).

    Raises
    ------
    InputFileError
        The track (a distance/curvature file) has no width columns ``w_tr_right_m``, ``w_tr_left_m``.
    """
    if method != "centre" and (track.width_left_m is None or track.width_right_m is None):
        raise InputFileError(
            f"the track has no widths (no columns w_tr_right_m, w_tr_left_m: a distance/curvature file); "
            f"line {method!r} needs a centre-line file x_m,y_m,w_tr_right_m,w_tr_left_m (or line 'centre')",
            track.source or track.name,
        )


def _check_widths(track: Track, margin_m: float, car_width_m: float | None, method: str):
    require_widths(track, method)
    left, right = track.width_left_m, track.width_right_m
    if left is None or right is None:  # the centre line needs none
        return
    width = left + right
    if car_width_m is not None and np.any(width < car_width_m):
        i = int(np.argmin(width))
        raise InputFileError(
            f"the track is narrower than the car: {width[i]:.2f} m wide at s = {track.s_m[i]:.1f} m "
            f"(right {right[i]:.2f} m, left {left[i]:.2f} m); expected at "
            f"least the car's {car_width_m:.2f} m",
            track.name,
        )
    room = width - 2.0 * margin_m
    if np.any(room < 0):
        i = int(np.argmin(room))
        raise InputFileError(
            f"line margin {margin_m:.2f} m on each side is wider than the track at s = {track.s_m[i]:.1f} m "
            f"({width[i]:.2f} m wide: right {right[i]:.2f} m, left {left[i]:.2f} m); "
            f"expected a margin <= {0.5 * width[i]:.2f} m",
            track.name,
        )


def line_frame(track: Track, margin_m: float, step_m: float) -> LineFrame:
    """The centre line resampled every about ``step_m`` with its normals and offset bounds."""
    n = max(8, int(round(track.length_m / step_m)))
    h = track.length_m / n
    s = np.arange(n) * h
    sp = np.append(track.s_m, track.length_m)

    def periodic(values):
        return np.interp(s, sp, np.append(values, values[0]))

    head = _heading(track)
    closing = math.atan2(math.sin(head[0] - head[-1]), math.cos(head[0] - head[-1]))
    winding = round((head[-1] - head[0] + closing) / (2 * math.pi))
    th = np.interp(s, sp, np.append(head, head[0] + 2 * math.pi * winding))
    assert track.width_left_m is not None and track.width_right_m is not None
    return LineFrame(
        s,
        periodic(track.x_m),
        periodic(track.y_m),
        -np.sin(th),
        np.cos(th),
        th,
        periodic(track.kappa_1pm),
        -(periodic(track.width_right_m) - margin_m),
        periodic(track.width_left_m) - margin_m,
        h,
        track.length_m,
    )


def _curvature_operator(frame: LineFrame, offset):
    """Curvature of the line ``offset`` and its Jacobian: kappa(offset + d) ~ k0 + K d (K sparse n x n)."""
    import scipy.sparse as sp

    h = frame.step_m
    nx, ny = frame.normal_x, frame.normal_y
    rx = frame.x_m + offset * nx
    ry = frame.y_m + offset * ny
    d1x = (np.roll(rx, -1) - np.roll(rx, 1)) / (2 * h)
    d1y = (np.roll(ry, -1) - np.roll(ry, 1)) / (2 * h)
    d2x = (np.roll(rx, -1) - 2 * rx + np.roll(rx, 1)) / h**2
    d2y = (np.roll(ry, -1) - 2 * ry + np.roll(ry, 1)) / h**2
    sp2 = d1x**2 + d1y**2
    sp3 = sp2**1.5
    cross = d1x * d2y - d1y * d2x
    k0 = cross / sp3
    # d kappa / d d1 and d kappa / d d2
    g1x = d2y / sp3 - 3 * cross * d1x / (sp3 * sp2)
    g1y = -d2x / sp3 - 3 * cross * d1y / (sp3 * sp2)
    g2x, g2y = -d1y / sp3, d1x / sp3
    n = len(offset)
    i = np.arange(n)
    rows, cols, vals = [], [], []
    for shift, w1, w2 in ((-1, -0.5 / h, 1 / h**2), (0, 0.0, -2 / h**2), (1, 0.5 / h, 1 / h**2)):
        j = (i + shift) % n
        rows.append(i)
        cols.append(j)
        vals.append((g1x * w1 + g2x * w2) * nx[j] + (g1y * w1 + g2y * w2) * ny[j])
    k_op = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return k_op, k0


def solve_box_qp(hess, grad, lower, upper, x0, *, max_iter: int = 500, tol: float = 1e-6):
    """min 1/2 x'Hx + g'x on lower <= x <= upper by projected Newton (Bertsekas 1982).

    Each step: the bounds whose gradient points outwards are held; a Newton step on the free
    variables (one sparse Cholesky-like solve); an Armijo search along the projected path. ``H``
    sparse, positive semi-definite (a ridge of 1e-12 x its largest diagonal is added).

    Returns
    -------
    x : ndarray
    iterations : int
    converged : bool
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    hess = (hess + 1e-12 * hess.diagonal().max() * sp.identity(hess.shape[0])).tocsc()
    x = np.clip(np.asarray(x0, float), lower, upper)

    def value(z):
        return 0.5 * z @ (hess @ z) + grad @ z

    f = value(x)
    scale = max(1.0, float(np.max(np.abs(grad))))
    for it in range(1, max_iter + 1):
        gr = hess @ x + grad
        held = ((x <= lower + 1e-12) & (gr > 0)) | ((x >= upper - 1e-12) & (gr < 0))
        free = np.nonzero(~held)[0]
        if np.max(np.abs(gr[free]), initial=0.0) < tol * scale:
            return x, it, True
        step = np.zeros_like(x)
        step[free] = -splu(hess[free][:, free].tocsc()).solve(gr[free])
        t = 1.0
        while True:
            cand = np.clip(x + t * step, lower, upper)
            fc = value(cand)
            if fc <= f + 1e-4 * gr @ (cand - x) or t < 1e-12:
                break
            t *= 0.5
        if f - fc <= 1e-12 * max(1.0, abs(f)):
            return cand, it, True
        x, f = cand, fc
    return x, max_iter, False


def solve_min_curvature(frame: LineFrame, *, iterations: int | None = None, tolerance_m: float | None = None):
    """Offsets [m] of the minimum-curvature line on ``frame`` and the solver statistics."""
    d = LINE_DEFAULTS
    most = int(d["iterations"] if iterations is None else iterations)
    tol = float(d["tolerance_m"] if tolerance_m is None else tolerance_m)
    n = len(frame.s_m)
    offset = np.clip(np.zeros(n), frame.lower_m, frame.upper_m)
    moved, done, qp_steps, converged = np.inf, 0, 0, True
    for done in range(1, most + 1):  # noqa: B007 (the count is reported)
        k_op, k0 = _curvature_operator(frame, offset)
        # Gauss-Newton: kappa(new) ~ k0 + K (new - offset)
        k_aff = k0 - k_op @ offset
        new, steps, ok = solve_box_qp((k_op.T @ k_op).tocsc(), k_op.T @ k_aff, frame.lower_m, frame.upper_m, offset)
        qp_steps += steps
        converged &= ok
        moved = float(np.max(np.abs(new - offset)))
        offset = new
        if moved < tol:
            break
    kap = _curvature_operator(frame, offset)[1]
    stats = {
        "iterations": done,
        "qp_steps": qp_steps,
        "qp_converged": bool(converged),
        "last_change_m": moved,
        "sum_squared_curvature_1pm2": float(np.sum(kap**2)),
    }
    return offset, stats


def line_track(track: Track, frame: LineFrame, offset, method: str) -> tuple[Track, np.ndarray]:
    """The line through ``frame`` shifted by ``offset`` as a Track, and its offset at the track's points.

    The line's Track keeps the centre line's name, file and profile (elevation, banking, the file
    row of each point), carried over from the centre-line distance each line point lies beside.
    """
    from dataclasses import replace

    x = frame.x_m + offset * frame.normal_x
    y = frame.y_m + offset * frame.normal_y
    line = track_from_centre_line(x, y, name=track.name, smoothing_m=0.0, spacing_m=track.spacing_m)
    seg = np.hypot(np.diff(np.append(x, x[0])), np.diff(np.append(y, y[0])))
    s_nodes = np.concatenate([[0.0], np.cumsum(seg)]) * line.length_m / seg.sum()
    beside = np.interp(line.s_m, s_nodes, np.append(frame.s_m, frame.length_m))  # centre distance [m]
    carried = {}
    for name in ("elevation_m", "banking_rad", "point_radius_m"):
        values = getattr(track, name)
        if values is not None:
            carried[name] = np.interp(beside, track.s_m, values, period=track.length_m)
    if track.point_line is not None:
        idx = np.minimum(np.searchsorted(track.s_m, beside), len(track.s_m) - 1)
        carried["point_line"] = track.point_line[idx]
    line = replace(line, source=track.source, **carried)
    per_point = np.interp(track.s_m, np.append(frame.s_m, frame.length_m), np.append(offset, offset[0]))
    return line, per_point


def _line_search(track, coarse, envelope, start_c, candidates, start_lap_s):
    """QSS lap times [s] of the lines ``start_c + w (c - start_c)`` on ``coarse``'s nodes for each
    candidate ``c`` (name -> offsets) and each weight ``w`` of ``LINE_DEFAULTS["blend"]``; weight 0
    is the minimum-curvature line itself (its lap ``start_lap_s``, on its own grid). Keys
    ``"<name> <w>"``; returns the key of the fastest (``"min-curvature"`` where none is faster), its
    offsets (None for the minimum-curvature line) and every lap."""
    from carparam.laptime.qss import simulate_lap

    laps = {"min-curvature": float(start_lap_s)}
    lines = {"min-curvature": None}
    for name, cand in candidates.items():
        for w in LINE_DEFAULTS["blend"]:
            key = f"{name} {w:g}"
            lines[key] = start_c + w * (cand - start_c)
            laps[key] = simulate_lap(envelope, line_track(track, coarse, lines[key], "min-time")[0]).lap_time_s
    best = min(laps, key=lambda k: laps[k])
    return best, lines[best], laps


def _kept(best: str, laps: dict, status: str) -> str:
    """In words: which line the line search published and why."""
    ocp = laps["optimiser 1"] - laps["min-curvature"]
    if best == "optimiser 1":
        return f"min-time: the optimiser's line (IPOPT {status})"
    if best == "min-curvature":
        return (
            f"min-curvature line: no blend with the optimiser's lines was faster on the QSS lap (the optimiser's "
            f"line {ocp:+.3f} s; IPOPT {status})"
        )
    name, w = best.rsplit(" ", 1)
    what = "the optimiser's line" if name == "optimiser" else "the optimiser's stage-1 line"
    return (
        f"{what} at weight {w} against the min-curvature line: fastest on the QSS lap of the lines tried "
        f"(the optimiser's line {ocp:+.3f} s, this one {laps[best] - laps['min-curvature']:+.3f} s; IPOPT {status})"
    )


def _min_time_line(track, margin_m, frame, envelope, start, start_line, start_stats):
    """The minimum-time line, never slower than the minimum-curvature line ``start`` on ``frame``.

    IPOPT on the coarser ``min_time_step_m`` grid, started from ``start``; a line search on the QSS
    lap's time (:func:`_line_search`) among the minimum-curvature line and blends of it with the
    optimiser's line and with its stage-1 line picks the published one. The lines are lapped
    through their own nodes (offsets carried between grids by interpolation add curvature the
    optimiser did not see). ``stats``: ``line_search`` the key kept, the QSS lap of every line
    tried, the optimiser's line's (``ocp_qss_lap_time_s``), the start's and the gain over it, and
    ``kept`` in words.
    """
    from carparam.laptime.min_time import solve_min_time
    from carparam.laptime.qss import simulate_lap

    coarse = line_frame(track, margin_m, LINE_DEFAULTS["min_time_step_m"])
    start_c = np.interp(coarse.s_m, np.append(frame.s_m, frame.length_m), np.append(start, start[0]))
    start_c = np.clip(start_c, coarse.lower_m, coarse.upper_m)
    offset_c, stage1_c, stats = solve_min_time(coarse, envelope, start_c)
    start_lap = simulate_lap(envelope, start_line).lap_time_s
    candidates = {"optimiser": offset_c, "stage-1": stage1_c}
    best, offset, laps = _line_search(track, coarse, envelope, start_c, candidates, start_lap)
    if offset is None:
        offset = start
        line, per_point = (
            start_line,
            np.interp(track.s_m, np.append(frame.s_m, frame.length_m), np.append(start, start[0])),
        )
    else:
        line, per_point = line_track(track, coarse, offset, "min-time")
    stats = {
        "min_curvature": start_stats,
        **stats,
        "line_search": best,
        "line_search_lap_times_s": laps,
        "qss_lap_time_s": laps[best],
        "ocp_qss_lap_time_s": laps["optimiser 1"],
        "start_qss_lap_time_s": start_lap,
        "gain_over_min_curvature_s": start_lap - laps[best],
        "kept": _kept(best, laps, stats["ipopt_status"]),
    }
    return line, per_point, offset, stats


def compute_racing_line(
    track: Track,
    method: str,
    *,
    margin_m: float,
    car_width_m: float | None = None,
    envelope=None,
    step_m: float | None = None,
    iterations: int | None = None,
) -> RacingLine:
    """The racing line of ``method`` on ``track`` inside its widths less ``margin_m`` [m].

    Parameters
    ----------
    track : Track
        Centre-line track with widths (``read_track`` of a centre-line file).
    method : {"centre", "min-curvature", "min-time"}
    margin_m : float
        Distance kept from each edge [m] (:func:`default_line_margin_m`).
    car_width_m : float, optional
        The car's width [m]: a track narrower than it somewhere is an error.
    envelope : GGVEnvelope, optional
        The car's g-g-v envelope (``build_envelope``); required by ``min-time``.
    step_m : float, optional
        Optimisation grid [m] (default ``LINE_DEFAULTS["step_m"]``).
    iterations : int, optional
        Most minimum-curvature re-linearisations.

    Raises
    ------
    InputFileError
        A track without widths (any method but ``centre``), narrower than the car, or with less
        room than twice the margin somewhere (the distance along the lap is named).
    ValueError
        An unknown method, ``min-time`` without an envelope.
    """
    if method not in LINE_METHODS:
        raise ValueError(f"line method {method!r}; expected one of {', '.join(LINE_METHODS)}")
    if method == "centre":
        zero = np.zeros_like(track.s_m)
        return RacingLine(method, zero, track.x_m.copy(), track.y_m.copy(), track, float(margin_m), 0.0, {}, track)
    if method == "min-time" and envelope is None:
        raise ValueError("line 'min-time' needs the car's envelope (envelope=build_envelope(model))")
    _check_widths(track, float(margin_m), car_width_m, method)
    frame = line_frame(track, float(margin_m), LINE_DEFAULTS["step_m"] if step_m is None else float(step_m))
    offset, stats = solve_min_curvature(frame, iterations=iterations)
    line, per_point = line_track(track, frame, offset, method)
    if method == "min-time":
        line, per_point, offset, stats = _min_time_line(track, float(margin_m), frame, envelope, offset, line, stats)
    head = _heading(track)
    lx, ly = track.x_m - per_point * np.sin(head), track.y_m + per_point * np.cos(head)
    return RacingLine(method, per_point, lx, ly, line, float(margin_m), float(np.max(np.abs(per_point))), stats, track)
