"""Minimum-time line: line and speed optimised together on a smooth g-g-v envelope (CasADi / IPOPT).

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

Envelope, in both: ``|ay| <= ay_max(v)`` and two smooth superellipses per speed,

    (ax+ / ax_drive(v))^p_d(v) + |ay / ay_max(v)|^p_d(v) <= 1,
    (ax- / ax_brake(v))^p_b(v) + |ay / ay_max(v)|^p_b(v) <= 1,

``ax+``, ``ax-`` smooth positive parts of ``ax`` and ``-ax``. ``ay_max(v)``, ``ax_drive(v)`` (pure
traction), ``ax_brake(v)`` come from the QSS lap's envelope tables
(:class:`carparam.laptime.qss.LapTables`); the exponent at each table speed is the least-squares fit
of ``ax(f) = ax(0) (1 - f^p)^(1/p)`` to the table's ``ax(v, f)`` over the lateral fraction ``f``
(0 at ``f = 1``: braking still possible at ``|ay| = ay_max`` in the table is not used); each is a
cubic B-spline in ``v`` (twice differentiable: the linear tables' kinks in ``f`` and ``v`` stopped
IPOPT with restoration failures).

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

__all__ = ["MIN_TIME_DEFAULTS", "SmoothEnvelope", "fit_smooth_envelope", "solve_min_time"]

MIN_TIME_DEFAULTS = {
    "max_iter": 1000,  # IPOPT iterations
    "tol": 1e-6,  # IPOPT tolerance (scaled problem)
    "rate_weight": 1e-4,  # weight of the squared node-to-node change of the scaled ax, ay
    "smooth_m_s2": 0.2,  # width of the smooth positive part of ax [m/s2]
    "lateral_floor": 1e-4,  # (ay / ay_max)^2 + this: |.|^p twice differentiable at ay = 0 for p < 2
    "ay_floor_fraction": 0.25,  # speeds with ay_max below this share of its peak are left out [-]
    "xi_max_rad": 1.0,  # bound on the heading error [rad]
}

#: scales: offset [m], speed [m/s] (the unknowns), ax [m/s2], speed for the curvature term [m/s]
_SCALES = (5.0, 50.0, 10.0, 50.0)


@dataclass(frozen=True)
class SmoothEnvelope:
    """Smooth g-g-v envelope on the table speeds (SI): limits and superellipse exponents per speed."""

    speed_m_s: np.ndarray
    ay_max_m_s2: np.ndarray
    ax_drive_m_s2: np.ndarray  # pure traction (ay = 0)
    ax_brake_m_s2: np.ndarray  # pure braking, positive deceleration
    p_drive: np.ndarray
    p_brake: np.ndarray

    def ax_limits(self, v, f):
        """Drive and brake limits [m/s2] at speed ``v`` and lateral fraction ``f = |ay| / ay_max(v)``."""
        v = np.asarray(v, float)
        f = np.clip(np.asarray(f, float), 0.0, 1.0)
        out = []
        for ax0, p in ((self.ax_drive_m_s2, self.p_drive), (self.ax_brake_m_s2, self.p_brake)):
            pv = np.interp(v, self.speed_m_s, p)
            out.append(np.interp(v, self.speed_m_s, ax0) * (1.0 - f**pv) ** (1.0 / pv))
        return out[0], out[1]


def _fit_exponent(fraction, ratio) -> float:
    """Exponent p of ``(1 - f^p)^(1/p)`` closest (least squares) to ``ratio`` over ``fraction``."""
    grid = np.linspace(1.2, 12.0, 217)
    err = [np.sum(((1.0 - fraction**p) ** (1.0 / p) - ratio) ** 2) for p in grid]
    return float(grid[int(np.argmin(err))])


def fit_smooth_envelope(envelope) -> SmoothEnvelope:
    """The smooth envelope of ``envelope`` (a ``GGVEnvelope``) for the minimum-time problem.

    Speeds where ``ay_max`` has fallen below :data:`MIN_TIME_DEFAULTS` ``ay_floor_fraction`` of its
    peak (the top of the speed range, where drag takes all the drive) are left out; the optimiser's
    speed stays below the last kept one.
    """
    from carparam.laptime.qss import LapTables

    t = LapTables.from_envelope(envelope)
    keep = t.ay_max_m_s2 >= MIN_TIME_DEFAULTS["ay_floor_fraction"] * np.max(t.ay_max_m_s2)
    last = int(np.nonzero(keep)[0].max())
    sl = slice(0, last + 1)
    f = np.linspace(0.0, 1.0, t.ax_drive_m_s2.shape[1])
    inner = f < 0.999
    exps = []
    for table in (t.ax_drive_m_s2[sl], t.ax_brake_m_s2[sl]):
        row_p = []
        for row in table:
            ratio = np.clip(row / max(row[0], 1e-9), 0.0, 1.0)
            row_p.append(_fit_exponent(f[inner], ratio[inner]) if row[0] > 1e-6 else 2.0)
        exps.append(np.array(row_p))
    drive0 = np.maximum(t.ax_drive_m_s2[sl, 0], 1e-3)
    return SmoothEnvelope(
        t.speed_m_s[sl].copy(), t.ay_max_m_s2[sl].copy(), drive0, t.ax_brake_m_s2[sl, 0].copy(), exps[0], exps[1]
    )


def _spline_functions(fit: SmoothEnvelope):
    import casadi as ca

    # casadi's B-spline is 0 outside its grid: three more knots each side hold the end values
    sp = fit.speed_m_s
    pad = 3
    v = np.concatenate(
        [sp[0] - (sp[1] - sp[0]) * np.arange(pad, 0, -1), sp, sp[-1] + (sp[-1] - sp[-2]) * np.arange(1, pad + 1)]
    )
    names = ("ay_max", "ax_drive", "ax_brake", "p_drive", "p_brake")
    values = (fit.ay_max_m_s2, fit.ax_drive_m_s2, fit.ax_brake_m_s2, fit.p_drive, fit.p_brake)
    return [
        ca.interpolant(nm, "bspline", [v.tolist()], np.pad(val, pad, mode="edge").tolist())
        for nm, val in zip(names, values, strict=True)
    ]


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


def _superellipses(ax, ay, aym, axd, axb, pd, pb):
    """Drive and brake superellipse constraints (each <= 1), exact at ``ax = 0, |ay| = ay_max``.

    ``ax+ = (ax + sqrt(ax^2 + e^2)) / 2`` and ``(ay / ay_max)^2 + floor`` keep ``|.|^p`` twice
    differentiable for ``p < 2``; the values of both smoothings at ``ax = 0, |ay| = ay_max`` are
    taken off, so the pure-cornering limit is the table's.
    """
    import casadi as ca

    d = MIN_TIME_DEFAULTS
    eps, floor = d["smooth_m_s2"], d["lateral_floor"]
    lat2 = (ay / aym) ** 2 + floor
    out = []
    for a, lim, p in ((ax, axd, pd), (-ax, axb, pb)):
        pos = eps**2 / (2 * (ca.sqrt(a**2 + eps**2) - a))  # ax+ without cancellation
        out.append((pos / lim) ** p + lat2 ** (p / 2) - (0.5 * eps / lim) ** p - (1 + floor) ** (p / 2) + 1)
    return out


def _nlp_curvilinear(frame, fit: SmoothEnvelope, time_scale_s: float):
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
    ay_max_f, drive_f, brake_f, pd_f, pb_f = (f.map(n_pts) for f in _spline_functions(fit))
    aym, axd, axb, pd, pb = (f(v.T).T for f in (ay_max_f, drive_f, brake_f, pd_f, pb_f))
    gg = _superellipses(ax, ay, aym, axd, axb, pd, pb)
    lap = h / 2 * ca.sum1(dt + nxt(dt))
    reg = ca.sum1((nxt(zs[3]) - zs[3]) ** 2 + (nxt(zs[4]) - zs[4]) ** 2)
    g = ca.vertcat(*defects, *gg)
    lbg = np.concatenate([np.zeros(3 * n_pts), np.full(2 * n_pts, -np.inf)])
    ubg = np.concatenate([np.zeros(3 * n_pts), np.ones(2 * n_pts)])
    nlp = {"x": z, "f": lap / time_scale_s + d["rate_weight"] * reg, "g": g}
    one = np.ones(n_pts)
    lo = [frame.lower_m, -d["xi_max_rad"] * one, fit.speed_m_s[0] * one]
    hi = [frame.upper_m, d["xi_max_rad"] * one, fit.speed_m_s[-1] * one]
    lo += [-1.2 * np.max(fit.ax_brake_m_s2) * one, -1.2 * np.max(fit.ay_max_m_s2) * one]
    hi += [1.2 * np.max(fit.ax_drive_m_s2) * one, 1.2 * np.max(fit.ay_max_m_s2) * one]
    scale = np.repeat(sc, n_pts)
    return nlp, lbg, ubg, np.concatenate(lo) / scale, np.concatenate(hi) / scale, scale


def _stage1(frame, fit, offset0, v0, lap0, opts):
    import casadi as ca

    nlp, lbg, ubg, lbx, ubx, scale = _nlp_curvilinear(frame, fit, lap0)
    x = frame.x_m + offset0 * frame.normal_x
    y = frame.y_m + offset0 * frame.normal_y
    dx, dy = np.roll(x, -1) - np.roll(x, 1), np.roll(y, -1) - np.roll(y, 1)
    xi0 = np.angle(np.exp(1j * (np.arctan2(dy, dx) - frame.heading_rad)))
    from carparam.laptime.racing_line import _curvature_operator

    k0 = _curvature_operator(frame, offset0)[1]
    ax0 = (np.roll(v0, -1) ** 2 - np.roll(v0, 1) ** 2) / (4 * frame.step_m)
    x0 = np.concatenate([offset0, xi0, v0, ax0, v0**2 * k0]) / scale
    solver = ca.nlpsol("min_time_1", "ipopt", nlp, {"print_time": False, "ipopt": opts})
    sol = solver(x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    z = np.asarray(sol["x"]).ravel() * scale
    n_pts = len(frame.s_m)
    return z[:n_pts], z[2 * n_pts : 3 * n_pts], str(solver.stats().get("return_status", ""))


def _nlp(frame, fit: SmoothEnvelope, time_scale_s: float):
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
    ay_max_f, drive_f, brake_f, pd_f, pb_f = (f.map(n_pts) for f in _spline_functions(fit))
    aym, axd, axb, pd, pb = (f(vm.T).T for f in (ay_max_f, drive_f, brake_f, pd_f, pb_f))
    gg = [(ay_node / ay_max_f(v.T).T) ** 2, *_superellipses(ax, ay, aym, axd, axb, pd, pb)]
    lap = ca.sum1(2 * seg / (v + nxt(v)))
    reg = ca.sum1(((nxt(ax) - ax) / _SCALES[2]) ** 2 + ((nxt(kappa) - kappa) * (v / _SCALES[3]) ** 2) ** 2)
    nlp = {"x": z, "f": lap / time_scale_s + d["rate_weight"] * reg, "g": ca.vertcat(*gg)}
    return nlp, np.full(3 * n_pts, -np.inf), np.ones(3 * n_pts), ca.Function("lap", [z], [lap])


def solve_min_time(frame, envelope, offset0, *, max_iter: int | None = None):
    """Offsets [m] of the minimum-time line on ``frame`` (a ``LineFrame``) and IPOPT's statistics.

    ``stats["converged"]`` is True where IPOPT ends with ``Solve_Succeeded`` or
    ``Solved_To_Acceptable_Level``; the offsets are then the optimum's, else IPOPT's last iterate.
    """
    import casadi as ca

    d = MIN_TIME_DEFAULTS
    fit = fit_smooth_envelope(envelope)
    n_pts = len(frame.s_m)
    v0, lap0 = _initial_speed(frame, offset0, envelope)
    lbx = np.concatenate([frame.lower_m / _SCALES[0], np.full(n_pts, fit.speed_m_s[0] / _SCALES[1])])
    ubx = np.concatenate([frame.upper_m / _SCALES[0], np.full(n_pts, fit.speed_m_s[-1] / _SCALES[1])])
    nlp, lbg, ubg, lap_f = _nlp(frame, fit, lap0)
    opts = {
        "max_iter": d["max_iter"] if max_iter is None else int(max_iter),
        "tol": d["tol"],
        "print_level": 0,
        "sb": "yes",
        "mu_strategy": "adaptive",
    }
    n1, v1, status1 = _stage1(frame, fit, offset0, 0.98 * v0, lap0, opts)
    x0 = np.concatenate([n1 / _SCALES[0], v1 / _SCALES[1]])
    solver = ca.nlpsol("min_time", "ipopt", nlp, {"print_time": False, "ipopt": opts})
    sol = solver(x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    z = np.asarray(sol["x"]).ravel()
    offset = np.clip(z[:n_pts] * _SCALES[0], frame.lower_m, frame.upper_m)
    status = str(stats.get("return_status", ""))
    return offset, {
        "stage1_ipopt_status": status1,
        "ipopt_status": status,
        "ipopt_iterations": int(stats.get("iter_count", -1)),
        "converged": status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"),
        "ocp_lap_time_s": float(lap_f(z)),
        "ocp_top_speed_m_s": float(fit.speed_m_s[-1]),
    }
