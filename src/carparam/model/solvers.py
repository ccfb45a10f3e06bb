"""The four solvers of the simplified model: acceleration, braking, maximum ay, g-g-v envelope.

Method: every limit is the largest acceleration magnitude ``rho`` along a direction ``theta`` of the
(ax, ay) plane, ``(ax, ay) = rho (cos theta, sin theta)``, for which the quasi-steady state of
:class:`~carparam.model.vehicle.DoubleTrackModel` has every tyre, the traction curve and the brakes
within their limits (usage <= 1). It is found by a vectorised bracketing root search on ``rho`` over
all speeds and directions at once (each step one batched state solve of the points not yet converged,
the aero network evaluated in one call), not by an NLP per point: the limit is a scalar root of a
monotone usage in ``rho``, so a bracketing method is robust (no starting point, no failed solves) and
its error is known: the ITP method (interpolation, truncation, projection), never more than one step
beyond bisection's count for the same bracket ``rho_max / 2**n`` and superlinear where the usage is
smooth (about 12 state solves per point instead of 36). With steer and body slip solved inside the
state, force and yaw-moment balance hold at every point.

* straight-line acceleration: ``dv/dt = ax_max(v)`` (theta = 0: traction-, power- and grip-limited),
  integrated from a start speed with RK4; an upshift interrupts traction for the workbook's shift time;
  from standstill with a measured launch in the workbook (``ModelParameters.launch``) the integration
  starts at the launch end (the measured launch replaces the quasi-steady model below its speed);
* straight-line braking at a line pressure: ``dv/ds = -|ax_min(v)| / v`` (theta = pi), integrated in
  speed (exact trapezoid in 1/a);
* maximum lateral acceleration at a speed: theta = pi/2 (ax = 0: drive force holds the speed);
* the g-g-v envelope: a grid of speeds x directions.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from carparam.errors import StageError
from carparam.model.vehicle import DoubleTrackModel, VehicleState

__all__ = [
    "limit_acceleration",
    "bracketed_root",
    "top_speed",
    "AccelerationRun",
    "BrakingRun",
    "LateralLimit",
    "GGVEnvelope",
    "solve_acceleration",
    "solve_braking",
    "solve_max_lateral",
    "build_envelope",
    "envelope_speeds",
    "drive_acceleration_table",
    "coast_acceleration_table",
    "upshift_speeds",
    "DEFAULTS",
]

#: solver defaults (one place)
DEFAULTS: dict[str, Any] = {
    "rho_max_m_s2": 80.0,  # upper bracket of the bisection [m/s2]
    "bisection_steps": 36,  # bracket (error) rho_max / 2**36 ~ 1e-9 m/s2 of the limit search
    "speed_max_m_s": 150.0,  # upper bracket of the top-speed search [m/s]
    "acceleration_dt_s": 0.005,  # RK4 step of the acceleration run [s]
    "braking_speed_step_m_s": 0.1,
    "envelope_top_nodes": 6,  # envelope speeds added towards the top speed (``envelope_speeds``)
}


def bracketed_root(excess, lo, hi, f_lo, f_hi, tol: float):
    """Vectorised ITP root search (interpolate, truncate, project; Oliveira & Takahashi 2020).

    Regula falsi nudged towards the midpoint by ``delta = k1 w**2`` (so that both ends of the
    bracket converge) and kept within a shrinking ball around it, so that it never needs more than
    one step beyond bisection's count for the same final bracket, and converges superlinearly where
    ``excess`` is smooth. An infinite excess (e.g. a lifted wheel) makes that point's step a
    bisection.

    Parameters
    ----------
    excess : callable
        ``excess(idx, x)`` -> the function at ``x`` for the points ``idx`` (an index array); <= 0 is
        the feasible (lower) side, increasing in ``x``.
    lo, hi, f_lo, f_hi : ndarray
        Bracket per point with ``f_lo <= 0 < f_hi`` (modified in place).
    tol : float
        Final bracket width.

    Returns
    -------
    lo, hi : ndarray
        The final bracket: ``lo`` feasible, ``hi - lo <= tol`` (``lo == hi`` where the root itself
        was hit).
    """
    k1, eps = 0.2 / float(np.max(hi - lo, initial=tol)), 0.5 * tol
    n_max = int(np.ceil(np.log2(max(float(np.max(hi - lo, initial=tol)) / tol, 1.0)))) + 1
    active = np.nonzero(hi - lo > tol)[0]
    for j in range(n_max + 1):
        if active.size == 0:
            break
        a_lo, a_hi, fl, fh = lo[active], hi[active], f_lo[active], f_hi[active]
        w = a_hi - a_lo
        mid = 0.5 * (a_lo + a_hi)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            x_f = (a_hi * fl - a_lo * fh) / (fl - fh)
        x_f = np.where(np.isfinite(x_f), x_f, mid)
        sigma = np.sign(mid - x_f)
        delta = np.maximum(k1 * w**2, 0.05 * tol)  # (floored: a step of rounding size would stall)
        x_t = np.where(delta <= np.abs(mid - x_f), x_f + sigma * delta, mid)
        r = np.maximum(eps * 2.0 ** (n_max - j) - 0.5 * w, 0.0)
        x = np.where(np.abs(x_t - mid) <= r, x_t, mid - sigma * r)
        fx = excess(active, x)
        feas = fx <= 0.0
        lo[active], f_lo[active] = np.where(feas, x, a_lo), np.where(feas, fx, fl)
        hi[active], f_hi[active] = np.where(feas, a_hi, x), np.where(feas, fh, fx)
        exact = fx == 0.0  # the root itself (feasible): nothing left to narrow
        hi[active[exact]] = x[exact]
        active = active[(hi[active] - lo[active]) > tol]
    return lo, hi


def limit_acceleration(
    model: DoubleTrackModel,
    v_m_s,
    theta_rad,
    *,
    traction_limit: bool = True,
    rho_max: float | None = None,
    steps: int | None = None,
) -> tuple[np.ndarray, VehicleState]:
    """Largest acceleration magnitude along direction ``theta_rad`` at speed ``v_m_s`` (broadcast).

    The root of ``usage(rho) = 1`` (usage monotone in ``rho``) is bracketed in ``[0, rho_max]`` and
    narrowed by :func:`bracketed_root` until the bracket is narrower than ``rho_max / 2**steps``, the
    error bound of ``steps`` plain bisections, in about a third of their state solves. Every point
    iterates on its own (converged points drop out), so a point's result does not depend on the batch
    it is solved in.

    Parameters
    ----------
    model : DoubleTrackModel
    v_m_s : array_like
        Speed [m/s].
    theta_rad : array_like
        Direction in the (ax, ay) plane: 0 forward (acceleration), pi/2 lateral, pi braking [rad].
    traction_limit : bool
        The traction curve limits the drive force (False: the speed is held whatever the power; the
        driven tyres still carry the drive force). In braking directions it never limits (above the
        top speed the car coasts).
    rho_max : float, optional
        Upper end of the bracket [m/s2] (default ``DEFAULTS["rho_max_m_s2"]``).
    steps : int, optional
        The tolerance is ``rho_max / 2**steps`` [m/s2] (default ``DEFAULTS["bisection_steps"]``).

    Returns
    -------
    rho : ndarray
        Limit magnitude [m/s2]; 0 where even (0, 0) is infeasible (above top speed). Feasible: the
        lower end of the final bracket.
    state : VehicleState
        The state at the limit.
    """
    rho_max = DEFAULTS["rho_max_m_s2"] if rho_max is None else rho_max
    steps = DEFAULTS["bisection_steps"] if steps is None else steps
    tol = rho_max / 2.0**steps
    v, th = np.broadcast_arrays(np.asarray(v_m_s, float), np.asarray(theta_rad, float))
    shape = v.shape
    v, th = v.ravel(), th.ravel()
    c, s = np.cos(th), np.sin(th)
    # in braking directions the traction curve does not limit (above the top speed the car coasts)
    no_power = (c < -1e-9) | (not traction_limit)

    def excess(idx, rho):
        """usage - 1 of the points ``idx`` at magnitude ``rho`` (<= 0 feasible)."""
        st = model.state(v[idx], rho * c[idx], rho * s[idx])
        return np.where(no_power[idx], st.grip_usage, st.usage) - 1.0

    every = np.arange(v.size)
    f_lo = excess(every, np.zeros(v.size))
    ok0 = f_lo <= 0.0
    f_hi = excess(every, np.full(v.size, rho_max))
    if np.any(f_hi <= 0.0):
        raise StageError(
            f"an acceleration of {rho_max} m/s2 is feasible; expected the bracket to hold "
            "the limit (raise DEFAULTS['rho_max_m_s2'])"
        )
    f_lo = np.where(ok0, f_lo, -1.0)  # infeasible at rest: the result is 0 whatever the bracket
    lo, _ = bracketed_root(excess, np.zeros(v.size), np.full(v.size, rho_max), f_lo, f_hi, tol)
    rho = np.where(ok0, lo, 0.0)
    return rho.reshape(shape), model.state(v.reshape(shape), (rho * c).reshape(shape), (rho * s).reshape(shape))


def top_speed(model: DoubleTrackModel) -> float:
    """Largest speed the car reaches on a straight [m/s].

    Where drag and rolling resistance equal the traction curve's force (ax = 0 just feasible), or the
    speed at the curve's last wheel speed (rev limit), whichever is lower.
    """
    p = model.params
    hi = min(DEFAULTS["speed_max_m_s"], p.traction_wheel_speed_rad_s[-1] * p.rolling_radius_rear_m)
    if model.state(hi, 0.0, 0.0).usage <= 1.0:
        return float(hi)
    if model.state(1e-3, 0.0, 0.0).usage > 1.0:
        raise StageError("the car cannot move off: traction force below the resistance at standstill")

    def excess(_idx, speed):
        return model.state(speed, 0.0 * speed, 0.0 * speed).usage - 1.0

    lo_a, hi_a = np.array([1e-3]), np.array([hi])  # feasible at 1e-3 m/s (checked above)
    root, _ = bracketed_root(excess, lo_a, hi_a, excess(None, lo_a), excess(None, hi_a), hi / 2.0**50)
    return float(root[0])


@dataclass(frozen=True)
class AccelerationRun:
    """Straight-line acceleration (arrays over time; SI).

    Attributes
    ----------
    time_s, speed_m_s, distance_m, ax_m_s2 : ndarray
    gear : ndarray
        Gear in use [-].
    top_speed_m_s : float
    """

    time_s: np.ndarray
    speed_m_s: np.ndarray
    distance_m: np.ndarray
    ax_m_s2: np.ndarray
    gear: np.ndarray
    top_speed_m_s: float

    def time_to_speed(self, v_m_s: float) -> float:
        """Time at which the run first reaches ``v_m_s`` [s] (linear between samples)."""
        i = np.nonzero(self.speed_m_s >= v_m_s)[0]
        if len(i) == 0:
            raise StageError(
                f"the acceleration run reaches {self.speed_m_s.max() * 3.6:.1f} km/h; expected {v_m_s * 3.6:.1f} km/h"
            )
        k = i[0]
        if k == 0:
            return float(self.time_s[0])
        v0, v1 = self.speed_m_s[k - 1], self.speed_m_s[k]
        return float(self.time_s[k - 1] + (v_m_s - v0) / (v1 - v0) * (self.time_s[k] - self.time_s[k - 1]))


def _slipping_clutch_limit(model: DoubleTrackModel, v_m_s, rim_lock_m_s: float) -> np.ndarray:
    """Largest forward acceleration [m/s2] at speeds ``v_m_s`` while a standing start's launch clutch slips.

    The slipping clutch holds the engine at the speed it locks at (the driven wheels' rim speed
    ``rim_lock_m_s`` [m/s] at the lock-up): the driveline passes the traction curve's torque there at
    every lower wheel speed (where the curve is below it), and the engine's inertia does not load
    the wheels (its speed does not follow them).
    """
    p = model.params
    w, t = p.traction_wheel_speed_rad_s, p.traction_wheel_torque_nm
    w_lock = rim_lock_m_s / p.rolling_radius_rear_m
    held = np.where(w < w_lock, np.maximum(t, float(np.interp(w_lock, w, t))), t)
    slipping = DoubleTrackModel(replace(p, traction_wheel_torque_nm=held, engine_inertia_kgm2=0.0), model.options)
    return limit_acceleration(slipping, v_m_s, 0.0)[0]


def solve_acceleration(
    model: DoubleTrackModel,
    *,
    start_speed_m_s: float = 0.0,
    end_speed_m_s: float | None = None,
    max_time_s: float = 120.0,
    dt_s: float | None = None,
    n_grid: int = 600,
    top_speed_m_s: float | None = None,
) -> AccelerationRun:
    """Full-throttle straight-line acceleration from ``start_speed_m_s``.

    ``ax_max(v)`` (theta = 0) is tabulated on ``n_grid`` speeds up to the top speed and integrated with
    RK4 (linear interpolation between the grid speeds). At each upshift wheel speed of the workbook
    the drive force is 0 for the shift time (if the workbook has one): the car coasts under drag and
    rolling resistance.

    From standstill with the standing start's driven-wheel slip in the workbook (``launch.slip``
    against ``launch.slip_speed_m_s``: the acceleration stage's ``standing_start_slip``) that slip
    is the traction control's cap (``ModelOptions.drive_slip_profile``) instead of a constant.

    From standstill with the standing start's upshift speeds (``launch.shift_speed_m_s``:
    ``standing_start_shift_speed``) the upshifts come where the car shifted, not where the model's rim
    speed reaches the engine stage's; with its drive profiles (``launch.shift_drive_fraction``) those
    upshifts drive the car's fraction of its acceleration at the request instead of a cut.

    From standstill with the launch clutch's lock-up speed in the workbook
    (``launch.lockup_speed_m_s``: the acceleration stage's ``standing_start_lockup_speed``) the
    speeds below it are driven as the slipping clutch drives them (:func:`_slipping_clutch_limit`:
    the engine held at its lock-up speed, its inertia decoupled) instead of with the driveline locked.

    From standstill (``start_speed_m_s = 0``) with a launch in the workbook
    (``model.params.launch``: the acceleration stage's ``launch_time``, ``launch_speed``,
    ``launch_distance``, measured on the car's standing start), the integration starts at
    (launch_time, launch_speed, launch_distance) instead of (0, 0, 0): the measured launch replaces
    the quasi-steady model below launch_speed, so ``t(v) = t_L + t_qs(v_L -> v)``. The run's first
    sample is still standstill at t = 0 (then the launch end: linear between the two, the launch's
    mean acceleration).

    Parameters
    ----------
    start_speed_m_s : float
        [m/s].
    end_speed_m_s : float, optional
        Stop at this speed [m/s]; default 99.9 % of the top speed.
    max_time_s : float
        Stop after this time [s].
    top_speed_m_s : float, optional
        The model's :func:`top_speed` where the caller has it already [m/s] (default: computed).
    """
    dt = DEFAULTS["acceleration_dt_s"] if dt_s is None else dt_s
    vtop = top_speed(model) if top_speed_m_s is None else float(top_speed_m_s)
    end = 0.999 * vtop if end_speed_m_s is None else end_speed_m_s
    if end > vtop:
        raise StageError(f"end speed {end * 3.6:.1f} km/h above the top speed {vtop * 3.6:.1f} km/h")
    grid = np.linspace(0.0, vtop, n_grid)
    launch = model.params.launch if start_speed_m_s == 0.0 else None
    if launch is not None and launch.slip:
        # the standing start's traction control as the car's holds it: its slip against speed as the cap
        model = model.with_options(drive_slip_profile=(launch.slip_speed_m_s, launch.slip))
    ax_grid, rim_grid = drive_acceleration_table(model, grid, launch)
    coast = coast_acceleration_table(model, grid)

    def acc(v):
        return float(np.interp(v, grid, ax_grid))

    t, v, s = 0.0, float(start_speed_m_s), 0.0
    run = ([t], [v], [s], [acc(v)])
    if launch is not None and launch.time_s > 0:
        # the measured launch: standstill at 0, then its end, where the quasi-steady run takes over
        t, v, s = launch.time_s, launch.speed_m_s, launch.distance_m
        run[3][0] = v / t
        for seq, x in zip(run, (t, v, s, acc(v))):
            seq.append(x)
    shifts = upshift_speeds(model, grid, rim_grid, launch)
    _integrate_acceleration(run, acc, grid, coast, shifts, end, max_time_s, dt)
    ts, vs, ss, axs = run
    vs_a = np.array(vs)
    return AccelerationRun(np.array(ts), vs_a, np.array(ss), np.array(axs), model.gear(vs_a), vtop)


def drive_acceleration_table(model: DoubleTrackModel, grid: np.ndarray, launch) -> tuple[np.ndarray, np.ndarray]:
    """Full-throttle ``ax_max`` [m/s2] and the driven wheels' rim speed [m/s] (slip included) at the ``grid`` speeds.

    With a standing start's ``launch`` that has a lock-up speed, the speeds below it are driven as
    the slipping clutch drives them (:func:`_slipping_clutch_limit`).
    """
    ax_grid, limit_state = limit_acceleration(model, grid, 0.0)
    # the driven wheels' rim speed: the upshifts come at their wheel speed, slip included
    rim_grid = grid * (1.0 + limit_state.drive_slip_ratio)
    if launch is not None and launch.lockup_speed_m_s:
        slipping = grid < launch.lockup_speed_m_s
        rim_lock = float(np.interp(launch.lockup_speed_m_s, grid, rim_grid))
        ax_grid = np.where(slipping, _slipping_clutch_limit(model, grid, rim_lock), ax_grid)
    return ax_grid, rim_grid


def coast_acceleration_table(model: DoubleTrackModel, grid: np.ndarray) -> np.ndarray:
    """Coasting deceleration [m/s2] (traction interrupted): drag and rolling resistance at the static-attitude state."""
    coast_state = model.state(grid, 0.0, 0.0)
    return -(coast_state.drag_n + sum(model.rolling_resistance_n(grid, coast_state.fz))) / (
        model.params.mass_kg + model.rotating_mass(grid, False)
    )


def upshift_speeds(
    model: DoubleTrackModel, grid: np.ndarray, rim_grid: np.ndarray, launch
) -> tuple[np.ndarray, np.ndarray, list]:
    """Vehicle speeds [m/s] of the upshifts, each shift's traction interruption [s] and drive profile.

    Where the rim speed reaches each shift's wheel speed; with a standing start's ``launch`` that has
    its own upshift speeds, those (where the car shifted, with its slip and radius) and the engine
    stage's shifts beyond its last. A profile is ``(time since the request [s], drive fraction [-])``
    of the standing start's upshift (None: the drive is cut for the interruption).
    """
    shift_v = model.params.shift_wheel_speed_rad_s * model.params.rolling_radius_rear_m
    shift_t = model.params.shift_time_s or 0.0
    shift_v = np.interp(shift_v, rim_grid, grid)
    shift_loss = np.full(len(shift_v), shift_t)
    profiles: list = [None] * len(shift_v)
    if launch is not None and launch.shift_speed_m_s:
        n = min(len(launch.shift_speed_m_s), len(shift_v))
        shift_v = np.concatenate([launch.shift_speed_m_s[:n], shift_v[n:]])
        if launch.shift_drive_fraction:
            tau = np.asarray(launch.shift_profile_time_s, dtype=float)
            for i, fraction in enumerate(launch.shift_drive_fraction[:n]):
                f = np.asarray(fraction, dtype=float)
                kept = np.nonzero(f != 1.0)[0]  # the profile ends where its fraction is 1 for good
                last = min(int(kept[-1]) + 2 if kept.size else 1, f.size)
                profiles[i] = (tau[:last], f[:last])
    return shift_v, shift_loss, profiles


def _integrate_acceleration(run, acc, grid, coast, shifts: tuple, end: float, max_time_s: float, dt: float) -> None:
    """Integrate from the run's last sample up to speed ``end`` [m/s] or ``max_time_s`` [s], appending to ``run``.

    ``run`` holds the lists (time [s], speed [m/s], distance [m], ax [m/s2]); ``shifts`` is
    :func:`upshift_speeds`'s. RK4 on ``acc(v)`` [m/s2]; after each upshift with a drive profile the
    car drives at ``f(t - t_request) acc(v_request)`` until the profile's end (``f`` the profile's
    fraction of the acceleration the car had at the request, as the acceleration stage measures it),
    after one without it coasts (``coast`` [m/s2] on ``grid``) for its loss.
    """
    shift_v, shift_loss, profiles = shifts
    ts, vs, ss, axs = run
    t, v, s = ts[-1], vs[-1], ss[-1]
    next_shift = int(np.searchsorted(shift_v, v, side="right"))
    coast_until = -1.0
    profile, t_request, a_request = None, 0.0, 0.0

    def drive(speed: float, time: float) -> float:
        if profile is None:
            return acc(speed)
        return float(np.interp(time - t_request, *profile, right=1.0)) * a_request

    while v < end and t < max_time_s:
        if t < coast_until:
            a = float(np.interp(v, grid, coast))
            v, s = v + a * dt, s + v * dt + 0.5 * a * dt * dt
        else:
            k1 = drive(v, t)
            k2 = drive(v + 0.5 * dt * k1, t + 0.5 * dt)
            k3 = drive(v + 0.5 * dt * k2, t + 0.5 * dt)
            k4 = drive(v + dt * k3, t + dt)
            a = (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
            s += v * dt + dt * dt * (k1 + k2 + k3) / 6.0
            v += a * dt
            if profile is not None and t + dt - t_request > profile[0][-1]:
                profile = None
            if next_shift < len(shift_v) and v >= shift_v[next_shift]:
                if profiles[next_shift] is not None:
                    profile, t_request, a_request = profiles[next_shift], t + dt, acc(v)
                elif shift_loss[next_shift] > 0:
                    coast_until = t + dt + shift_loss[next_shift]
                next_shift += 1
        t += dt
        ts.append(t)
        vs.append(v)
        ss.append(s)
        axs.append(a)


@dataclass(frozen=True)
class BrakingRun:
    """Straight-line braking (arrays from brake onset; SI).

    Attributes
    ----------
    time_s, speed_m_s, distance_m, ax_m_s2 : ndarray
        Distance 0 at brake onset; speed falling.
    pressure_pa : float
        Line pressure [Pa].
    """

    time_s: np.ndarray
    speed_m_s: np.ndarray
    distance_m: np.ndarray
    ax_m_s2: np.ndarray
    pressure_pa: float

    def distance_between(self, v_from_m_s: float, v_to_m_s: float) -> float:
        """Distance from speed ``v_from`` down to ``v_to`` [m]."""
        vmax, vmin = self.speed_m_s[0], self.speed_m_s[-1]
        if not (vmax + 1e-9 >= v_from_m_s > v_to_m_s >= vmin - 1e-9):
            raise StageError(
                f"braking run covers {vmin * 3.6:.1f}..{vmax * 3.6:.1f} km/h; expected "
                f"{v_to_m_s * 3.6:.1f}..{v_from_m_s * 3.6:.1f} km/h inside it"
            )
        d = np.interp([v_from_m_s, v_to_m_s], self.speed_m_s[::-1], self.distance_m[::-1])
        return float(d[1] - d[0])


def solve_braking(
    model: DoubleTrackModel,
    start_speed_m_s: float,
    end_speed_m_s: float,
    *,
    pressure_pa: float | None = None,
    speed_step_m_s: float | None = None,
) -> BrakingRun:
    """Straight-line braking from ``start_speed_m_s`` to ``end_speed_m_s`` at a line pressure.

    The deceleration at each speed is the limit along theta = pi with the brake torques of the
    workbook scaled to ``pressure_pa`` (default: the workbook's maximum pressure), so it is the
    smaller of brakes and grip per axle, plus drag and rolling resistance. ``t = int dv / a``,
    ``s = int v dv / a`` (trapezoid on a speed grid).
    """
    if not start_speed_m_s > end_speed_m_s >= 0:
        raise StageError(f"braking from {start_speed_m_s} to {end_speed_m_s} m/s; expected start > end >= 0")
    m = model if pressure_pa is None else model.with_brake_pressure(pressure_pa)
    step = DEFAULTS["braking_speed_step_m_s"] if speed_step_m_s is None else speed_step_m_s
    n = max(3, int(np.ceil((start_speed_m_s - end_speed_m_s) / step)) + 1)
    v = np.linspace(start_speed_m_s, end_speed_m_s, n)
    rho, _ = limit_acceleration(m, v, np.pi)
    if np.any(rho <= 0):
        raise StageError("braking: no deceleration at some speed; expected brakes and grip > 0")
    dv = -np.diff(v)
    inv = 1.0 / rho
    t = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * dv)])
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] * inv[1:] + v[:-1] * inv[:-1]) * dv)])
    return BrakingRun(t, v, s, -rho, m.brake_pressure_pa)


@dataclass(frozen=True)
class LateralLimit:
    """Steady-state maximum lateral acceleration over speed (SI).

    Attributes
    ----------
    speed_m_s, ay_max_m_s2 : ndarray
    steer_rad, beta_rad, roll_rad, ride_height_front_m, ride_height_rear_m : ndarray
        Attitude at the limit.
    fz_n : ndarray, shape (4, n)
        Wheel loads FO, FI, RO, RI at the limit [N].
    aero_outside : ndarray of bool
        The network was asked outside its domain at the limit.
    """

    speed_m_s: np.ndarray
    ay_max_m_s2: np.ndarray
    steer_rad: np.ndarray
    beta_rad: np.ndarray
    roll_rad: np.ndarray
    ride_height_front_m: np.ndarray
    ride_height_rear_m: np.ndarray
    fz_n: np.ndarray
    aero_outside: np.ndarray


def solve_max_lateral(model: DoubleTrackModel, speed_m_s, *, traction_limit: bool = True) -> LateralLimit:
    """Steady-state maximum lateral acceleration at each speed (ax = 0, force and yaw balance).

    ``traction_limit=False`` holds the speed whatever the traction curve (as a speed-controlled
    reference manoeuvre does, also above the top speed); the rear tyres still carry the drive force.
    """
    v = np.atleast_1d(np.asarray(speed_m_s, dtype=float))
    rho, st = limit_acceleration(model, v, np.pi / 2, traction_limit=traction_limit)
    return LateralLimit(
        v,
        rho,
        st.delta_rad,
        st.beta_rad,
        st.roll_rad,
        st.ride_height_front,
        st.ride_height_rear,
        st.fz,
        st.aero_outside,
    )


@dataclass(frozen=True)
class GGVEnvelope:
    """The g-g-v envelope: limit accelerations on a grid of speeds x directions (SI).

    Attributes
    ----------
    speed_m_s : ndarray, shape (n_v,)
    direction_rad : ndarray, shape (n_d,)
        Directions in [0, 2 pi): 0 forward, pi/2 lateral, pi braking.
    ax_m_s2, ay_m_s2 : ndarray, shape (n_v, n_d)
        Limit point per speed and direction.
    top_speed_m_s : float
    aero_outside_fraction : float
        Share of limit points at which the network was asked outside its domain.
    """

    speed_m_s: np.ndarray
    direction_rad: np.ndarray
    ax_m_s2: np.ndarray
    ay_m_s2: np.ndarray
    top_speed_m_s: float
    aero_outside_fraction: float = 0.0

    def boundary(self):
        """For each speed, the drive (upper) and brake (lower) ax boundary over ay >= 0.

        The upper branch runs from theta = 0 to the largest ay among 0 <= theta <= pi/2, the lower one
        from theta = pi back to the largest ay among pi/2 <= theta <= pi (the outer branch: the most
        braking at each ay; the envelope may bulge beyond the pure-lateral ay while braking). Points
        that do not increase ay are dropped, so each branch is a function of ay.

        Returns
        -------
        ay_upper, ax_upper, ay_lower, ax_lower : list of ndarray
            One array per speed, ay increasing [m/s2].
        """
        out = ([], [], [], [])
        d = self.direction_rad
        up = np.nonzero((d >= 0) & (d <= np.pi / 2 + 1e-12))[0]
        lo = np.nonzero((d >= np.pi / 2 - 1e-12) & (d <= np.pi + 1e-12))[0][::-1]  # from pi towards pi/2
        for i in range(len(self.speed_m_s)):
            for idx, (k_ay, k_ax) in ((up, (0, 1)), (lo, (2, 3))):
                ay, ax = self.ay_m_s2[i, idx], self.ax_m_s2[i, idx]
                stop = int(np.argmax(ay)) + 1
                ay, ax = ay[:stop], ax[:stop]
                keep = np.concatenate([[True], ay[1:] > np.maximum.accumulate(ay)[:-1]])
                out[k_ay].append(ay[keep])
                out[k_ax].append(ax[keep])
        return out

    def ay_max(self, v_m_s):
        """Pure lateral limit (ax = 0 direction) interpolated in speed [m/s2]."""
        k = int(np.argmin(np.abs(self.direction_rad - np.pi / 2)))
        return np.interp(v_m_s, self.speed_m_s, self.ay_m_s2[:, k])


def envelope_speeds(min_speed_m_s: float, top_speed_m_s: float, n_speeds: int, top_nodes: int) -> np.ndarray:
    """The envelope's speed grid [m/s]: ``n_speeds`` uniform speeds ``min_speed_m_s`` .. top speed,
    plus ``top_nodes`` in the last interval at ``v_top - dv / 2^k`` (k = 1 .. ``top_nodes``).

    Near the top speed the drive left to hold a speed falls to 0 and ``ay_max`` with it, roughly as
    the square root of the drive left (the tyres' cornering drag needs drive): from its largest value
    to 0 within the last 1 % of the speed on a rev-limited car. Nodes halving their distance to the
    top speed resolve that fall at any scale.
    """
    v = np.linspace(min_speed_m_s, top_speed_m_s, n_speeds)
    if n_speeds < 2 or top_nodes <= 0:
        return v
    dv = v[-1] - v[-2]
    top = top_speed_m_s - dv / 2.0 ** np.arange(1, top_nodes + 1)
    return np.concatenate([v[:-1], top, v[-1:]])


def build_envelope(
    model: DoubleTrackModel,
    *,
    n_speeds: int = 20,
    n_directions: int = 36,
    min_speed_m_s: float = 5.0,
    top_nodes: int = DEFAULTS["envelope_top_nodes"],
    speeds_m_s=None,
) -> GGVEnvelope:
    """The g-g-v envelope on the speeds of :func:`envelope_speeds` (``n_speeds`` uniform ones
    ``min_speed_m_s`` .. top speed and ``top_nodes`` towards the top speed), or on ``speeds_m_s``,
    x ``n_directions``.

    Directions are ``2 pi k / n_directions`` (``n_directions`` divisible by 4, so that 0, pi/2 and pi
    are on the grid).
    """
    if n_directions % 4:
        raise ValueError(f"n_directions = {n_directions}; expected a multiple of 4 (0, pi/2, pi on the grid)")
    vtop = top_speed(model)
    v = (
        envelope_speeds(min_speed_m_s, vtop, n_speeds, top_nodes)
        if speeds_m_s is None
        else np.asarray(speeds_m_s, float)
    )
    th = 2 * np.pi * np.arange(n_directions) / n_directions
    V, TH = np.meshgrid(v, th, indexing="ij")
    rho, st = limit_acceleration(model, V, TH)
    ax, ay = rho * np.cos(TH), rho * np.sin(TH)
    ax[np.abs(ax) < 1e-12] = 0.0
    return GGVEnvelope(v, th, ax, ay, vtop, float(np.mean(st.aero_outside)))
