"""Minimum-time line: line and speed optimised together on the g-g-v envelope (CasADi / IPOPT).

Curvilinear coordinates along the centre line (distance ``s``, curvature ``kappa_c(s)``): lateral
offset ``n`` [m] (left +), heading error ``xi`` [rad] (line heading less centre-line heading) and speed
``v`` [m/s] are the states; the line's curvature ``kappa`` [1/m] and the longitudinal acceleration
``ax`` [m/s2] the controls. With ``q = 1 - n kappa_c`` (the line's length per centre-line length
over ``cos xi``):

    dn/ds = q tan(xi),   dxi/ds = kappa q / cos(xi) - kappa_c,   dv/ds = ax q / (v cos xi),
    dt/ds = q / (v cos xi).

Cost: the lap time ``int dt/ds ds``. Path constraints at every node: the track widths less the
margin on ``n``; the car's envelope on ``(ax, ay = v^2 kappa)``: ``|ay| <= ay_max(v)``, ``ax <=
ax_drive(v, f)``, ``-ax <= ax_brake(v, f)``, ``f = |ay| / ay_max(v)``: the same boundary tables the
QSS lap uses (:class:`carparam.laptime.qss.LapTables`), as cubic B-splines so that IPOPT has
derivatives. Trapezoidal collocation on a uniform grid, periodic (the lap closes in n, xi and v).
Started from the minimum-curvature line with the QSS speed on it.

References
----------
J. Christ, A. Wischnewski, A. Heilmeier, B. Lohmann, "Time-optimal trajectory planning for a race car
considering variable tyre-road friction coefficients", Vehicle System Dynamics 59(4), 2021 (online
2019), doi:10.1080/00423114.2019.1704804. G. Perantoni, D. J. N. Limebeer, "Optimal control for a
Formula One car with variable parameters", Vehicle System Dynamics 52(5), 2014,
doi:10.1080/00423114.2014.889315.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MIN_TIME_DEFAULTS", "solve_min_time"]

MIN_TIME_DEFAULTS = {
    "max_iter": 300,  # IPOPT iterations
    "tol": 1e-6,  # IPOPT tolerance
    "ay_smoothing_m_s2": 0.1,  # |ay| ~ sqrt(ay^2 + this^2) inside the envelope tables [m/s2]
    "min_speed_m_s": 1.0,
}


def _envelope_functions(envelope):
    import casadi as ca

    from carparam.laptime.qss import LapTables

    t = LapTables.from_envelope(envelope)
    f = np.linspace(0.0, 1.0, t.ax_drive_m_s2.shape[1])
    v = [float(x) for x in t.speed_m_s]
    ay_max = ca.interpolant("ay_max", "bspline", [v], t.ay_max_m_s2.tolist())
    # casadi grids are column-major: the first axis runs fastest
    drive = ca.interpolant("ax_drive", "bspline", [v, f.tolist()], t.ax_drive_m_s2.ravel(order="F").tolist())
    brake = ca.interpolant("ax_brake", "bspline", [v, f.tolist()], t.ax_brake_m_s2.ravel(order="F").tolist())
    return ay_max, drive, brake, t


def _initial_guess(frame, offset, envelope):
    """Heading error and QSS speed of the line ``offset`` on ``frame``'s nodes."""
    from carparam.laptime.qss import simulate_lap
    from carparam.laptime.racing_line import _curvature_operator
    from carparam.laptime.track import track_from_centre_line

    x = frame.x_m + offset * frame.normal_x
    y = frame.y_m + offset * frame.normal_y
    line = track_from_centre_line(x, y, name="min-time start", smoothing_m=0.0, spacing_m=frame.step_m)
    lap = simulate_lap(envelope, line)
    dx = np.roll(x, -1) - np.roll(x, 1)
    dy = np.roll(y, -1) - np.roll(y, 1)
    xi = np.angle(np.exp(1j * (np.arctan2(dy, dx) - frame.heading_rad)))
    seg = np.hypot(np.diff(np.append(x, x[0])), np.diff(np.append(y, y[0])))
    s_line = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) * line.length_m / seg.sum()
    v = np.interp(s_line, line.s_m, lap.speed_m_s, period=line.length_m)
    return xi, v, _curvature_operator(frame, offset)[1]


def solve_min_time(frame, envelope, offset0, *, max_iter: int | None = None):
    """Offsets [m] of the minimum-time line on ``frame`` (a ``LineFrame``) and IPOPT's statistics."""
    import casadi as ca

    d = MIN_TIME_DEFAULTS
    ay_max_f, drive_f, brake_f, tables = _envelope_functions(envelope)
    n_pts = len(frame.s_m)
    h = frame.step_m
    xi0, v0, kap0 = _initial_guess(frame, offset0, envelope)

    opti = ca.Opti()
    n, xi, v, kap, ax = (opti.variable(n_pts) for _ in range(5))
    kc = ca.DM(frame.kappa_1pm)

    def nxt(z):
        return ca.vertcat(z[1:], z[0])

    q = 1 - n * kc
    dt = q / (v * ca.cos(xi))
    fn = q * ca.tan(xi)
    fxi = kap * q / ca.cos(xi) - kc
    fv = ax * dt
    for z, fz in ((n, fn), (xi, fxi), (v, fv)):
        opti.subject_to(nxt(z) - z == h / 2 * (fz + nxt(fz)))
    ay = v**2 * kap
    aym = ay_max_f.map(n_pts)(v.T).T
    frac = ca.sqrt(ay**2 + d["ay_smoothing_m_s2"] ** 2) / aym
    vf = ca.horzcat(v, ca.fmin(frac, 1.0)).T
    opti.subject_to(ay**2 <= aym**2)  # |ay| <= ay_max(v), also where ay_max falls to 0 at the top speed
    opti.subject_to(ax <= drive_f.map(n_pts)(vf).T)
    opti.subject_to(-ax <= brake_f.map(n_pts)(vf).T)
    opti.subject_to(opti.bounded(ca.DM(frame.lower_m), n, ca.DM(frame.upper_m)))
    opti.subject_to(opti.bounded(d["min_speed_m_s"], v, tables.top_speed_m_s))
    opti.subject_to(opti.bounded(-1.2, xi, 1.2))
    opti.minimize(h / 2 * ca.sum1(dt + nxt(dt)))
    opti.set_initial(n, offset0)
    opti.set_initial(xi, xi0)
    opti.set_initial(v, np.minimum(0.98 * v0, tables.top_speed_m_s))
    opti.set_initial(kap, kap0)
    opti.set_initial(ax, 0.0)
    opti.solver(
        "ipopt",
        {"print_time": False},
        {
            "max_iter": d["max_iter"] if max_iter is None else int(max_iter),
            "tol": d["tol"],
            "print_level": 0,
            "sb": "yes",
            "mu_strategy": "adaptive",
        },
    )
    try:
        sol = opti.solve()
        stats = sol.stats()
        value = sol.value
    except RuntimeError:
        stats = opti.stats()
        value = opti.debug.value
    offset = np.clip(np.asarray(value(n)).ravel(), frame.lower_m, frame.upper_m)
    return offset, {
        "ipopt_status": str(stats.get("return_status", "")),
        "ipopt_iterations": int(stats.get("iter_count", -1)),
        "ocp_lap_time_s": float(value(h / 2 * ca.sum1(dt + nxt(dt)))),
    }
