"""Quasi-steady-state lap on the g-g-v envelope: forward and backward integration, closed flying lap.

1. Speed limit of each point: the largest ``v`` with ``ay_max(v) >= v^2 |kappa|`` (the fixed point
   ``v = sqrt(ay_max(v) / |kappa|)``; ``ay_max`` linear between envelope speeds, so each speed
   interval is an exact quadratic), capped by the top speed.
2. The lap is rotated to start at the slowest limit point (there the speed equals the limit: no
   faster exit or entry is possible), so one forward pass ``v_{i+1}^2 = v_i^2 + 2 ax_max(v_i, ay_i) ds``
   and one backward pass with the braking boundary close the lap without a standing start.
3. ``v = min(limit, forward, backward)``; time ``sum 2 ds / (v_i + v_{i+1})``. A standing start
   runs the forward pass from 0 m/s at the start line instead (the lap ends crossing it).
4. Upshifts (``upshifts``, :class:`Upshifts`, from the workbook): where the forward pass's speed
   reaches an upshift's speed the drive follows that upshift's measured profile, ``ax = f(tau)
   ax_request`` (``tau`` the time since the request, ``tau += ds / v``; ``ax_request`` the drive
   acceleration at the request; the standing start's profiles), or, without a profile, the car
   coasts (drag and rolling resistance) for the upshift's loss time, as the straight-line
   acceleration solver drives them (:func:`carparam.model.solvers.solve_acceleration`). The gear
   falls back once the speed is DOWNSHIFT_FRACTION below the last upshift's speed (a corner), so
   the next exit shifts again. Without ``upshifts`` the shifts take no time.
5. Road shape: a slope ``theta`` (``Track.elevation_m``) adds ``-g sin(theta)`` to both
   longitudinal limits (``ax_max - g sin(theta)``, braking ``ax_min + g sin(theta)``); banking
   ``b`` makes the in-plane lateral demand ``|v^2 kappa cos b - g sin b|`` against the flat-road
   ``ay_max(v)`` scaled by the normal acceleration ``(g cos b + v^2 kappa sin b) / g``.

``ax_max(v, ay)`` and ``ax_min(v, ay)`` come from the envelope's boundary on a table of
(speed, ay / ay_max(v)) with bilinear interpolation.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from carparam.errors import InputFileError, StageError
from carparam.laptime.track import Track
from carparam.model.solvers import GGVEnvelope
from carparam.model.vehicle import G

__all__ = [
    "LapResult",
    "simulate_lap",
    "simulate_on_tables",
    "speed_limit",
    "LapTables",
    "straight_line_speeds",
    "CornerTooTight",
    "Upshifts",
    "DOWNSHIFT_FRACTION",
]

_N_FRACTION = 41  # ay / ay_max grid of the boundary tables
#: The forward pass's gear falls back below this fraction of its last upshift's speed [1] (so that the
#: coast of an upshift cannot repeat it; braking into a corner falls much further).
DOWNSHIFT_FRACTION = 0.95


@dataclass(frozen=True)
class Upshifts:
    """The upshifts of the lap's forward pass and the drive each keeps (SI; module docstring, item 4).

    Attributes
    ----------
    speed_m_s : tuple of float
        Vehicle speed at each upshift's request, increasing [m/s].
    loss_time_s : tuple of float
        Per upshift without a profile: time the drive is cut (the car coasts) [s].
    profiles : tuple
        Per upshift ``(time since the request [s], drive fraction [1])`` arrays, or None (a cut of
        ``loss_time_s``): the car's acceleration over its acceleration at the request.
    coast_speed_m_s, coast_ax_m_s2 : ndarray
        Coasting acceleration (drag and rolling resistance, no drive) vs speed [m/s], [m/s2].
    """

    speed_m_s: tuple
    loss_time_s: tuple
    profiles: tuple
    coast_speed_m_s: np.ndarray
    coast_ax_m_s2: np.ndarray

    def __post_init__(self):
        n = len(self.speed_m_s)
        if len(self.loss_time_s) != n or len(self.profiles) != n or list(self.speed_m_s) != sorted(self.speed_m_s):
            raise StageError(
                f"upshifts: {n} speeds {list(self.speed_m_s)} m/s, {len(self.loss_time_s)} loss times and "
                f"{len(self.profiles)} profiles; expected increasing speeds and one loss time and profile each"
            )

    @classmethod
    def from_model(cls, model, *, top_speed_m_s: float | None = None, n_coast: int = 40) -> Upshifts:
        """The upshifts of a :class:`~carparam.model.DoubleTrackModel` as its straight-line acceleration drives them.

        The standing start's own upshift speeds and drive profiles where the workbook has them
        (``launch``), else the speeds where the driven wheels' rim speed (slip included) reaches the
        engine stage's shift wheel speeds (solved on 17 speeds below each: the slip is at most 20 %);
        the loss time ``shift_time_s`` (0 where the workbook has none). The coasting acceleration on
        ``n_coast`` speeds up to ``top_speed_m_s`` [m/s] (the envelope's; default the model's top speed).
        """
        from carparam.model.solvers import (
            coast_acceleration_table,
            drive_acceleration_table,
            top_speed,
            upshift_speeds,
        )

        p = model.params
        launch = p.launch
        rim = np.asarray(p.shift_wheel_speed_rad_s, float) * p.rolling_radius_rear_m  # [m/s] at each upshift
        n_launch = len(launch.shift_speed_m_s) if launch is not None and launch.shift_speed_m_s else 0
        near = [np.linspace(r / 1.2, r, 17) for r in rim[n_launch:]] or [rim[:0]]
        grid = np.unique(np.concatenate([[0.0], *near]))
        rim_grid = drive_acceleration_table(model, grid, None)[1] if len(grid) > 1 else grid
        speeds, loss, profiles = upshift_speeds(model, grid, rim_grid, launch)
        vmax = top_speed(model) if top_speed_m_s is None else float(top_speed_m_s)
        coast_v = np.linspace(0.0, vmax, n_coast)
        return cls(
            tuple(float(x) for x in speeds),
            tuple(float(x) for x in loss),
            tuple(profiles),
            coast_v,
            coast_acceleration_table(model, coast_v),
        )


class _Gearbox:
    """The forward pass's gear and the drive of an upshift in progress (plain floats: it runs per point).

    Each step of ``ds`` takes ``dt = ds / v``; the drive over it is the step's mean: a cut's coast for
    the part of ``dt`` it still lasts, a profile's mean fraction over ``[tau, tau + dt]`` (exact for its
    piecewise-linear samples), the table's drive for the rest.
    """

    def __init__(self, upshifts: Upshifts, v0: float):
        self.u = upshifts
        self.speeds = list(upshifts.speed_m_s)
        self.gear = bisect.bisect_right(self.speeds, v0)  # upshifts done
        self.coast_left = 0.0  # [s] of a cut
        # (times, cumulative fraction integral, time since the request, ax at the request) or None
        self.profile: tuple | None = None

    def drive(self, a_table: float, v: float, ds: float) -> float:
        """The mean drive acceleration over the step from ``v`` [m/s2]: the table's, or the upshift's in progress."""
        dt = ds / max(v, 1.0)
        if self.coast_left > 0.0:
            w = min(1.0, self.coast_left / dt)
            self.coast_left -= dt
            return w * float(np.interp(v, self.u.coast_speed_m_s, self.u.coast_ax_m_s2)) + (1.0 - w) * a_table
        if self.profile is not None:
            times, cum, tau, a_request = self.profile
            end = min(tau + dt, float(times[-1]))
            w = max(end - tau, 0.0) / dt
            mean = (float(np.interp(end, times, cum)) - float(np.interp(tau, times, cum))) / max(end - tau, 1e-12)
            self.profile = None if tau + dt >= times[-1] else (times, cum, tau + dt, a_request)
            return w * mean * a_request + (1.0 - w) * a_table
        return a_table

    def update(self, v_next: float, a_table: float) -> None:
        """Downshift below DOWNSHIFT_FRACTION of the last upshift's speed; start an upshift at its speed."""
        sp = self.speeds
        while self.gear > 0 and v_next < DOWNSHIFT_FRACTION * sp[self.gear - 1]:
            self.gear -= 1
            self.coast_left, self.profile = 0.0, None
        if self.gear < len(sp) and v_next >= sp[self.gear] and self.coast_left <= 0.0 and self.profile is None:
            prof = self.u.profiles[self.gear]
            if prof is not None:
                t, f = np.asarray(prof[0], float), np.asarray(prof[1], float)
                cum = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))])
                self.profile = (t, cum, float(t[0]), a_table)
            else:
                self.coast_left = self.u.loss_time_s[self.gear]
            self.gear += 1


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


