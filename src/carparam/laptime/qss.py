"""Quasi-steady-state lap on the g-g-v envelope: forward and backward integration, closed flying lap.

1. Speed limit of each point: the largest ``v`` with ``ay_max(v) >= v^2 |kappa|`` (the fixed point
   ``v = sqrt(ay_max(v) / |kappa|)``; ``ay_max`` linear between envelope speeds, so each speed
   interval is an exact quadratic), capped by the top speed.
2. The lap is rotated to start at the slowest limit point (there the speed equals the limit: no
   faster exit or entry is possible), so one forward pass ``v_{i+1}^2 = v_i^2 + 2 ax_max(v_i, ay_i) ds``
   and one backward pass with the braking boundary close the lap without a standing start.
3. ``v = min(limit, forward, backward)``; time ``sum 2 ds / (v_i + v_{i+1})``.

``ax_max(v, ay)`` and ``ax_min(v, ay)`` come from the envelope's boundary on a table of
(speed, ay / ay_max(v)) with bilinear interpolation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from carparam.errors import InputFileError, StageError
from carparam.laptime.track import Track
from carparam.model.solvers import GGVEnvelope

__all__ = ["LapResult", "simulate_lap", "speed_limit", "LapTables", "straight_line_speeds"]

_N_FRACTION = 41  # ay / ay_max grid of the boundary tables


@dataclass(frozen=True)
class LapTables:
    """Envelope boundary tables on (speed, ay fraction) (SI)."""

    speed_m_s: np.ndarray
    ay_max_m_s2: np.ndarray
    ax_drive_m_s2: np.ndarray  # (n_v, n_f)
    ax_brake_m_s2: np.ndarray  # (n_v, n_f), positive deceleration
    top_speed_m_s: float

    @classmethod
    def from_envelope(cls, env: GGVEnvelope) -> LapTables:
        ay_u, ax_u, ay_l, ax_l = env.boundary()
        aymax = env.ay_max(env.speed_m_s)
        f = np.linspace(0.0, 1.0, _N_FRACTION)
        up = np.empty((len(env.speed_m_s), len(f)))
        lo = np.empty_like(up)
        for i in range(len(env.speed_m_s)):
            up[i] = np.interp(f * aymax[i], ay_u[i], ax_u[i])
            lo[i] = -np.interp(f * aymax[i], ay_l[i], ax_l[i])
        return cls(env.speed_m_s.copy(), aymax, np.maximum(up, 0.0), np.maximum(lo, 0.0), env.top_speed_m_s)


def speed_limit(tables: LapTables, kappa_1pm, s_m=None, *, where: str = "track") -> np.ndarray:
    """Largest speed at each point with ay_max(v) >= v^2 |kappa| [m/s] (vectorised).

    Raises
    ------
    InputFileError
        A corner tighter than the car can turn at the envelope's lowest speed (message gives the
        distance along the lap and the radius).
    """
    v, a = tables.speed_m_s, tables.ay_max_m_s2
    k = np.abs(np.asarray(kappa_1pm, float))[:, None]
    g = a[None, :] - v[None, :] ** 2 * k
    if np.any(g[:, 0] < 0):
        i = int(np.argmax(g[:, 0] < 0))
        s = "" if s_m is None else f" at s = {s_m[i]:.1f} m"
        raise InputFileError(
            f"corner{s} of radius {1 / k[i, 0]:.2f} m is tighter than the car can turn at any "
            f"speed: at the envelope's lowest speed {v[0]:.1f} m/s it needs a radius >= "
            f"{v[0] ** 2 / a[0]:.2f} m (ay_max {a[0]:.1f} m/s2)",
            where,
        )
    neg = g < 0
    first = np.where(neg.any(axis=1), np.argmax(neg, axis=1), len(v))
    out = np.full(len(k), tables.top_speed_m_s)
    idx = np.nonzero(first < len(v))[0]
    j = first[idx]
    v0, v1, a0, a1 = v[j - 1], v[j], a[j - 1], a[j]
    kk = k[idx, 0]
    # a0 + (a1 - a0)(x - v0)/(v1 - v0) = kk x^2: kk x^2 - s x - (a0 - s v0) = 0, s = slope
    slope = (a1 - a0) / (v1 - v0)
    c = a0 - slope * v0
    root = np.sqrt(slope**2 + 4 * kk * c)
    # the larger root without cancellation: (slope + root) / (2 kk) = 2 c / (root - slope)
    out[idx] = np.where(slope > 0, (slope + root) / (2 * kk), 2 * c / np.maximum(root - slope, 1e-300))
    return np.minimum(out, tables.top_speed_m_s)


@dataclass(frozen=True)
class LapResult:
    """A simulated lap (arrays per track point; SI).

    Attributes
    ----------
    track : str
    s_m, speed_m_s, ax_m_s2, ay_m_s2, time_s, speed_limit_m_s : ndarray
        Distance, speed, accelerations, elapsed time at each point, point speed limit.
    gear : ndarray
    lap_time_s : float
    sector_boundaries_m : tuple of float
    sector_times_s : tuple of float
    """

    track: str
    s_m: np.ndarray
    speed_m_s: np.ndarray
    ax_m_s2: np.ndarray
    ay_m_s2: np.ndarray
    time_s: np.ndarray
    speed_limit_m_s: np.ndarray
    gear: np.ndarray
    lap_time_s: float
    sector_boundaries_m: tuple
    sector_times_s: tuple


def _bilinear(table, vgrid, v, f, dv, nv):
    x = (v - vgrid[0]) / dv
    if x <= 0.0:
        i, tx = 0, 0.0
    elif x >= nv - 1:
        i, tx = nv - 2, 1.0
    else:
        i = int(x)
        tx = x - i
    y = f * (_N_FRACTION - 1)
    if y >= _N_FRACTION - 1:
        j, ty = _N_FRACTION - 2, 1.0
    else:
        j = int(y)
        ty = y - j
    r0, r1 = table[i], table[i + 1]
    return (1 - tx) * ((1 - ty) * r0[j] + ty * r0[j + 1]) + tx * ((1 - ty) * r1[j] + ty * r1[j + 1])


def _fraction_fn(tables: LapTables):
    vg = tables.speed_m_s
    vg0, dv, nv = float(vg[0]), float(vg[1] - vg[0]), len(vg)
    aym_l = tables.ay_max_m_s2.tolist()

    def ay_frac(v, kk):
        """ay / ay_max(v) at speed v on curvature kk (ay_max linear between envelope speeds)."""
        x = (v - vg0) / dv
        if x <= 0:
            am = aym_l[0]
        elif x >= nv - 1:
            am = aym_l[-1]
        else:
            i = int(x)
            am = aym_l[i] + (x - i) * (aym_l[i + 1] - aym_l[i])
        return min(1.0, v * v * kk / am) if am > 0 else 1.0

    return ay_frac


def _forward(tables, ay_frac, k, lim, ds, v0):
    vg = tables.speed_m_s
    dv, nv = float(vg[1] - vg[0]), len(vg)
    up = tables.ax_drive_m_s2.tolist()
    n = len(k) - 1
    out = [0.0] * (n + 1)
    out[0] = v0
    for i in range(n):
        v = out[i]
        a = _bilinear(up, vg, v, ay_frac(v, k[i]), dv, nv)
        out[i + 1] = min(math.sqrt(v * v + 2.0 * a * ds), lim[i + 1])
    return out


def _backward(tables, ay_frac, k, lim, ds, v_end):
    vg = tables.speed_m_s
    dv, nv = float(vg[1] - vg[0]), len(vg)
    lo = tables.ax_brake_m_s2.tolist()
    n = len(k) - 1
    out = [0.0] * (n + 1)
    out[n] = v_end
    for i in range(n, 0, -1):
        v = out[i]
        a = _bilinear(lo, vg, v, ay_frac(v, k[i]), dv, nv)
        out[i - 1] = min(math.sqrt(v * v + 2.0 * a * ds), lim[i - 1])
    return out


def straight_line_speeds(
    envelope: GGVEnvelope, length_m: float, *, spacing_m: float = 1.0, start_speed_m_s: float = 0.0
):
    """The lap's forward pass on a straight from ``start_speed_m_s``: distances [m] and speeds [m/s]."""
    tables = LapTables.from_envelope(envelope)
    n = int(round(length_m / spacing_m))
    ds = length_m / n
    k = [0.0] * (n + 1)
    lim = [tables.top_speed_m_s] * (n + 1)
    v = _forward(tables, _fraction_fn(tables), k, lim, ds, start_speed_m_s)
    return np.arange(n + 1) * ds, np.array(v)


