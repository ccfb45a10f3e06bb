"""Minimum-time line: line and speed optimised together on the QSS lap's envelope tables (CasADi / IPOPT).

Two stages on a uniform grid along the centre line (step ``h``, periodic: the grid wraps, so the lap
closes in every unknown), unknowns scaled to order one, IPOPT with ``mu_strategy`` adaptive.

1. Curvilinear coordinates with the centre-line distance ``s`` as the independent variable
   (Christ et al.; Perantoni & Limebeer): states lateral offset ``n`` [m] (left +), heading error
   ``xi`` [rad], speed ``v`` [m/s]; controls ``ax``, ``ay`` [m/s2] (the line's curvature is ``ay /
   v^2``). With ``q = 1 - n kappa_c``::

       dt/ds = q / (v cos xi),  dn/ds = q tan xi,  dxi/ds = (ay / v^2) q / cos xi - kappa_c,
       dv/ds = ax dt/ds,

   trapezoidal collocation, the centre line's turn between nodes taken from the grid's headings;
   cost the lap time plus a small penalty on the node-to-node change of ``ax`` and ``ay``. Well
   conditioned (about 100 iterations from the minimum-curvature line), but on a 5 m grid the
   offsets it gives do not quite describe the path it integrated where the centre line turns fast
   (the 40 m chicane of the shipped circuit: the points place a line of up to 0.007 1/m where the
   collocation's is straight), which the QSS lap on the points pays for.
2. The line's own geometry, started from stage 1: unknowns the offsets and the speeds at the nodes;
   the points ``r_i = p_i + n_i N_i``, the curvature at each node from central differences (as the
   minimum-curvature line), ``ax = (v_{i+1}^2 - v_i^2) / (2 |r_{i+1} - r_i|)`` on each segment as in
   the QSS lap, ``ay`` there the mean of the nodes' ``v^2 kappa``; cost ``sum 2 |r_{i+1} - r_i| /
   (v_i + v_{i+1})`` plus a small penalty on the change of ``ax`` and of ``v^2 kappa``.

Envelope, in both: the QSS lap's own tables (:class:`carparam.laptime.qss.LapTables`, ``ax`` limits
over speed and lateral fraction ``f = |ay| / ay_max(v)``, linear in speed between its nodes) read at
``speed_subdivision`` speeds per table interval and turned round so that they are smooth where
the g-g diagram has vertical or flat stretches: for each speed and each usage ``u`` (``ax`` over
the side's largest ``ax(v)``), the lateral share ``S(v, u) = (ay_lim / ay_max)^2`` of the largest
``f`` at which the table still reaches ``u ax_peak(v)`` (:func:`lateral_share`). The constraints::

    (ay / ay_max(v))^2 <= 1,  (ay / ay_max(v))^2 <= S_drive(v, ax+ / ax_drive(v)),
    (ay / ay_max(v))^2 <= S_brake(v, ax- / ax_brake(v)),  -ax_brake(v) <= ax <= ax_drive(v),

``ax+``, ``ax-`` smooth positive parts of ``ax`` and ``-ax`` (0 at 0), every table a cubic B-spline
through the values (``casadi.interpolant``, twice differentiable), ``S`` padded flat below
``u = 0`` and falling linearly below 0 past ``u = 1`` (casadi's B-splines are 0 outside their grid;
the peaks end the region at ``u = 1``). :func:`envelope_error` states how far it is from the tables
between their nodes. The tables end below the first speed with less than ``drive_left_m_s2`` of
drive left on a straight (the envelope's speeds crowd towards the top speed, where the drive and
``ay_max`` fall to 0): the optimiser's speed stays below the last speed kept.

References
----------
J. Christ, A. Wischnewski, A. Heilmeier, B. Lohmann, "Time-optimal trajectory planning for a race car
considering variable tyre-road friction coefficients", Vehicle System Dynamics 59(4), 2021 (online
2019), doi:10.1080/00423114.2019.1704804. G. Perantoni, D. J. N. Limebeer, "Optimal control for a
Formula One car with variable parameters", Vehicle System Dynamics 52(5), 2014,
doi:10.1080/00423114.2014.889315.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "MIN_TIME_DEFAULTS",
    "TableEnvelope",
    "table_envelope",
    "envelope_functions",
    "envelope_constraints",
    "envelope_error",
    "lateral_share",
    "solve_min_time",
]

MIN_TIME_DEFAULTS = {
    "max_iter": 1000,  # IPOPT iterations
    "tol": 1e-6,  # IPOPT tolerance (scaled problem)
    "acceptable_tol": 1e-4,  # IPOPT stops at this tolerance once it has held for acceptable_iter iterations
    "acceptable_iter": 10,
    "rate_weight": 1e-4,  # weight of the squared node-to-node change of the scaled ax, ay
    "smooth_m_s2": 0.1,  # width of the smooth positive part of ax [m/s2]
    "drive_left_m_s2": 0.5,  # the tables end below the first speed with less drive left on a straight [m/s2]
    "xi_max_rad": 1.0,  # bound on the heading error [rad]
    "n_usage": 81,  # nodes of the usage grid 0..1 of the lateral-share tables
    "speed_subdivision": 3,  # speed nodes of the problem's tables per interval of the QSS tables
}

#: scales: offset [m], speed [m/s] (the unknowns), ax [m/s2], speed for the curvature term [m/s]
_SCALES = (5.0, 50.0, 10.0, 50.0)

#: usage nodes outside 0..1: a flat share below 0, a linear fall (infeasible, < 0) above 1; casadi's
#: B-spline is 0 outside its grid, so the grid reaches past any ax an iterate can take
_USAGE_BELOW = (-0.3, -0.2, -0.1)
_USAGE_ABOVE = (1.05, 1.1, 1.2, 1.4, 1.7, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 40.0)


@dataclass(frozen=True)
class TableEnvelope:
    """The QSS lap's envelope tables as the minimum-time problem reads them (SI).

    Attributes
    ----------
    speed_m_s : ndarray, shape (n_v,)
        The problem's speeds: the QSS tables' speeds with drive left, ``speed_subdivision`` per interval.
    ay_max_m_s2 : ndarray, shape (n_v,)
        Pure-cornering limit [m/s2].
    ax_drive_m_s2, ax_brake_m_s2 : ndarray, shape (n_v,)
        Largest drive and brake acceleration over all lateral fractions [m/s2] (brake positive).
    usage : ndarray, shape (n_u,)
        ``u = ax / ax_drive(v)`` (drive side) or ``-ax / ax_brake(v)`` (brake side), padded outside 0..1.
    lateral_drive, lateral_brake : ndarray, shape (n_v, n_u)
        ``(ay_lim / ay_max)^2`` at usage ``u``: the square of the largest lateral fraction ``f`` at
        which the table's limit still reaches ``u`` times its peak (1 on the plateau where the
        table reaches it at ``f = 1``; falling linearly below 0 past ``u = 1``).
    """

    speed_m_s: np.ndarray
    ay_max_m_s2: np.ndarray
    ax_drive_m_s2: np.ndarray
    ax_brake_m_s2: np.ndarray
    usage: np.ndarray
    lateral_drive: np.ndarray
    lateral_brake: np.ndarray


def _largest_fraction(row, ax):
    """Largest ``f`` in 0..1 with ``row(f) >= ax`` (``row`` linear between equally spaced nodes)."""
    ok = np.nonzero(row >= ax)[0]
    if len(ok) == 0:
        return 0.0
    j = int(ok[-1])
    if j == len(row) - 1:
        return 1.0
    return (j + (row[j] - ax) / (row[j] - row[j + 1])) / (len(row) - 1)


def lateral_share(row, usage) -> np.ndarray:
    """``(largest f with row(f) >= u max(row))^2`` per usage ``u`` in 0..1 (``row``: ax over f = 0..1)."""
    peak = float(np.max(row))
    return np.array([_largest_fraction(row, u * peak) ** 2 for u in usage])


def _padded_share(row, inner) -> np.ndarray:
    share = lateral_share(row, inner)
    # past u = 1 as steeply as at u = 1, at least -1 (a steeper fall where a row peaks at f > 0
    # conditions stage 2 worse: 580 iterations instead of 99 on the hairpin loop)
    slope = min((share[-1] - share[-2]) / (inner[-1] - inner[-2]), -1.0)
    above = share[-1] + slope * (np.asarray(_USAGE_ABOVE) - 1.0)
    return np.concatenate([np.full(len(_USAGE_BELOW), share[0]), share, above])


def table_envelope(envelope) -> TableEnvelope:
    """The tables of ``envelope`` (a ``GGVEnvelope``) the minimum-time problem interpolates.

    The QSS lap's own tables (:class:`carparam.laptime.qss.LapTables`: ``ax`` over the speed and
    the lateral fraction ``f = |ay| / ay_max(v)``), read at ``MIN_TIME_DEFAULTS["speed_subdivision"]``
    speeds per interval (linear in speed between the table's nodes, as the QSS lap reads them) and
    turned round: for each speed and each ``ax``, the largest ``|ay|`` the table allows. The tables
    end below the first speed whose drive left on a straight (``ax`` at ``f = 0``) is less than
    ``MIN_TIME_DEFAULTS["drive_left_m_s2"]``: at the top speed it is 0 and ``ay_max`` with it; the
    optimiser's speed stays below the last kept one.
    """
    from carparam.laptime.qss import LapTables

    t = LapTables.from_envelope(envelope)
    short = np.nonzero(t.ax_drive_m_s2[:, 0] < MIN_TIME_DEFAULTS["drive_left_m_s2"])[0]
    k = int(short[0]) if len(short) else len(t.speed_m_s)
    m = int(MIN_TIME_DEFAULTS["speed_subdivision"])
    v_tab = t.speed_m_s[:k]
    v = np.concatenate([np.linspace(a, b, m, endpoint=False) for a, b in zip(v_tab[:-1], v_tab[1:])] + [v_tab[-1:]])

    def at_v(table):  # the QSS lap's table at the speeds v: linear in speed between its nodes
        return np.array([np.interp(v, t.speed_m_s, col) for col in table.T]).T

    up, lo = at_v(t.ax_drive_m_s2), at_v(t.ax_brake_m_s2)
    inner = np.linspace(0.0, 1.0, int(MIN_TIME_DEFAULTS["n_usage"]))
    usage = np.concatenate([_USAGE_BELOW, inner, _USAGE_ABOVE])
    return TableEnvelope(
        v,
        np.interp(v, t.speed_m_s, t.ay_max_m_s2),
        np.maximum(up.max(axis=1), 1e-3),
        np.maximum(lo.max(axis=1), 1e-3),
        usage,
        np.array([_padded_share(row, inner) for row in up]),
        np.array([_padded_share(row, inner) for row in lo]),
    )


_PAD = 3  # nodes added beyond each end of the speed grid


def _pad_speeds(speed_m_s, values):
    """The speed grid and ``values`` (first axis: speed) with ``_PAD`` more nodes each side, the
    values extended linearly from the two end nodes (casadi's B-spline is 0 outside its grid)."""
    sp, val = np.asarray(speed_m_s, float), np.asarray(values, float)
    k = np.arange(1, _PAD + 1)
    lo, hi = -k[::-1], k
    dv0, dv1 = sp[1] - sp[0], sp[-1] - sp[-2]
    grid = np.concatenate([sp[0] + dv0 * lo, sp, sp[-1] + dv1 * hi])
    s0, s1 = val[1] - val[0], val[-1] - val[-2]
    shape = (-1,) + (1,) * (val.ndim - 1)
    pad_lo = val[0] + s0 * lo.reshape(shape)
    pad_hi = val[-1] + s1 * hi.reshape(shape)
    return grid, np.concatenate([pad_lo, val, pad_hi])


def envelope_functions(tab: TableEnvelope):
    """Cubic B-spline interpolants (casadi) of ``tab``: ay_max, drive peak, brake peak (of v),
    lateral share on the drive and on the brake side (of v, u)."""
    import casadi as ca

    out = []
    for nm, val in (("ay_max", tab.ay_max_m_s2), ("ax_drive", tab.ax_drive_m_s2), ("ax_brake", tab.ax_brake_m_s2)):
        v, padded = _pad_speeds(tab.speed_m_s, val)
        out.append(ca.interpolant(nm, "bspline", [v.tolist()], padded.tolist()))
    for nm, val in (("share_drive", tab.lateral_drive), ("share_brake", tab.lateral_brake)):
        v, padded = _pad_speeds(tab.speed_m_s, val)
        out.append(ca.interpolant(nm, "bspline", [v.tolist(), tab.usage.tolist()], padded.ravel(order="F").tolist()))
    return out


def _smooth_positive(a):
    """``max(a, 0)`` smoothed over ``smooth_m_s2``, 0 at ``a = 0`` (``(a + sqrt(a^2 + e^2) - e) / 2``)."""
    import casadi as ca

    eps = MIN_TIME_DEFAULTS["smooth_m_s2"]
    return eps**2 / (2 * (ca.sqrt(a**2 + eps**2) - a)) - 0.5 * eps


def envelope_constraints(ax, ay, v, fns):
    """Lateral, drive-side, brake-side limits, drive and brake peaks at (``ax``, ``ay``, ``v``) (column vectors), each <= 0.

    The peaks, ``ax <= ax_drive(v)`` and ``-ax <= ax_brake(v)``, end the region at the table's
    largest acceleration on each side: the lateral share past ``u = 1`` only has to fall (the
    region beyond it is cut by the peak, not by the share's fall).
    """
    n = ax.shape[0]
    ay_max_f, drive_f, brake_f, share_d, share_b = fns
    aym, axd, axb = (f.map(n)(v.T).T for f in (ay_max_f, drive_f, brake_f))
    import casadi as ca

    lat = (ay / aym) ** 2
    ud = _smooth_positive(ax) / axd
    ub = _smooth_positive(-ax) / axb
    sd = share_d.map(n)(ca.horzcat(v, ud).T).T
    sb = share_b.map(n)(ca.horzcat(v, ub).T).T
    return [lat - 1.0, lat - sd, lat - sb, ax / axd - 1.0, -ax / axb - 1.0]


def _distance_to_polyline(points, line):
    """Distance [m/s2] of each point (n, 2) to the polyline ``line`` (m, 2)."""
    a, b = line[:-1][None], line[1:][None]
    d = b - a
    t = np.clip(np.sum((points[:, None] - a) * d, axis=2) / np.maximum(np.sum(d * d, axis=2), 1e-300), 0.0, 1.0)
    near = a + t[..., None] * d
    return np.min(np.linalg.norm(points[:, None] - near, axis=2), axis=1)


def envelope_error(envelope, tab: TableEnvelope | None = None, *, per_interval: int = 4, n_points: int = 201) -> dict:
    """How far the interpolated envelope of the minimum-time problem is from the QSS lap's tables.

    At speeds ``per_interval`` to each table interval (the table speeds included), on each side
    (drive, brake), the boundary of the QSS lap's region (its tables linear in speed and in the
    lateral fraction: ``(ax(v, f), f ay_max(v))`` for ``f`` in 0..1) and that of the problem's (``(ax,
    ay_max(v) sqrt(min(1, share(v, u))))`` for ``u = ax / ax_peak(v)`` in 0..1, the B-splines of
    :func:`envelope_functions`) in the (ax, |ay|) plane. ``tighter_m_s2``: the largest distance from
    a point of the tables' boundary outside the problem's region to the problem's boundary (where
    the problem's car is slower than the lap's); ``looser_m_s2`` the same the other way [m/s2].
    """
    import casadi as ca

    from carparam.laptime.qss import LapTables

    tab = table_envelope(envelope) if tab is None else tab
    t = LapTables.from_envelope(envelope)
    fns = envelope_functions(tab)
    sp = tab.speed_m_s
    vq = np.concatenate([np.linspace(a, b, per_interval, endpoint=False) for a, b in zip(sp[:-1], sp[1:])] + [sp[-1:]])
    eps = MIN_TIME_DEFAULTS["smooth_m_s2"]
    f_tab = np.linspace(0.0, 1.0, t.ax_drive_m_s2.shape[1])
    f = np.linspace(0.0, 1.0, n_points)
    worst = {"tighter_m_s2": 0.0, "looser_m_s2": 0.0}
    for table, f_peak, f_share in ((t.ax_drive_m_s2, fns[1], fns[3]), (t.ax_brake_m_s2, fns[2], fns[4])):
        for v in vq:
            row = np.array([np.interp(v, t.speed_m_s, col) for col in table.T])
            aym = float(np.interp(v, t.speed_m_s, t.ay_max_m_s2))
            lap_pts = np.vstack([np.column_stack([np.interp(f, f_tab, row), f * aym]), [[0.0, aym]]])
            ax = f * float(f_peak(v))  # up to the peak (``envelope_constraints``)
            u = 0.5 * (ax + np.sqrt(ax**2 + eps**2) - eps) / float(f_peak(v))
            share = np.asarray(f_share.map(n_points)(ca.DM(np.vstack([np.full(n_points, v), u])))).ravel()
            end = int(np.argmax(share <= 0.0)) if np.any(share <= 0.0) else n_points - 1
            if share[end] <= 0.0 < end:  # the region ends where the share crosses 0
                w = share[end - 1] / (share[end - 1] - share[end])
                ax[end], u[end], share[end] = (x[end - 1] + w * (x[end] - x[end - 1]) for x in (ax, u, share))
            ax, u, share = ax[: end + 1], u[: end + 1], share[: end + 1]
            ocp_pts = np.column_stack([ax, float(fns[0](v)) * np.sqrt(np.clip(share, 0.0, 1.0))])
            if share[-1] > 0.0:  # the region ends at the peak: down to ay = 0 there
                drop = np.linspace(ocp_pts[-1, 1], 0.0, 21)[1:]
                ocp_pts = np.vstack([ocp_pts, np.column_stack([np.full(len(drop), ax[-1]), drop])])
            u_lap = np.interp(lap_pts[:, 0], ax, u, right=np.inf)
            share_lap = np.interp(u_lap, u, share, right=-1.0)
            outside_ocp = lap_pts[:, 1] > float(fns[0](v)) * np.sqrt(np.clip(share_lap, 0.0, 1.0)) + 1e-9
            f_ocp = ocp_pts[:, 1] / aym
            outside_lap = (f_ocp > 1.0 + 1e-9) | (ocp_pts[:, 0] > np.interp(np.minimum(f_ocp, 1.0), f_tab, row) + 1e-9)
            for key, pts, other, out in (
                ("tighter_m_s2", lap_pts, ocp_pts, outside_ocp),
                ("looser_m_s2", ocp_pts, lap_pts, outside_lap),
            ):
                if out.any():
                    worst[key] = max(worst[key], float(np.max(_distance_to_polyline(pts[out], other))))
    return {**worst, "speed_range_m_s": [float(sp[0]), float(sp[-1])]}


def _initial_speed(frame, offset, envelope):
    """QSS speed [m/s] at ``frame``'s nodes on the line ``offset``, and that lap's time [s]."""
    from carparam.laptime.qss import simulate_lap
    from carparam.laptime.track import track_from_centre_line

    x = frame.x_m + offset * frame.normal_x
    y = frame.y_m + offset * frame.normal_y
    line = track_from_centre_line(x, y, name="min-time start", smoothing_m=0.0, spacing_m=frame.step_m)
    lap = simulate_lap(envelope, line)
    seg = np.hypot(np.diff(np.append(x, x[0])), np.diff(np.append(y, y[0])))
    s_line = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) * line.length_m / seg.sum()
    return np.interp(s_line, line.s_m, lap.speed_m_s, period=line.length_m), lap.lap_time_s


def _line_geometry(frame, n):
    """Segment lengths [m] and node curvature [1/m] of the line ``n`` (SX) through ``frame``'s normals."""
    import casadi as ca

    h = frame.step_m
    rx = ca.DM(frame.x_m) + n * ca.DM(frame.normal_x)
    ry = ca.DM(frame.y_m) + n * ca.DM(frame.normal_y)

    def nxt(w):
        return ca.vertcat(w[1:], w[0])

    def prv(w):
        return ca.vertcat(w[-1], w[:-1])

    seg = ca.sqrt((nxt(rx) - rx) ** 2 + (nxt(ry) - ry) ** 2)
    d1x, d1y = (nxt(rx) - prv(rx)) / (2 * h), (nxt(ry) - prv(ry)) / (2 * h)
    d2x, d2y = (nxt(rx) - 2 * rx + prv(rx)) / h**2, (nxt(ry) - 2 * ry + prv(ry)) / h**2
    kappa = (d1x * d2y - d1y * d2x) / (d1x**2 + d1y**2) ** 1.5
    return seg, kappa, nxt


def _nlp_curvilinear(frame, tab: TableEnvelope, time_scale_s: float):
    """Stage 1: trapezoidal collocation in (n, xi, v; ax, ay), scaled unknowns."""
    import casadi as ca

    d = MIN_TIME_DEFAULTS
    sc = (5.0, 0.2, 50.0, 10.0, 20.0)
    n_pts = len(frame.s_m)
    h = frame.step_m
    z = ca.SX.sym("z", 5 * n_pts)
    zs = [z[k * n_pts : (k + 1) * n_pts] for k in range(5)]
    n, xi, v, ax, ay = (zk * c for zk, c in zip(zs, sc, strict=True))
    kc = ca.DM(frame.kappa_1pm)

    def nxt(w):
        return ca.vertcat(w[1:], w[0])

    q = 1 - n * kc
    dt = q / (v * ca.cos(xi))
    turn = ca.DM(np.angle(np.exp(1j * (np.roll(frame.heading_rad, -1) - frame.heading_rad))))
    rates = (q * ca.tan(xi), ay / v**2 * q / ca.cos(xi), ax * dt)
    defects = [
        (nxt(w) - w - h / 2 * (fw + nxt(fw)) + c) / s
        for w, fw, c, s in zip((n, xi, v), rates, (0.0, turn, 0.0), (sc[0], sc[1], sc[2]), strict=True)
    ]
    gg = envelope_constraints(ax, ay, v, envelope_functions(tab))
    lap = h / 2 * ca.sum1(dt + nxt(dt))
    reg = ca.sum1((nxt(zs[3]) - zs[3]) ** 2 + (nxt(zs[4]) - zs[4]) ** 2)
    g = ca.vertcat(*defects, *gg)
    lbg = np.concatenate([np.zeros(3 * n_pts), np.full(len(gg) * n_pts, -np.inf)])
    ubg = np.zeros((3 + len(gg)) * n_pts)
    nlp = {"x": z, "f": lap / time_scale_s + d["rate_weight"] * reg, "g": g}
    one = np.ones(n_pts)
    lo = [frame.lower_m, -d["xi_max_rad"] * one, tab.speed_m_s[0] * one]
    hi = [frame.upper_m, d["xi_max_rad"] * one, tab.speed_m_s[-1] * one]
    lo += [-1.2 * np.max(tab.ax_brake_m_s2) * one, -1.2 * np.max(tab.ay_max_m_s2) * one]
    hi += [1.2 * np.max(tab.ax_drive_m_s2) * one, 1.2 * np.max(tab.ay_max_m_s2) * one]
    scale = np.repeat(sc, n_pts)
    return nlp, lbg, ubg, np.concatenate(lo) / scale, np.concatenate(hi) / scale, scale


def _stage1(frame, tab, offset0, v0, lap0, opts):
    import casadi as ca

    from carparam.laptime.racing_line import _curvature_operator

    nlp, lbg, ubg, lbx, ubx, scale = _nlp_curvilinear(frame, tab, lap0)
    x = frame.x_m + offset0 * frame.normal_x
    y = frame.y_m + offset0 * frame.normal_y
    dx, dy = np.roll(x, -1) - np.roll(x, 1), np.roll(y, -1) - np.roll(y, 1)
    xi0 = np.angle(np.exp(1j * (np.arctan2(dy, dx) - frame.heading_rad)))
    k0 = _curvature_operator(frame, offset0)[1]
    ax0 = (np.roll(v0, -1) ** 2 - np.roll(v0, 1) ** 2) / (4 * frame.step_m)
    x0 = np.concatenate([offset0, xi0, v0, ax0, v0**2 * k0]) / scale
    solver = ca.nlpsol("min_time_1", "ipopt", nlp, {"print_time": False, "ipopt": opts})
    sol = solver(x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    z = np.asarray(sol["x"]).ravel() * scale
    n_pts = len(frame.s_m)
    st = solver.stats()
    return z[:n_pts], z[2 * n_pts : 3 * n_pts], str(st.get("return_status", "")), int(st.get("iter_count", -1))


def _nlp(frame, tab: TableEnvelope, time_scale_s: float):
    """The NLP in scaled unknowns (offset, speed): nlp dict, bounds of g, the lap-time function."""
    import casadi as ca

    d = MIN_TIME_DEFAULTS
    n_pts = len(frame.s_m)
    z = ca.SX.sym("z", 2 * n_pts)
    n, v = z[:n_pts] * _SCALES[0], z[n_pts:] * _SCALES[1]
    seg, kappa, nxt = _line_geometry(frame, n)
    ay_node = v**2 * kappa
    ax = (nxt(v) ** 2 - v**2) / (2 * seg)  # on each segment, as the QSS lap's v dv/ds
    ay = 0.5 * (ay_node + nxt(ay_node))
    vm = 0.5 * (v + nxt(v))
    fns = envelope_functions(tab)
    aym_node = fns[0].map(n_pts)(v.T).T
    gg = [(ay_node / aym_node) ** 2 - 1.0, *envelope_constraints(ax, ay, vm, fns)[1:]]
    lap = ca.sum1(2 * seg / (v + nxt(v)))
    reg = ca.sum1(((nxt(ax) - ax) / _SCALES[2]) ** 2 + ((nxt(kappa) - kappa) * (v / _SCALES[3]) ** 2) ** 2)
    nlp = {"x": z, "f": lap / time_scale_s + d["rate_weight"] * reg, "g": ca.vertcat(*gg)}
    return nlp, np.full(len(gg) * n_pts, -np.inf), np.zeros(len(gg) * n_pts), ca.Function("lap", [z], [lap])


def _ipopt_options(max_iter: int | None) -> dict:
    d = MIN_TIME_DEFAULTS
    return {
        "max_iter": d["max_iter"] if max_iter is None else int(max_iter),
        "tol": d["tol"],
        "acceptable_tol": d["acceptable_tol"],
        "acceptable_iter": d["acceptable_iter"],
        "print_level": 0,
        "sb": "yes",
        "mu_strategy": "adaptive",
    }


def solve_min_time(frame, envelope, offset0, *, max_iter: int | None = None):
    """Offsets [m] of the minimum-time line on ``frame`` (a ``LineFrame``), stage 1's, IPOPT's statistics.

    ``stats["converged"]`` is True where IPOPT ends with ``Solve_Succeeded`` or
    ``Solved_To_Acceptable_Level``; the offsets are then the optimum's, else IPOPT's last iterate.
    ``stats["envelope_error"]`` is :func:`envelope_error` of the tables the problem read.
    """
    import casadi as ca

    tab = table_envelope(envelope)
    n_pts = len(frame.s_m)
    v0, lap0 = _initial_speed(frame, offset0, envelope)
    lbx = np.concatenate([frame.lower_m / _SCALES[0], np.full(n_pts, tab.speed_m_s[0] / _SCALES[1])])
    ubx = np.concatenate([frame.upper_m / _SCALES[0], np.full(n_pts, tab.speed_m_s[-1] / _SCALES[1])])
    nlp, lbg, ubg, lap_f = _nlp(frame, tab, lap0)
    opts = _ipopt_options(max_iter)
    n1, v1, status1, iter1 = _stage1(frame, tab, offset0, 0.98 * np.minimum(v0, tab.speed_m_s[-1]), lap0, opts)
    x0 = np.concatenate([n1 / _SCALES[0], v1 / _SCALES[1]])
    solver = ca.nlpsol("min_time", "ipopt", nlp, {"print_time": False, "ipopt": opts})
    sol = solver(x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    z = np.asarray(sol["x"]).ravel()
    offset = np.clip(z[:n_pts] * _SCALES[0], frame.lower_m, frame.upper_m)
    status = str(stats.get("return_status", ""))
    return (
        offset,
        np.clip(n1, frame.lower_m, frame.upper_m),
        {
            "stage1_ipopt_status": status1,
            "stage1_ipopt_iterations": iter1,
            "ipopt_status": status,
            "ipopt_iterations": int(stats.get("iter_count", -1)),
            "converged": status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"),
            "ocp_lap_time_s": float(lap_f(z)),
            "ocp_top_speed_m_s": float(tab.speed_m_s[-1]),
            "envelope_error": envelope_error(envelope, tab),
        },
    )