def _positive_root(kk, slope, c):
    """Positive root of ``kk x^2 - slope x - c = 0`` (kk > 0, c > 0), free of cancellation.

    ``(slope + D) / (2 kk)`` loses every digit where ``slope < 0`` and ``4 kk c << slope^2`` (a near-straight
    where ay_max falls to 0 at the top of its speed interval); there the same root is ``2 c / (D - slope)``.
    """
    d = np.sqrt(slope**2 + 4.0 * kk * c)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(slope >= 0, (slope + d) / (2.0 * kk), 2.0 * c / (d - slope))


class CornerTooTight(InputFileError):
    """A corner tighter than the car can turn at any speed; ``index`` is the point's index."""

    def __init__(self, message: str, path=None, *, index: int):
        super().__init__(message, path)
        self.index = index


def _too_tight(tables: LapTables, k, s_m, where, i: int):
    v, a = tables.speed_m_s, tables.ay_max_m_s2
    s = "" if s_m is None else f" at s = {s_m[i]:.1f} m"
    return CornerTooTight(
        f"corner{s} of radius {1 / k[i]:.2f} m is tighter than the car can turn at "
        f"any speed: at the envelope's lowest speed {v[0]:.1f} m/s it needs a radius >= "
        f"{v[0] ** 2 / max(a[0], 1e-9):.2f} m (ay_max {a[0]:.1f} m/s2)",
        where,
        index=i,
    )