def simulate_lap(envelope: GGVEnvelope, track: Track, *, sectors_m=None, shift_speed_m_s=None) -> LapResult:
    """Quasi-steady flying lap of ``track`` on ``envelope``.

    Parameters
    ----------
    envelope : GGVEnvelope
        Built on uniformly spaced speeds (``build_envelope``).
    track : Track
    sectors_m : sequence of float, optional
        Sector boundaries (distance from the start line) [m]; default thirds of the lap.
    shift_speed_m_s : array_like, optional
        Upshift speeds [m/s] for the gear trace (``DoubleTrackModel`` shift wheel speeds x rolling
        radius); without them the gear is 0.
    """
    tables = LapTables.from_envelope(envelope)
    vg = tables.speed_m_s
    dvs = np.diff(vg)
    if not np.allclose(dvs, dvs[0], rtol=1e-9):
        raise StageError("envelope speeds not uniformly spaced; expected build_envelope's grid")
    kappa = track.kappa_1pm
    n = len(kappa)
    ds = track.length_m / n
    vlim = speed_limit(tables, kappa, track.s_m, where=track.name)
    start = int(np.argmin(vlim))
    order = np.r_[start:n, 0:start]
    k = np.abs(kappa[order]).tolist()
    lim = vlim[order].tolist()
    lim.append(lim[0])
    k.append(k[0])
    ay_frac = _fraction_fn(tables)
    fwd = _forward(tables, ay_frac, k, lim, ds, lim[0])
    bwd = _backward(tables, ay_frac, k, lim, ds, lim[-1])
    v = np.minimum(np.array(fwd), np.array(bwd))
    if abs(v[0] - v[-1]) > 1e-9 * max(1.0, v[0]):
        raise StageError(f"lap does not close: start {v[0]:.3f} m/s, end {v[-1]:.3f} m/s")
    dt = 2.0 * ds / (v[1:] + v[:-1])
    # back to the track's own start line
    inv = np.empty(n, dtype=int)
    inv[order] = np.arange(n)
    v_pts = v[:-1][inv]
    dt_pts = dt[inv]  # time from point i to i+1
    v_next = np.roll(v_pts, -1)
    ax = (v_next**2 - v_pts**2) / (2.0 * ds)
    ay = v_pts**2 * kappa
    t = np.concatenate([[0.0], np.cumsum(dt_pts)[:-1]])
    lap = float(np.sum(dt_pts))
    bounds: tuple[float, ...]
    if sectors_m is None:
        bounds = (track.length_m / 3, 2 * track.length_m / 3)
    else:
        bounds = tuple(float(b) for b in sectors_m)
        if any(not 0 < b < track.length_m for b in bounds) or list(bounds) != sorted(bounds):
            raise StageError(
                f"sector boundaries {bounds} m; expected increasing distances inside the lap "
                f"(0, {track.length_m:.1f}) m"
            )
    t_at = np.interp(bounds, np.append(track.s_m, track.length_m), np.append(t, lap))
    edges = np.concatenate([[0.0], t_at, [lap]])
    gear = (
        np.zeros(n, dtype=int)
        if shift_speed_m_s is None
        else 1 + np.searchsorted(np.asarray(shift_speed_m_s, float), v_pts, side="right")
    )
    return LapResult(
        track.name, track.s_m.copy(), v_pts, ax, ay, t, vlim, gear, lap, bounds, tuple(float(x) for x in np.diff(edges))
    )