def speed_limit(tables: LapTables, kappa_1pm, s_m=None, *, where: str = "track", banking_rad=None) -> np.ndarray:
    """Largest speed at each point with ay_max(v) >= v^2 |kappa| [m/s] (vectorised).

    With ``banking_rad`` (cross slope, > 0 helps a left turn) the condition is the banked balance of
    :func:`_banked_limit`.

    Raises
    ------
    InputFileError
        A corner tighter than the car can turn at the envelope's lowest speed (message gives the
        distance along the lap and the radius).
    """
    if banking_rad is not None and np.any(np.asarray(banking_rad) != 0.0):
        return _banked_limit(tables, kappa_1pm, banking_rad, s_m, where)
    v, a = tables.speed_m_s, tables.ay_max_m_s2
    k = np.abs(np.asarray(kappa_1pm, float))[:, None]
    g = a[None, :] - v[None, :] ** 2 * k
    if np.any(g[:, 0] < 0):
        raise _too_tight(tables, k[:, 0], s_m, where, int(np.argmax(g[:, 0] < 0)))
    neg = g < 0
    first = np.where(neg.any(axis=1), np.argmax(neg, axis=1), len(v))
    out = np.full(len(k), tables.top_speed_m_s)
    idx = np.nonzero(first < len(v))[0]
    j = first[idx]
    v0, v1, a0, a1 = v[j - 1], v[j], a[j - 1], a[j]
    kk = k[idx, 0]
    # a0 + (a1 - a0)(x - v0)/(v1 - v0) = kk x^2: kk x^2 - s x - (a0 - s v0) = 0, s = slope
    slope = (a1 - a0) / (v1 - v0)
    out[idx] = _positive_root(kk, slope, a0 - slope * v0)
    return np.minimum(out, tables.top_speed_m_s)


def _banked_margin(tables: LapTables, v, kappa, banking):
    """Lateral capacity less demand on a banked road [m/s2] (arrays broadcast).

    In the road plane the tyres must give ``|v^2 kappa cos(b) - g sin(b)|`` (gravity's component
    down the cross slope takes part of the turn) and press on the road with ``g cos(b) + v^2 kappa
    sin(b)``; the flat-road limit ay_max(v) is scaled by that normal acceleration over g.
    """
    am = np.interp(v, tables.speed_m_s, tables.ay_max_m_s2)
    kv2 = v * v * kappa
    return am * (np.cos(banking) + kv2 * np.sin(banking) / G) - np.abs(kv2 * np.cos(banking) - G * np.sin(banking))


def _banked_limit(tables: LapTables, kappa_1pm, banking_rad, s_m, where) -> np.ndarray:
    """:func:`speed_limit` on a banked road: the first sign change of the margin, then bisection [m/s]."""
    kappa = np.asarray(kappa_1pm, float)[:, None]
    bank = np.broadcast_to(np.asarray(banking_rad, float), kappa.shape[:1])[:, None]
    vg = np.linspace(tables.speed_m_s[0], tables.top_speed_m_s, 8 * len(tables.speed_m_s))[None, :]
    m = _banked_margin(tables, vg, kappa, bank)
    if np.any(m[:, 0] < 0):
        raise _too_tight(tables, np.abs(kappa[:, 0]), s_m, where, int(np.argmax(m[:, 0] < 0)))
    neg = m < 0
    first = np.where(neg.any(axis=1), np.argmax(neg, axis=1), vg.shape[1] - 1)
    lo, hi = vg[0, np.maximum(first - 1, 0)], vg[0, first]
    free = ~neg.any(axis=1)
    for _ in range(40):  # interval / 2^40
        mid = 0.5 * (lo + hi)
        ok = _banked_margin(tables, mid, kappa[:, 0], bank[:, 0]) >= 0
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return np.where(free, tables.top_speed_m_s, lo)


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


def _bilinear(table, i, tx, f):
    """``table`` (rows: speeds, columns: lateral fractions) at speed interval ``i``, weight ``tx``, fraction ``f``."""
    y = f * (_N_FRACTION - 1)
    if y >= _N_FRACTION - 1:
        j, ty = _N_FRACTION - 2, 1.0
    else:
        j = int(y)
        ty = y - j
    r0, r1 = table[i], table[i + 1]
    return (1 - tx) * ((1 - ty) * r0[j] + ty * r0[j + 1]) + tx * ((1 - ty) * r1[j] + ty * r1[j + 1])


class _Table:
    """One envelope's boundary tables as Python lists (the passes run point by point)."""

    def __init__(self, tables: LapTables):
        self.vg = tables.speed_m_s.tolist()
        self.nv = len(self.vg)
        self.aym = tables.ay_max_m_s2.tolist()
        self.up = tables.ax_drive_m_s2.tolist()
        self.lo = tables.ax_brake_m_s2.tolist()

    def locate(self, v):
        """Speed interval ``i`` and linear weight ``tx`` of ``v`` in the grid (held at its ends)."""
        vg = self.vg
        if v <= vg[0]:
            return 0, 0.0
        if v >= vg[-1]:
            return self.nv - 2, 1.0
        i = bisect.bisect_right(vg, v) - 1
        return i, (v - vg[i]) / (vg[i + 1] - vg[i])

    def ay_max_at(self, i, tx):
        """``ay_max`` at speed interval ``i``, weight ``tx`` (:meth:`locate`) [m/s2]."""
        return self.aym[i] + tx * (self.aym[i + 1] - self.aym[i])


@dataclass(frozen=True)
class _Road:
    """Per point of the lap, in lap order: curvature, banking terms, slope term, envelope index."""

    kappa: list  # signed curvature [1/m]
    cos_b: list  # cos(banking)
    sin_b: list  # sin(banking)
    g_slope: list  # g sin(slope) [m/s2]
    table: list  # index into the tables


def _usage(ay_max: float, road: _Road, i: int, v: float) -> float:
    """ay demand over the lateral capacity ``ay_max`` (flat road) at point i and speed v (banked balance; 1 at most)."""
    kv2 = v * v * road.kappa[i]
    demand = abs(kv2 * road.cos_b[i] - G * road.sin_b[i])
    cap = ay_max * (road.cos_b[i] + kv2 * road.sin_b[i] / G)
    return min(1.0, demand / cap) if cap > 0 else 1.0


def _forward(tabs, road: _Road, lim, ds, v0, upshifts: Upshifts | None = None):
    n = len(lim) - 1
    out = [0.0] * (n + 1)
    out[0] = v0
    box = None if upshifts is None else _Gearbox(upshifts, v0)
    for i in range(n):
        v = out[i]
        t = tabs[road.table[i]]
        k, tx = t.locate(v)
        a_table = _bilinear(t.up, k, tx, _usage(t.ay_max_at(k, tx), road, i, v))
        a = (a_table if box is None else box.drive(a_table, v, ds)) - road.g_slope[i]
        out[i + 1] = min(math.sqrt(max(v * v + 2.0 * a * ds, 0.0)), lim[i + 1])
        if box is not None:
            box.update(out[i + 1], a_table)
    return out


def _backward(tabs, road: _Road, lim, ds, v_end):
    n = len(lim) - 1
    out = [0.0] * (n + 1)
    out[n] = v_end
    for i in range(n, 0, -1):
        v = out[i]
        t = tabs[road.table[i]]
        k, tx = t.locate(v)
        a = _bilinear(t.lo, k, tx, _usage(t.ay_max_at(k, tx), road, i, v)) + road.g_slope[i]
        out[i - 1] = min(math.sqrt(max(v * v + 2.0 * a * ds, 0.0)), lim[i - 1])
    return out


def straight_line_speeds(
    envelope: GGVEnvelope, length_m: float, *, spacing_m: float = 1.0, start_speed_m_s: float = 0.0
):
    """The lap's forward pass on a straight from ``start_speed_m_s``: distances [m] and speeds [m/s]."""
    tables = LapTables.from_envelope(envelope)
    n = int(round(length_m / spacing_m))
    ds = length_m / n
    road = _Road([0.0] * (n + 1), [1.0] * (n + 1), [0.0] * (n + 1), [0.0] * (n + 1), [0] * (n + 1))
    lim = [tables.top_speed_m_s] * (n + 1)
    v = _forward([_Table(tables)], road, lim, ds, start_speed_m_s)
    return np.arange(n + 1) * ds, np.array(v)


def _point_tables(envelope, track: Track, sector_envelopes, bounds):
    """The boundary tables and each point's index into them (one envelope per sector, or one)."""
    if sector_envelopes is None:
        return [LapTables.from_envelope(envelope)], np.zeros(len(track.s_m), dtype=int)
    if len(sector_envelopes) != len(bounds) + 1:
        raise StageError(f"{len(sector_envelopes)} sector envelopes for {len(bounds) + 1} sectors; expected one each")
    tables = [LapTables.from_envelope(e) for e in sector_envelopes]
    return tables, np.searchsorted(np.asarray(bounds, float), track.s_m, side="right")


def _sector_bounds(track: Track, sectors_m) -> tuple[float, ...]:
    if sectors_m is None:
        return (track.length_m / 3, 2 * track.length_m / 3)
    bounds = tuple(float(b) for b in sectors_m)
    if any(not 0 < b < track.length_m for b in bounds) or list(bounds) != sorted(bounds):
        raise StageError(
            f"sector boundaries {bounds} m; expected increasing distances inside the lap (0, {track.length_m:.1f}) m"
        )
    return bounds


def _as_read(exc: CornerTooTight, track: Track, i: int) -> InputFileError:
    """The error with the file's own points at that distance: their line and the radius they lie on."""
    if track.point_line is None or track.point_radius_m is None:
        return exc
    r = float(track.point_radius_m[i])
    radius = "a straight" if not np.isfinite(r) else f"a circle of radius {r:.2f} m"
    return InputFileError(
        f"{exc.detail}; the file's points there (line {int(track.point_line[i])}) lie on {radius}",
        exc.path,
        line=int(track.point_line[i]),
    )


def _check_speeds(v, order, track: Track, lim) -> None:
    """Every speed (lap order) finite and > 0, else an error naming the point by its distance."""
    bad = ~np.isfinite(v) | (v <= 0.0)
    if bad.any():
        i = int(np.argmax(bad))
        p = int(order[i])
        slope = float(track.slope_rad[p])
        raise StageError(
            f"{track.name}: the lap's speed at s = {track.s_m[p]:.1f} m is {v[i]} m/s (corner speed limit "
            f"{lim[i]:.2f} m/s, curvature {track.kappa_1pm[p]:.4g} 1/m, slope {np.degrees(slope):.1f} deg): the car "
            "cannot hold a speed there; expected a positive, finite speed at every point"
        )


def simulate_lap(
    envelope: GGVEnvelope,
    track: Track,
    *,
    sectors_m=None,
    shift_speed_m_s=None,
    standing_start: bool = False,
    sector_envelopes=None,
    upshifts: Upshifts | None = None,
) -> LapResult:
    """Quasi-steady lap of ``track`` on ``envelope``: a flying lap, or from standstill.

    Parameters
    ----------
    envelope : GGVEnvelope
        On increasing speeds (``build_envelope``'s grid: uniform, refined towards the top speed).
    track : Track
        Its ``elevation_m`` adds ``-g sin(slope)`` to the longitudinal limits, its ``banking_rad``
        changes the lateral balance (:func:`_banked_margin`).
    sectors_m : sequence of float, optional
        Sector boundaries (distance from the start line) [m]; default thirds of the lap.
    shift_speed_m_s : array_like, optional
        Upshift speeds [m/s] for the gear trace (``DoubleTrackModel`` shift wheel speeds x rolling
        radius); without them the gear is 0.
    standing_start : bool
        Start from 0 m/s at the start line (the lap ends crossing it) instead of a flying lap.
    sector_envelopes : sequence of GGVEnvelope, optional
        One envelope per sector (e.g. per-sector grip), used on that sector's points.
    upshifts : Upshifts, optional
        The car's upshifts and the drive each keeps (module docstring, item 4;
        :meth:`Upshifts.from_model`); None: the shifts take no time.

    Raises
    ------
    InputFileError
        A corner tighter than the car can turn.
    StageError
        A point where the car cannot hold a positive speed (named by its distance).
    """
    bounds = _sector_bounds(track, sectors_m)
    tables, which = _point_tables(envelope, track, sector_envelopes, bounds)
    return simulate_on_tables(
        tables,
        which,
        track,
        sectors_m=bounds,
        shift_speed_m_s=shift_speed_m_s,
        standing_start=standing_start,
        upshifts=upshifts,
    )


def simulate_on_tables(
    tables,
    which,
    track: Track,
    *,
    sectors_m=None,
    shift_speed_m_s=None,
    standing_start: bool = False,
    upshifts: Upshifts | None = None,
) -> LapResult:
    """:func:`simulate_lap` with one envelope's tables per point: ``tables[which[i]]`` at point ``i``.

    ``tables`` are :class:`LapTables` (increasing speeds), ``which`` an int index per track point; the
    other arguments as :func:`simulate_lap`'s.
    """
    bounds = _sector_bounds(track, sectors_m)
    which = np.asarray(which, dtype=int)
    for t in tables:
        if not np.all(np.diff(t.speed_m_s) > 0):
            raise StageError("envelope speeds not increasing; expected build_envelope's grid")
    kappa = track.kappa_1pm
    n = len(kappa)
    ds = track.length_m / n
    bank = np.zeros(n) if track.banking_rad is None else track.banking_rad
    vlim = np.empty(n)
    for j, t in enumerate(tables):
        sel = which == j
        try:
            vlim[sel] = speed_limit(
                t, kappa[sel], track.s_m[sel], where=track.source or track.name, banking_rad=bank[sel]
            )
        except CornerTooTight as exc:
            raise _as_read(exc, track, int(np.nonzero(sel)[0][exc.index])) from None
    start = 0 if standing_start else int(np.argmin(vlim))
    order = np.r_[start:n, 0:start, start]  # the lap in driving order, back to its first point
    road = _Road(
        kappa[order].tolist(),
        np.cos(bank[order]).tolist(),
        np.sin(bank[order]).tolist(),
        (G * np.sin(track.slope_rad[order])).tolist(),
        which[order].tolist(),
    )
    lim = vlim[order].tolist()
    tabs = [_Table(t) for t in tables]
    fwd = _forward(tabs, road, lim, ds, 0.0 if standing_start else lim[0], upshifts)
    bwd = _backward(tabs, road, lim, ds, lim[-1])
    v = np.minimum(np.array(fwd), np.array(bwd))
    if not standing_start and abs(v[0] - v[-1]) > 1e-9 * max(1.0, v[0]):
        raise StageError(f"lap does not close: start {v[0]:.3f} m/s, end {v[-1]:.3f} m/s")
    _check_speeds(np.where(np.arange(n + 1) == 0, 1.0, v) if standing_start else v, order, track, lim)
    return _lap_result(track, v, order[:-1], vlim, ds, bounds, shift_speed_m_s)


def _lap_result(track: Track, v, order, vlim, ds, bounds, shift_speed_m_s) -> LapResult:
    """Times, accelerations and sectors of the speeds ``v`` (lap order, closure last) on the track's points."""
    n = len(order)
    dt = 2.0 * ds / (v[1:] + v[:-1])
    inv = np.empty(n, dtype=int)
    inv[order] = np.arange(n)
    v_pts = v[:-1][inv]
    dt_pts = dt[inv]  # time from point i to i+1
    v_next = v[1:][inv]
    ax = (v_next**2 - v_pts**2) / (2.0 * ds)
    ay = v_pts**2 * track.kappa_1pm
    t = np.concatenate([[0.0], np.cumsum(dt_pts)[:-1]])
    lap = float(np.sum(dt_pts))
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
