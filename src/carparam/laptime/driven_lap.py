"""The full vehicle on the lap: a driver model drives the vehicle-dynamics FMU along a target lap.

The target is a path with a speed profile vs distance (:class:`DrivenPath`: line ``x, y``, heading,
curvature, speed and acceleration on a uniform distance grid), usually the simplified model's QSS
lap (:func:`path_from_lap`). The FMU runs in co-simulation (FMI 2.0, one instance reused, a lean
``doStep`` loop); its inputs ``throttle``, ``brake_pressure`` and ``steering_wheel_angle`` are set
every communication step ``dt`` from the driver below (docs/consistency.md, "Driven lap").

Lateral: preview steering on the path. ``s`` is the vehicle's projection on the path, ``e_y`` its
lateral offset (left +). The look-ahead distance grows with speed, ``L_d = max(L_min, T_p v)``; the
pure-pursuit curvature to the path point ``P(s + L_d)``, seen from the vehicle's CoG along its
course (yaw + body slip: the direction it moves in) at ``(x_v, y_v)``, is ``k_pp = 2 y_v / (x_v^2 + y_v^2)``. For a vehicle exactly on the path the
same construction gives ``k_pp0`` (small errors: ``k_pp - k_pp0 = -2 e_y / L_d^2 - 2 e_psi / L_d``,
gains that fall with speed). The pursuit starts from the pose the vehicle reaches in the prediction
time ``T_pr`` (its lateral response lag) on its present curvature ``k_v = a_n / v^2``: position
advanced by ``v T_pr`` along the course turned by ``k_v v T_pr / 2``, course turned by ``k_v v T_pr``,
against the path at ``s + v T_pr`` (not below PREDICTION_MIN_SPEED_M_S: a launch's ``a_n / v^2`` is
noise). Without it the steer lags the command and the loop weaves at speed (gt-ref above 200 km/h).
The curvature command adds the path's curvature ahead as feed-forward::

    k_cmd = k(s + v T_ff) + (k_pp - k_pp0)
    I_k  <- I_k + K_i (k_cmd - a_n / v^2) dt      (held at the steering stop or past the front peak slip)
    D_r  <- D_r + (K_r (k(s + v T_ff) - r / v) - D_r) dt / T_r       (yaw-rate damping, filtered)
    steering-wheel angle = SW(v, v^2 k_cmd) + L (I_k + D_r) / g_sw + K_a e_r / g_sw

``r`` is the yaw rate, so ``v k(s + v T_ff)`` is the path's yaw rate: ``D_r`` damps the yaw
motion against it (it adds no steer past the front peak slip). ``e_r`` is the rear axle's slip
angle ``atan((v_y + x_r r) / v_x)`` beyond the steady-cornering limit's (:meth:`SteerMap.limit_rear_slip`,
``x_r`` the rear axle's position from the CoG, negative): where the rear slides further than the
steady corner needs (power oversteer at the limit), the driver counter-steers by ``K_a e_r``.

``SW(v, a)`` is the vehicle's own steady-state steering-wheel angle at speed ``v`` and path-normal
acceleration ``a`` (:class:`SteerMap`, from the reference manoeuvres' steady cornering; outside
its speeds the nearest speed's plus the kinematic steer ``(L / g_sw) a (1 / v^2 - 1 / v_b^2)``;
without it ``L k_cmd / g_sw``, Ackermann). ``a_n / v^2`` is the curvature the vehicle's CoG runs on, so
``I_k`` supplies what the feed-forward misses (transients, the combined slip of a braking or
driving corner).
``L`` is the FMU's wheelbase, ``g_sw`` the road-wheel steer per steering-wheel angle, measured on
the FMU at the start (one probe step from a saved state).

Longitudinal: speed tracking by feed-forward from the target acceleration ``a_t`` read at the
distance ``s + v T_lon`` plus PI on the error against the target speed ``v_t`` read at ``s + v T_fb``
(``T_fb`` < ``T_lon``: the feed-forward leads by the brake and throttle application, the speed
error is the vehicle's own, so the brake starts where the target's braking does, not ``T_lon`` early)::

    u = u_ff + K_p (v_t - v) + I_v,   I_v <- I_v + K_i,v (v_t - v) dt  (held while u is saturated,
                                                                      or rising on the rev limiter)
    u_ff = 1 (a_t > a_eps: the QSS lap accelerates at its traction limit), a_t / a_brake (a_t < -a_eps), else 0
    throttle = clip(u, 0, 1),   brake pressure = clip(-u, 0, 1) p_max f_abs

On the rev limiter (the mapping's ``engine_speed`` at or above ``rev_limit_rad_s``) the limiter,
not a lack of throttle, holds the speed below the target: a wound-up throttle would only make a
hybrid's motor, which the limiter does not cut, deploy more. With ``throttle_hold`` the throttle
also holds while ``|beta|`` exceeds the steer map's steady-limit body slip (a breakdown switch);
``rear_slip_throttle_gain`` ``K_t`` takes the throttle to ``(1 - K_t |e_r|)`` of the command while
the rear axle slides beyond its limit (a breakdown switch, off: it costs lap time).
``a_brake`` is the target's largest deceleration, ``p_max`` the car's brake pressure range; a
wheel slipping beyond ``lock_slip_ratio`` lowers ``f_abs`` (the driver modulates as an ABS does,
the model's brakes are ideal ABS). Downshifts are the FMU's own (``downshift_enabled``).

Where the full vehicle cannot hold the target (path error above ``path_error_limit_m``, body slip
above ``body_slip_limit_rad``, or the steer at its stop for ``steer_saturated_time_s``) the driver
lowers its target over the corner it is in (or the last one it left) by ``speed_step``, rebuilds the
braking into and the drive out of it on the target's own acceleration limits, and retries from the
last saved FMU state before the new braking point. The result is the full vehicle's own lap at the
target or below it. Without lowering (``lower_target = False``) a violation stops the run with the
distance and the path error; a corner lowered below ``speed_factor_min`` stops it with the
distance of the corner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
from pydantic import Field

from carparam.errors import FmuError, InputFileError, StageError
from carparam.fmu.mapping import ExperimentMapping
from carparam.stage_options import StageOptions
from carparam.units import from_si, to_si

__all__ = [
    "DriverOptions",
    "DrivenPath",
    "DrivenLap",
    "DriverLostPath",
    "SteerMap",
    "path_from_lap",
    "circle_path",
    "straight_path",
    "target_profile",
    "drive_path",
    "drive_path_isolated",
    "drive_paths",
    "SIGNALS",
    "CONTROLS",
]

#: Semantic signals the driver reads every step (mapping ``[signals]``).
SIGNALS = (
    "x_position",
    "y_position",
    "yaw_angle",
    "vx",
    "vy",
    "speed",
    "ax",
    "ay",
    "body_slip",
    "steer_fl",
    "steer_fr",
    "steer_saturated",
    "gear",
    "kappa_fl",
    "kappa_fr",
    "kappa_rl",
    "kappa_rr",
    "wheel_x_front",
    "wheel_x_rear",
    "alpha_fl",
    "alpha_fr",
    "yaw_rate",
)
#: Signals read where the mapping names them: a hybrid's energy counter (recorded) and the engine
#: speed (the speed loop's anti-windup on the rev limiter).
OPTIONAL_SIGNALS = ("motor_energy_used", "engine_speed")
#: Semantic inputs (mapping ``[inputs]``) the driver sets every step.
CONTROLS = ("throttle", "brake_pressure", "steering_wheel_angle")
#: Curvature above which a point belongs to a corner [1/m]; corners closer than CORNER_GAP_M merge.
CORNER_CURVATURE_1PM = 1.0 / 1000.0
CORNER_GAP_M = 30.0
#: Speed below which the pursuit starts from the vehicle's present pose [m/s]: there its measured
#: curvature a_n / v^2 is noise (a launch) and its lateral response lag moves it by centimetres.
PREDICTION_MIN_SPEED_M_S = 5.0
#: Target acceleration below which the speed feed-forward is 0 [m/s2].
FEED_FORWARD_DEADBAND_M_S2 = 0.3
#: Rate of the driver's brake release / reapply per unit of wheel slip beyond / below lock_slip_ratio [1/s].
ABS_GAIN = 40.0
_DRIVELINE_ENGINE = 1.0


class DriverOptions(StageOptions):
    """Driver model of the driven lap (car.toml ``[options.reference_lap]``), SI."""

    track: str | None = Field(None, description="track CSV, relative to the car folder (the stage runs when given)")
    preview_time_s: float = Field(0.8, gt=0, description="look-ahead time T_p of the pure-pursuit point [s]")
    lookahead_min_m: float = Field(5.0, gt=0, description="shortest look-ahead distance L_min [m]")
    prediction_time_s: float = Field(
        0.1,
        ge=0,
        description="the pursuit starts from the pose the vehicle reaches in this time on its present curvature "
        "(its lateral response lag) [s]",
    )
    curvature_preview_time_s: float = Field(0.1, ge=0, description="preview T_ff of the curvature feed-forward [s]")
    curvature_gain_per_s: float = Field(1.0, ge=0, description="integral gain K_i of the curvature loop [1/s]")
    speed_preview_time_s: float = Field(
        0.1, ge=0, description="preview T_lon of the target acceleration (the speed feed-forward) [s]"
    )
    speed_feedback_preview_time_s: float = Field(
        0.06,
        ge=0,
        description="preview T_fb of the target speed the speed PI tracks (the vehicle's longitudinal response lag) [s]",
    )
    speed_kp_per_m_s: float = Field(0.5, gt=0, description="speed PI proportional gain [1 per m/s]")
    speed_ki_per_m: float = Field(0.5, ge=0, description="speed PI integral gain [1 per m]")
    path_error_limit_m: float = Field(1.0, gt=0, description="largest lateral path error before lowering [m]")
    body_slip_limit_rad: float = Field(0.15, gt=0, description="largest body slip before lowering [rad]")
    steer_saturated_time_s: float = Field(0.3, gt=0, description="time at the steering stop before lowering [s]")
    start_grace_time_s: float = Field(
        2.0,
        ge=0,
        description="the checks start after this time, once the vehicle is within half the path error limit "
        "(the FMU starts with the steer at 0) [s]",
    )
    lower_target: bool = Field(True, description="lower the target where the vehicle cannot hold it (else stop)")
    speed_step: float = Field(
        0.0025, gt=0, lt=0.5, description="fraction of the corner's target speed lowered per retry"
    )
    speed_factor_min: float = Field(0.5, gt=0, lt=1, description="lowest fraction of the target speed tried")
    checkpoint_spacing_m: float = Field(25.0, gt=0, description="distance between saved FMU states [m]")
    lock_slip_ratio: float = Field(0.15, gt=0, description="wheel slip ratio the driver's braking keeps below [1]")
    brake_pressure_max_bar: float | None = Field(
        None, gt=0, description="brake line pressure at full pedal [bar]; default [options.braking] max_pressure_bar"
    )
    traction_control_slip_target: float = Field(0.08, gt=0, lt=1, description="the car's traction control [1]")
    throttle_hold: bool = Field(
        False,
        description="the throttle does not open while |body slip| exceeds the steady-cornering limit's "
        "(the steer map's body slip at its largest ay)",
    )
    yaw_rate_gain: float = Field(
        1.0,
        ge=0,
        description="steer on the yaw-rate error: curvature K_r (k(s + v T_ff) - r / v) added to the "
        "command (r the yaw rate, v k(s + v T_ff) the path's) [1]",
    )
    yaw_rate_filter_time_s: float = Field(
        0.05,
        gt=0,
        description="time constant of the first-order filter on the yaw-rate term (keeps the loop stable "
        "where the yaw rate follows the steer within a step, at low speed) [s]",
    )
    rear_slip_steer_gain: float = Field(
        2.0,
        ge=0,
        description="counter-steer per rad of rear-axle slip angle beyond the steady-cornering limit's "
        "(road-wheel steer) [1]",
    )
    rear_slip_throttle_gain: float = Field(
        0.0,
        ge=0,
        description="throttle taken off per rad of rear-axle slip angle beyond the steady-cornering limit's, "
        "as a fraction of the commanded throttle [1/rad]",
    )
    laps: int = Field(1, ge=1, description="laps driven (closed paths); the last one is the result")
    stop_time_factor: float = Field(3.0, gt=1, description="stop after this x the target's time (a stuck run) [1]")

    @classmethod
    def from_dict(cls, options: dict, path=None) -> DriverOptions:
        """:meth:`from_table` for ``[options.reference_lap]``."""
        return cls.from_table(options, stage="reference_lap", path=path)


@dataclass(frozen=True)
class DrivenPath:
    """A target line and speed profile on a uniform distance grid (SI).

    Attributes
    ----------
    name : str
    s_m, x_m, y_m, heading_rad, kappa_1pm, speed_m_s, ax_m_s2 : ndarray
        Distance, position, heading (unwrapped), curvature (left +), target speed and acceleration.
    length_m : float
        Path length (a closed path's lap length).
    closed : bool
    """

    name: str
    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    kappa_1pm: np.ndarray
    speed_m_s: np.ndarray
    ax_m_s2: np.ndarray
    length_m: float
    closed: bool

    @property
    def spacing_m(self) -> float:
        return float(self.s_m[1] - self.s_m[0])

    def with_speed(self, speed_m_s: np.ndarray) -> DrivenPath:
        """The same line with another speed profile (acceleration from it)."""
        v = np.asarray(speed_m_s, float)
        nxt = np.roll(v, -1) if self.closed else np.append(v[1:], v[-1])
        ax = (nxt**2 - v**2) / (2.0 * self.spacing_m)
        return DrivenPath(
            self.name, self.s_m, self.x_m, self.y_m, self.heading_rad, self.kappa_1pm, v, ax, self.length_m, self.closed
        )


def _heading(x, y, closed: bool) -> np.ndarray:
    if closed:
        dx, dy = np.roll(x, -1) - np.roll(x, 1), np.roll(y, -1) - np.roll(y, 1)
    else:
        dx, dy = np.gradient(x), np.gradient(y)
    return np.unwrap(np.arctan2(dy, dx))


def path_from_lap(track, lap) -> DrivenPath:
    """The QSS lap's line and speed profile (``Track`` + ``LapResult`` of :mod:`carparam.laptime`)."""
    x, y = np.asarray(track.x_m, float), np.asarray(track.y_m, float)
    p = DrivenPath(
        track.name,
        np.asarray(track.s_m, float),
        x,
        y,
        _heading(x, y, True),
        np.asarray(track.kappa_1pm, float),
        np.asarray(lap.speed_m_s, float),
        np.asarray(lap.ax_m_s2, float),
        float(track.length_m),
        True,
    )
    return p.with_speed(p.speed_m_s)


def circle_path(radius_m: float, speed_m_s: float, *, spacing_m: float = 1.0) -> DrivenPath:
    """A closed left-hand circle of ``radius_m`` at constant target speed."""
    n = max(16, int(round(2 * math.pi * radius_m / spacing_m)))
    length = 2 * math.pi * radius_m
    s = np.arange(n) * (length / n)
    th = s / radius_m
    x, y = radius_m * np.sin(th), radius_m * (1 - np.cos(th))
    v = np.full(n, float(speed_m_s))
    return DrivenPath(
        f"circle R{radius_m:g} m", s, x, y, th.copy(), np.full(n, 1.0 / radius_m), v, np.zeros(n), length, True
    )


def straight_path(length_m: float, speed_m_s, *, spacing_m: float = 1.0) -> DrivenPath:
    """An open straight (heading 0) with the target speed profile ``speed_m_s`` (scalar or per point)."""
    n = int(round(length_m / spacing_m)) + 1
    s = np.linspace(0.0, length_m, n)
    v = np.broadcast_to(np.asarray(speed_m_s, float), (n,)).copy()
    z = np.zeros(n)
    return DrivenPath(
        f"straight {length_m:g} m", s, s.copy(), z, z.copy(), z.copy(), v, z.copy(), length_m, False
    ).with_speed(v)


@dataclass(frozen=True)
class SteerMap:
    """The vehicle's own steady-state steering-wheel angle vs path-normal acceleration, per speed (SI).

    From the reference manoeuvres' steady-cornering curves (``cornering_curves``: speed, ay,
    steering_wheel_angle): the driver's steer feed-forward. Linear in speed between the blocks;
    beyond a block's largest ay its last angle (the limit) is held. Outside the blocks' speeds the
    nearest block's angle at ``a`` plus the kinematic (Ackermann) steer the other speed needs for
    the same ``a``, ``K a (1 / v^2 - 1 / v_b^2)`` (``K = kinematic_rad_m``, the angle per unit path
    curvature: wheelbase over road-wheel steer per steering-wheel angle): below the slowest block
    the same ``a`` is a tighter corner (a 15 m hairpin at 8 m/s needs about 4.6 x the slowest
    block's geometric steer at 17 m/s), so holding that block's angle leaves the steer short and
    the curvature loop winds up. ``K = 0``: the nearest block's angle is held.
    """

    speed_m_s: tuple
    ay_m_s2: tuple  # one array per speed, increasing
    steering_wheel_rad: tuple
    #: body slip at each block's largest steady ay (a left-hand turn, ay > 0) [rad] (None: not given)
    limit_body_slip_rad: tuple | None = None
    #: steering-wheel angle per unit path curvature of the kinematic part, L / g_sw [rad m] (0: none)
    kinematic_rad_m: float = 0.0

    @classmethod
    def from_table(cls, speed, ay, steering_wheel, body_slip=None, *, kinematic_rad_m: float = 0.0) -> SteerMap:
        """From the columns of the ``cornering_curves`` table (one block of rows per speed).

        ``body_slip`` [rad], where given, sets :meth:`limit_body_slip` and :meth:`limit_rear_slip`
        (the driver's throttle hold and rear-slip feedback). ``kinematic_rad_m`` [rad m]: the
        steering-wheel angle per unit path curvature (0: the driver sets it from the FMU).
        """
        speed, ay, sw = (np.asarray(c, float) for c in (speed, ay, steering_wheel))
        vs = sorted(set(speed.tolist()))
        if not vs:
            raise StageError("cornering_curves is empty; expected one block of rows per cornering speed")
        rows = [np.argsort(ay[speed == v]) for v in vs]
        beta = None
        if body_slip is not None:
            b = np.asarray(body_slip, float)
            beta = tuple(float(b[speed == v][r][-1]) for v, r in zip(vs, rows))
        return cls(
            tuple(vs),
            tuple(np.r_[0.0, ay[speed == v][r]] for v, r in zip(vs, rows)),
            tuple(np.r_[0.0, sw[speed == v][r]] for v, r in zip(vs, rows)),
            beta,
            float(kinematic_rad_m),
        )

    def limit_body_slip(self, v: float) -> float:
        """|Body slip| of the steady-cornering limit at speed ``v`` [rad] (linear between speeds; inf: not given)."""
        if self.limit_body_slip_rad is None:
            return math.inf
        return float(np.interp(v, self.speed_m_s, np.abs(self.limit_body_slip_rad)))

    def limit_rear_slip(self, v: float, rear_axle_x_m: float) -> float:
        """|Rear-axle slip angle| of the steady-cornering limit at speed ``v`` [rad] (inf: no body slip given).

        Per speed block ``|beta + x_r a / v^2|`` at its largest steady ``a`` (steady: yaw rate ``a / v``;
        ``x_r`` the rear axle's position ahead of the CoG [m], negative), linear between the speeds.
        """
        if self.limit_body_slip_rad is None:
            return math.inf
        return float(np.interp(v, self.speed_m_s, self.rear_slip_limits(rear_axle_x_m)))

    def rear_slip_limits(self, rear_axle_x_m: float) -> np.ndarray:
        """|Rear-axle slip angle| at each speed block's largest steady ay [rad] (:meth:`limit_rear_slip`'s nodes)."""
        if self.limit_body_slip_rad is None:
            return np.full(len(self.speed_m_s), math.inf)
        return np.array(
            [
                abs(math.atan(math.tan(b) + rear_axle_x_m * float(a[-1]) / vb**2))
                for vb, a, b in zip(self.speed_m_s, self.ay_m_s2, self.limit_body_slip_rad)
            ]
        )

    @cached_property
    def _limit_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """Each speed block's largest steady ay [m/s2] and its steering-wheel angle [rad] (built once: read every step)."""
        return np.array([float(a[-1]) for a in self.ay_m_s2]), self.limit_steering_wheels()

    def limit_ay(self, v: float) -> float:
        """Largest steady path-normal acceleration at speed ``v`` [m/s2] (linear between speeds, held outside)."""
        return float(np.interp(v, self.speed_m_s, self._limit_nodes[0]))

    def limit_steering_wheels(self) -> np.ndarray:
        """Steering-wheel angle at each speed block's largest steady ay [rad] (:meth:`limit_steering_wheel`'s nodes)."""
        return np.array([float(sw[-1]) for sw in self.steering_wheel_rad])

    def _kinematic_beyond(self, v: float, a: float) -> float:
        """The kinematic steer ``K a (1 / v^2 - 1 / v_b^2)`` a speed outside the blocks adds to the nearest block's [rad].

        ``a`` [m/s2] (>= 0) is held at that block's largest steady ay; 0 within the blocks' speeds.
        """
        vs = self.speed_m_s
        if self.kinematic_rad_m == 0 or vs[0] <= v <= vs[-1]:
            return 0.0
        k = 0 if v < vs[0] else len(vs) - 1
        a = min(a, float(self.ay_m_s2[k][-1]))
        return self.kinematic_rad_m * a * (1.0 / max(v, 1e-6) ** 2 - 1.0 / vs[k] ** 2)

    def limit_steering_wheel(self, v: float) -> float:
        """Steering-wheel angle at the steady-cornering limit at speed ``v`` [rad] (linear between speeds).

        Outside the blocks' speeds the nearest block's, plus the kinematic steer of that block's
        limit ay at ``v`` (:meth:`steering_wheel`).
        """
        lim = float(np.interp(v, self.speed_m_s, self._limit_nodes[1]))
        vs = self.speed_m_s
        return lim if vs[0] <= v <= vs[-1] else lim + self._kinematic_beyond(v, self.limit_ay(v))

    def steering_wheel(self, v: float, a: float) -> float:
        """Steering-wheel angle [rad] for path-normal acceleration ``a`` [m/s2] (signed) at speed ``v`` [m/s]."""
        vs = self.speed_m_s
        sign, a = (1.0, a) if a >= 0 else (-1.0, -a)
        if v <= vs[0] or len(vs) == 1:
            sw = float(np.interp(a, self.ay_m_s2[0], self.steering_wheel_rad[0]))
        elif v >= vs[-1]:
            sw = float(np.interp(a, self.ay_m_s2[-1], self.steering_wheel_rad[-1]))
        else:
            k = next(i for i in range(1, len(vs)) if vs[i] >= v)
            w = (v - vs[k - 1]) / (vs[k] - vs[k - 1])
            lo = float(np.interp(a, self.ay_m_s2[k - 1], self.steering_wheel_rad[k - 1]))
            hi = float(np.interp(a, self.ay_m_s2[k], self.steering_wheel_rad[k]))
            sw = lo + w * (hi - lo)
        return sign * (sw + self._kinematic_beyond(v, a))


# --------------------------------------------------------------------------- target lowering
def corners(path: DrivenPath) -> list[tuple[int, int]]:
    """Index ranges ``[a, b)`` of the corners (|curvature| above CORNER_CURVATURE_1PM, merged over short gaps).

    A closed path whose every point is a corner is one corner ``(0, n)``.
    """
    on = np.abs(path.kappa_1pm) > CORNER_CURVATURE_1PM
    n = len(on)
    if on.all():
        return [(0, n)]
    gap = max(1, int(round(CORNER_GAP_M / path.spacing_m)))
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
    segs = [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]
    merged: list[list[int]] = []
    for a, b in segs:
        if merged and a - merged[-1][1] <= gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    if path.closed and len(merged) > 1 and merged[0][0] == 0 and merged[-1][1] == n:
        merged[0][0] = merged[-1][0] - n  # a corner across the start line
        merged.pop()
    return [(a, b) for a, b in merged]


def _limits(path: DrivenPath):
    """The target's own acceleration and deceleration limits vs speed (bins of 2 m/s) [m/s2]."""
    v, ax = path.speed_m_s, path.ax_m_s2
    edges = np.arange(0.0, float(v.max()) + 4.0, 2.0)
    idx = np.digitize(v, edges) - 1
    vc, up, lo = [], [], []
    for k in range(len(edges) - 1):
        sel = idx == k
        if sel.any():
            vc.append(0.5 * (edges[k] + edges[k + 1]))
            up.append(max(float(ax[sel].max()), 0.5))
            lo.append(max(float(-ax[sel].min()), 1.0))
    return np.array(vc), np.array(up), np.array(lo)


def target_profile(path: DrivenPath, factors: dict[int, float]) -> DrivenPath:
    """``path`` with corner ``c``'s target speed times ``factors[c]`` (index into :func:`corners`).

    The braking into and the drive out of a lowered corner follow the target's own acceleration
    limits vs speed; elsewhere the target is unchanged.
    """
    v0 = path.speed_m_s
    n = len(v0)
    cap = v0.copy()
    for c, (a, b) in enumerate(corners(path)):
        f = factors.get(c, 1.0)
        if f < 1.0:
            idx = np.arange(a, b) % n
            cap[idx] = np.minimum(cap[idx], f * v0[idx])
    vc, up, lo = _limits(path)
    ds = path.spacing_m
    reps = 3 if path.closed else 1
    c3 = np.tile(cap, reps).tolist()
    m = len(c3)
    fwd = c3[:]
    for i in range(m - 1):
        acc = float(np.interp(fwd[i], vc, up))
        fwd[i + 1] = min(c3[i + 1], math.sqrt(fwd[i] ** 2 + 2 * acc * ds))
    bwd = fwd[:]
    for i in range(m - 1, 0, -1):
        dec = float(np.interp(bwd[i], vc, lo))
        bwd[i - 1] = min(bwd[i - 1], math.sqrt(bwd[i] ** 2 + 2 * dec * ds))
    v = np.array(bwd[(reps // 2) * n : (reps // 2 + 1) * n]) if path.closed else np.array(bwd)
    # where nothing was lowered the target stays the model's own (the passes only round it)
    v = np.where(np.abs(v - v0) < 1e-9 * np.maximum(v0, 1.0), v0, np.minimum(v, v0))
    return path.with_speed(v)


# --------------------------------------------------------------------------- result
class DriverLostPath(StageError):
    """The driver lost the path (not lowering, or nothing left to lower): distance and path error."""


class CannotFollowTrack(StageError):
    """The vehicle cannot hold a corner at any speed the driver tries (distance along the lap, why)."""


@dataclass(frozen=True)
class DrivenLap:
    """The full vehicle's run along a :class:`DrivenPath` (per communication step; SI).

    Attributes
    ----------
    path : DrivenPath
        The target finally driven (with its lowered corners).
    time_s, s_m, speed_m_s, ax_m_s2, an_m_s2, path_error_m, throttle, brake_pressure_pa,
    steering_wheel_angle_rad, body_slip_rad, gear, x_m, y_m : ndarray
        Per step of the result lap: time from the lap's start, distance along the path, speed,
        tangential and path-normal acceleration, lateral offset from the path (left +), the
        driver's inputs, body slip, gear, position in the path's frame.
    lap_time_s : float
        Time from ``s = 0`` to ``s = length`` (closed) or to the path's end (open).
    lowered : tuple of (s_start_m, s_end_m, factor)
        Corners whose target the driver lowered, with the fraction of the target speed it held.
    retries : int
    simulated_time_s : float
        FMU time simulated in all, retries included.
    steer_ratio : float
        Road-wheel steer per steering-wheel angle measured on the FMU [1].
    metrics : dict
    motor_energy_j : ndarray or None
        A hybrid motor's energy used since the run's start (its budget's counter), per step [J], where the mapping names
        ``motor_energy_used`` (:data:`OPTIONAL_SIGNALS`); else None.
    """

    path: DrivenPath
    time_s: np.ndarray
    s_m: np.ndarray
    speed_m_s: np.ndarray
    ax_m_s2: np.ndarray
    an_m_s2: np.ndarray
    path_error_m: np.ndarray
    throttle: np.ndarray
    brake_pressure_pa: np.ndarray
    steering_wheel_angle_rad: np.ndarray
    body_slip_rad: np.ndarray
    gear: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    lap_time_s: float
    lowered: tuple
    retries: int
    simulated_time_s: float
    steer_ratio: float
    metrics: dict = field(default_factory=dict)
    motor_energy_j: np.ndarray | None = None

    def on_grid(self, s_m) -> dict[str, np.ndarray]:
        """Time [s], speed [m/s], tangential / path-normal acceleration [m/s2], path error [m] at distances ``s_m``."""
        s = np.asarray(s_m, float)
        return {
            "time": np.interp(s, self.s_m, self.time_s),
            "speed": np.interp(s, self.s_m, self.speed_m_s),
            "ax": np.interp(s, self.s_m, self.ax_m_s2),
            "an": np.interp(s, self.s_m, self.an_m_s2),
            "path_error": np.interp(s, self.s_m, self.path_error_m),
        }


# --------------------------------------------------------------------------- the FMU session
class _Session:
    """One FMI 2.0 co-simulation instance of the vehicle FMU, driven step by step."""

    def __init__(self, fmu_path, mapping: ExperimentMapping, start_values: dict, step_s: float):
        from carparam.fmu.instance import _open

        self.fmu = _open(Path(fmu_path), "cs")
        if self.fmu.kind != "cs2" or not self.fmu.md.coSimulation.canGetAndSetFMUstate:
            raise FmuError(
                f"{fmu_path}: the driven lap needs FMI 2.0 co-simulation with get/set FMU state; "
                f"the FMU is {self.fmu.kind}"
            )
        self.step_s = step_s
        self.start_values = dict(start_values)
        sig = [mapping.signals.get(s) for s in SIGNALS]
        missing = [s for s, m in zip(SIGNALS, sig) if m is None]
        if missing:
            raise InputFileError(
                f"[signals] {', '.join(missing)} missing; the driven lap reads them every step", mapping.path
            )
        #: the optional signals the mapping names, read after SIGNALS
        self.optional = tuple(s for s in OPTIONAL_SIGNALS if mapping.signals.get(s) is not None)
        sig += [mapping.signals[s] for s in self.optional]
        self.scale = [float(to_si(1.0, m.unit) - to_si(0.0, m.unit)) for m in sig]  # type: ignore[union-attr]
        self.offset = [float(to_si(0.0, m.unit)) for m in sig]  # type: ignore[union-attr]
        self._get = self.fmu.getter([self.fmu.vars[m.variable].valueReference for m in sig])  # type: ignore[union-attr]
        table = mapping.extra.get("inputs", {})
        ins = []
        for name in CONTROLS:
            entry = table.get(name)
            if not isinstance(entry, dict) or "variable" not in entry:
                raise InputFileError(f"[inputs] {name} missing; the driven lap sets it every step", mapping.path)
            ins.append(entry)
        self.in_scale = [float(from_si(1.0, e.get("unit", "1")) - from_si(0.0, e.get("unit", "1"))) for e in ins]
        self._set = self.fmu.setter([self.fmu.vars[e["variable"]].valueReference for e in ins])
        self.t = 0.0

    def signal_index(self, name: str) -> int | None:
        """Index of optional signal ``name`` in :meth:`read`'s list (None: the mapping does not name it)."""
        return len(SIGNALS) + self.optional.index(name) if name in self.optional else None

    def start(self, initial_speed_var: str, initial_speed: float) -> None:
        """(Re)initialise the FMU at time 0 with the start values and this initial speed."""
        fmu, f = self.fmu, self.fmu.fmu
        try:
            if not fmu.fresh:
                f.reset()
            fmu.fresh = False
            f.setupExperiment(startTime=0.0)
            fmu.set_start_values({**self.start_values, initial_speed_var: initial_speed})
            f.enterInitializationMode()
            f.exitInitializationMode()
        except Exception as exc:
            fmu.fresh = True
            raise FmuError(f"{fmu.path}: initialisation failed: {'; '.join(fmu.messages) or exc}") from None
        self.t = 0.0

    def read(self) -> list[float]:
        raw = self._get()
        return [float(raw[k]) * self.scale[k] + self.offset[k] for k in range(len(self.scale))]

    def step(self, controls) -> None:
        self._set([c * s for c, s in zip(controls, self.in_scale)])
        status = self.fmu.c_step(self.fmu.fmu.component, self.t, self.step_s, 1)
        if status > 1:
            detail = "; ".join(self.fmu.messages) or f"doStep returned status {status}"
            self.fmu.fresh = True
            raise FmuError(f"{self.fmu.path}: simulation failed at t = {self.t:g} s: {detail}")
        self.t += self.step_s

    def save(self):
        return self.fmu.fmu.getFMUstate(), self.t

    def restore(self, saved) -> None:
        self.fmu.fmu.setFMUstate(saved[0])
        self.t = saved[1]

    def free(self, saved) -> None:
        self.fmu.fmu.freeFMUstate(saved[0])

    def steer_ratio(self) -> float:
        """Road-wheel steer per steering-wheel angle: one probe step from a saved state, then restored."""
        saved = self.save()
        probe = 0.05  # [rad] steering wheel
        try:
            self.step((0.0, 0.0, probe))
            y = self.read()
        finally:
            self.restore(saved)
            self.free(saved)
        i_fl, i_fr = SIGNALS.index("steer_fl"), SIGNALS.index("steer_fr")
        ratio = 0.5 * (y[i_fl] + y[i_fr]) / probe
        if not ratio > 0:
            raise FmuError(
                f"{self.fmu.path}: steering-wheel angle {probe} rad gave road-wheel steer {ratio * probe:g} rad"
            )
        return ratio


# --------------------------------------------------------------------------- the driver
class _Driver:
    """Controller state and the control law of the module docstring (plain floats: it runs every step)."""

    def __init__(
        self,
        path,
        options: DriverOptions,
        wheelbase_m,
        steer_ratio,
        p_max_pa,
        dt,
        alpha_peak,
        steer_map,
        limiter=None,
        rear_axle_x_m=None,
    ):
        self.o, self.L, self.g_sw, self.p_max, self.dt = options, wheelbase_m, steer_ratio, p_max_pa, dt
        if steer_map is not None and steer_map.kinematic_rad_m == 0:
            # the map's kinematic part from this FMU's wheelbase and steer ratio
            steer_map = replace(steer_map, kinematic_rad_m=wheelbase_m / steer_ratio)
        self.steer_map = steer_map
        # the rear axle's position ahead of the CoG [m] (negative); None: no rear-slip feedback
        self.x_r = rear_axle_x_m
        # the steer map's rear-slip limits per speed block, computed once (read every step)
        if steer_map is not None:
            self.map_speeds = np.asarray(steer_map.speed_m_s, float)
            no_slip = rear_axle_x_m is None or steer_map.limit_body_slip_rad is None
            self.limit_rear = None if no_slip else steer_map.rear_slip_limits(rear_axle_x_m)
        # (index of the engine speed in the signals, rev limit [rad/s]) or None
        self.limiter = limiter
        self.beyond_limit = False  # the last steer beyond the steer map's limit steer (the loop holds)
        self.alpha_peak = math.inf if alpha_peak is None else float(alpha_peak)
        self.set_path(path)
        self.state: list = []
        self.reset()

    def reset(self) -> None:
        """The controller state: I_k, I_v, f_abs, time at the steer stop, path index j, last throttle, yaw term."""
        self.state[:] = [0.0, 0.0, 1.0, 0.0, 0, 0.0, 0.0]

    def set_path(self, path: DrivenPath) -> None:
        self.n = len(path.s_m)
        self.ds = path.spacing_m
        self.closed = path.closed
        self.X, self.Y = path.x_m.tolist(), path.y_m.tolist()
        self.H, self.K = path.heading_rad.tolist(), path.kappa_1pm.tolist()
        self.V, self.A = path.speed_m_s.tolist(), path.ax_m_s2.tolist()
        self.a_brake = max(1.0, float(-path.ax_m_s2.min()))

    def _at(self, table, s):
        u = s / self.ds
        i = math.floor(u)
        w = u - i
        n = self.n
        if self.closed:
            return table[i % n] * (1 - w) + table[(i + 1) % n] * w
        if i >= n - 1:
            return table[n - 1]
        return table[max(i, 0)] * (1 - w) + table[max(i, 0) + 1] * w

    def project(self, x, y):
        """Distance along the path (unwrapped), lateral offset (left +) and the path heading there."""
        j0 = self.state[4]
        n, X, Y = self.n, self.X, self.Y
        best, jb = math.inf, j0
        lo, hi = (j0 - 3, j0 + 25) if self.closed else (max(j0 - 3, 0), min(j0 + 25, n))
        for j in range(lo, hi):
            k = j % n
            d = (x - X[k]) ** 2 + (y - Y[k]) ** 2
            if d < best:
                best, jb = d, j
        self.state[4] = jb
        k = jb % n
        h = self.H[k]
        c, sn = math.cos(h), math.sin(h)
        dx, dy = x - X[k], y - Y[k]
        return jb * self.ds + dx * c + dy * sn, -dx * sn + dy * c

    def _pursuit(self, x, y, yaw, s_target):
        xt, yt = self._at(self.X, s_target), self._at(self.Y, s_target)
        c, sn = math.cos(yaw), math.sin(yaw)
        xv, yv = (xt - x) * c + (yt - y) * sn, -(xt - x) * sn + (yt - y) * c
        return 2.0 * yv / max(xv * xv + yv * yv, 1e-6)

    def rear_slip_excess(self, y, v) -> float:
        """Rear-axle slip angle beyond the steady-cornering limit's, signed as the slip angle [rad] (0 within it).

        ``atan((v_y + x_r r) / v_x)`` against :meth:`SteerMap.limit_rear_slip` at speed ``v``; 0 without a
        steer map with body slip, without the rear axle's position, or below PREDICTION_MIN_SPEED_M_S.
        """
        if self.steer_map is None or self.limit_rear is None or y[5] < PREDICTION_MIN_SPEED_M_S:
            return 0.0
        lim = float(np.interp(v, self.map_speeds, self.limit_rear))
        alpha = math.atan2(y[4] + self.x_r * y[21], max(y[3], 0.5))
        return alpha - min(max(alpha, -lim), lim)

    def _steer(self, y, s, sat, v, excess):
        """Steering-wheel angle [rad] and the commanded curvature [1/m] (lateral law of the module docstring)."""
        o, st, dt = self.o, self.state, self.dt
        x, yy, yaw, vx, vy, ax, ay = y[0], y[1], y[2], y[3], y[4], y[6], y[7]
        ld = max(o.lookahead_min_m, o.preview_time_s * v)
        k_act = (ay * vx - ax * vy) / v**3
        course = yaw + math.atan2(vy, vx)
        tp = o.prediction_time_s
        if tp > 0 and y[5] > PREDICTION_MIN_SPEED_M_S:  # the pose it reaches in tp on its present curvature
            dpsi = k_act * v * tp
            x, yy = x + v * tp * math.cos(course + 0.5 * dpsi), yy + v * tp * math.sin(course + 0.5 * dpsi)
            course += dpsi
        sp = s + v * tp if y[5] > PREDICTION_MIN_SPEED_M_S else s
        kp = self._pursuit(x, yy, course, sp + ld)
        kp0 = self._pursuit(self._at(self.X, sp), self._at(self.Y, sp), self._at(self.H, sp), sp + ld)
        k_ff = self._at(self.K, s + v * o.curvature_preview_time_s)
        k_cmd = k_ff + kp - kp0
        dk = k_cmd - k_act
        past_peak = max(abs(y[19]), abs(y[20])) > self.alpha_peak or self.beyond_limit
        if not (sat or (past_peak and dk * k_cmd > 0)):
            st[0] += o.curvature_gain_per_s * dk * dt
        # yaw damping: the yaw rate against the path's, v k(s + v T_ff), filtered (no added steer past the peak)
        st[6] += (o.yaw_rate_gain * (k_ff - y[21] / v) - st[6]) * min(1.0, dt / o.yaw_rate_filter_time_s)
        dk_r = 0.0 if sat or (past_peak and st[6] * k_cmd > 0) else st[6]
        # counter-steer while the rear axle slides beyond its steady-cornering limit
        d_rear = o.rear_slip_steer_gain * excess / self.g_sw
        if self.steer_map is None:
            swa = self.L * (k_cmd + st[0] + dk_r) / self.g_sw + d_rear
        else:
            swa = self.steer_map.steering_wheel(v, v * v * k_cmd) + self.L * (st[0] + dk_r) / self.g_sw + d_rear
            self.beyond_limit = abs(swa) > self.steer_map.limit_steering_wheel(v)
        return swa

    def control(self, y, s, sat):
        """(throttle, brake pressure [Pa], steering-wheel angle [rad]) from the signals ``y`` at distance ``s``."""
        o, st, dt = self.o, self.state, self.dt
        v = max(y[5], 0.5)
        excess = self.rear_slip_excess(y, v)
        swa = self._steer(y, s, sat, v, excess)
        at = self._at(self.A, s + v * o.speed_preview_time_s)
        vt = self._at(self.V, s + v * o.speed_feedback_preview_time_s)
        if at > FEED_FORWARD_DEADBAND_M_S2:
            uff = 1.0
        elif at < -FEED_FORWARD_DEADBAND_M_S2:
            uff = at / self.a_brake
        else:
            uff = 0.0
        ev = vt - v
        u = uff + o.speed_kp_per_m_s * ev + st[1]
        # past the steady-limit body slip the throttle holds: more drive would slide the rear further
        hold = o.throttle_hold and self.steer_map is not None and abs(y[8]) > self.steer_map.limit_body_slip(v)
        # the rear axle beyond its steady-limit slip angle: the throttle is cut in proportion
        cut = max(0.0, 1.0 - o.rear_slip_throttle_gain * abs(excess))
        # on the rev limiter the speed error is the limiter's, not a lack of throttle: no wind-up
        on_limiter = self.limiter is not None and y[self.limiter[0]] >= self.limiter[1]
        if not ((u >= 1.0 and ev > 0) or (u <= -1.0 and ev < 0) or ((hold or on_limiter or cut < 1.0) and ev > 0)):
            st[1] += o.speed_ki_per_m * ev * dt
        slip = max(-y[13], -y[14], -y[15], -y[16])
        st[2] = min(1.0, max(0.2, st[2] + ABS_GAIN * (o.lock_slip_ratio - slip) * dt))
        thr = min(max(u, 0.0), 1.0) * cut
        if hold:
            thr = min(thr, st[5])
        st[5] = thr
        return thr, min(max(-u, 0.0), 1.0) * self.p_max * st[2], swa

    def at_stop(self, y) -> bool:
        """Steering at its stop, or the front tyres beyond their peak slip angle (more steer gives no more grip)."""
        return y[11] > 0.5 or max(abs(y[19]), abs(y[20])) > self.alpha_peak

    def violation(self, e_y, beta, sat) -> str | None:
        """Why the vehicle cannot hold the target here, or None."""
        o, st = self.o, self.state
        st[3] = st[3] + self.dt if sat else 0.0
        if abs(e_y) > o.path_error_limit_m:
            return f"path error {e_y:+.2f} m (limit {o.path_error_limit_m:g} m)"
        if abs(beta) > o.body_slip_limit_rad:
            return f"body slip {beta:+.3f} rad (limit {o.body_slip_limit_rad:g} rad)"
        if st[3] > o.steer_saturated_time_s:
            return f"steer saturated (at its stop or past the front tyres' peak slip angle) for {st[3]:.2f} s"
        return None


# --------------------------------------------------------------------------- the run
_REC = ("time", "s", "speed", "ax", "an", "e", "thr", "p", "swa", "beta", "gear", "x", "y", "motor_energy")


def _to_start_frame(path: DrivenPath) -> DrivenPath:
    """The path moved so that it starts at the origin heading along +x (where the FMU starts)."""
    h0 = float(path.heading_rad[0])
    c, s = math.cos(h0), math.sin(h0)
    dx, dy = path.x_m - path.x_m[0], path.y_m - path.y_m[0]
    return DrivenPath(
        path.name,
        path.s_m,
        c * dx + s * dy,
        -s * dx + c * dy,
        path.heading_rad - h0,
        path.kappa_1pm,
        path.speed_m_s,
        path.ax_m_s2,
        path.length_m,
        path.closed,
    )


def _departure(old, new, corner, n, closed) -> int | None:
    """Index where the lowered target first departs from the old one before ``corner`` (None: everywhere)."""
    lower = new < old - 1e-9
    if lower.all():
        return None
    k = corner[0]
    steps = 0
    while steps < n and lower[(k - 1) % n if closed else max(k - 1, 0)] and (closed or k > 0):
        k -= 1
        steps += 1
    return k


def _corner_for(cs, i, n, closed) -> int | None:
    """The corner holding point ``i``, else the last one that ended before it."""
    for c, (a, b) in enumerate(cs):
        if a <= i < b or (closed and a <= i - n < b) or (closed and a <= i + n < b):
            return c
    before = [(((i - b) % n) if closed else i - b, c) for c, (a, b) in enumerate(cs) if closed or b <= i]
    return min(before)[1] if before else None


def _travel_time(path: DrivenPath) -> float:
    v = np.maximum(path.speed_m_s, 1.0)
    return float(np.sum(path.spacing_m / v))


class _Run:
    """The loop of :func:`drive_path`: steps, checkpoints, lowering and retries."""

    def __init__(self, session, driver, path, options, init_var) -> None:
        self.sess, self.drv, self.base, self.o, self.init_var = session, driver, path, options, init_var
        self.target = path
        self.cs = corners(path)
        self.factors: dict[int, float] = {}
        self.rec: dict[str, list] = {k: [] for k in _REC}
        self.ckpts: list = []
        self.next_ck = 0.0
        self.retries = 0
        self.simulated = 0.0
        # the checks start once the vehicle has settled on the line after the start (time)
        self.armed_at: float | None = None
        self.final = (0.0, 0.0)  # time and distance where the run ended
        self.end_s = options.laps * path.length_m if path.closed else path.length_m - path.spacing_m
        self.t_stop = options.stop_time_factor * _travel_time(path) * (options.laps if path.closed else 1) + 10.0

    def _restart(self) -> None:
        for ck in self.ckpts:
            self.sess.free(ck[1])
        self.ckpts, self.next_ck = [], 0.0
        self.sess.start(self.init_var, float(self.target.speed_m_s[0]))
        self.armed_at = None
        self.drv.reset()
        for v in self.rec.values():
            v.clear()

    def _lower(self, s: float, why: str) -> None:
        p, n = self.base, len(self.base.s_m)
        s_lap = s % p.length_m if p.closed else s
        i = int(s_lap / p.spacing_m)
        c = _corner_for(self.cs, i, n, p.closed)
        where = f"{p.name}: at s = {s_lap:.1f} m along the lap (t = {self.sess.t:.2f} s)"
        if c is None or not self.o.lower_target:
            raise DriverLostPath(f"{where} the driver lost the path: {why}; stopped there")
        f = round(self.factors.get(c, 1.0) - self.o.speed_step, 6)
        a, b = self.cs[c]
        if f < self.o.speed_factor_min:
            raise CannotFollowTrack(
                f"{where} the vehicle cannot follow the track at any speed tried: corner "
                f"{a * p.spacing_m % p.length_m:.0f}-{b * p.spacing_m % p.length_m:.0f} m lowered to "
                f"{self.factors.get(c, 1.0):.0%} of the target speed and still {why}; expected it to hold the "
                f"line at or above speed_factor_min = {self.o.speed_factor_min:g}"
            )
        self.factors[c] = f
        new = target_profile(p, self.factors)
        dep = _departure(self.target.speed_m_s, new.speed_m_s, (a, b), n, p.closed)
        self.target = new
        self.drv.set_path(new)
        self.retries += 1
        if dep is None:  # lowered everywhere (a circle): retry from a state a little before here
            s_dep = s - 2.0 * self.o.checkpoint_spacing_m
        else:
            s_dep = s - ((s_lap - dep * p.spacing_m) % p.length_m) if p.closed else dep * p.spacing_m
        keep = [k for k, ck in enumerate(self.ckpts) if ck[0] <= s_dep]
        if not keep:
            self._restart()
            return
        k = keep[-1]
        s_ck, saved, dstate, n_rec = self.ckpts[k]
        for ck in self.ckpts[k + 1 :]:
            self.sess.free(ck[1])
        del self.ckpts[k + 1 :]
        self.sess.restore(saved)
        if self.armed_at is not None and self.sess.t < self.armed_at:
            self.armed_at = None
        self.drv.state[:] = dstate
        for v in self.rec.values():
            del v[n_rec:]
        self.next_ck = s_ck + self.o.checkpoint_spacing_m

    def run(self) -> None:
        sess, drv, rec, o = self.sess, self.drv, self.rec, self.o
        r_t, r_s, r_v, r_ax, r_an, r_e = rec["time"], rec["s"], rec["speed"], rec["ax"], rec["an"], rec["e"]
        r_thr, r_p, r_sw, r_b, r_g, r_x, r_y = (
            rec["thr"],
            rec["p"],
            rec["swa"],
            rec["beta"],
            rec["gear"],
            rec["x"],
            rec["y"],
        )
        r_me = rec["motor_energy"]
        i_energy = sess.signal_index("motor_energy_used")
        dt = sess.step_s
        while True:
            y = sess.read()
            s, e = drv.project(y[0], y[1])
            if s >= self.next_ck:
                self.ckpts.append((s, sess.save(), list(drv.state), len(r_t)))
                self.next_ck = s + o.checkpoint_spacing_m
            if s >= self.end_s:
                self.final = (sess.t, s)
                break
            sat = drv.at_stop(y)
            why = drv.violation(e, y[8], sat)
            if self.armed_at is None and sess.t >= o.start_grace_time_s and abs(e) < 0.5 * o.path_error_limit_m:
                self.armed_at = sess.t
            if why is not None and self.armed_at is not None:
                self._lower(s, why)
                continue
            thr, pb, swa = drv.control(y, s, sat)
            v = max(y[5], 0.1)
            r_t.append(sess.t)
            r_s.append(s)
            r_v.append(y[5])
            r_ax.append((y[6] * y[3] + y[7] * y[4]) / v)
            r_an.append((y[7] * y[3] - y[6] * y[4]) / v)
            r_e.append(e)
            r_thr.append(thr)
            r_p.append(pb)
            r_sw.append(swa)
            r_b.append(y[8])
            r_g.append(y[12])
            r_x.append(y[0])
            r_y.append(y[1])
            if i_energy is not None:
                r_me.append(y[i_energy])
            sess.step((thr, pb, swa))
            self.simulated += dt
            if sess.t > self.t_stop:
                raise StageError(
                    f"{self.base.name}: the vehicle did not reach the end of the path within {self.t_stop:.1f} s "
                    f"(at s = {s:.1f} m, speed {y[5]:.2f} m/s); expected about {_travel_time(self.target):.1f} s a lap"
                )
        for ck in self.ckpts:
            sess.free(ck[1])
        self.ckpts = []

    def result(self, steer_ratio: float, wall_s: float) -> DrivenLap:
        p = self.base
        a = {k: np.asarray(v, float) for k, v in self.rec.items()}
        s_mono = np.maximum.accumulate(a["s"])
        s0 = (self.o.laps - 1) * p.length_m if p.closed else 0.0
        s1 = self.end_s if not p.closed else self.o.laps * p.length_m
        t0 = float(np.interp(s0, s_mono, a["time"])) if s0 > 0 else float(a["time"][0])
        t_end, s_end = self.final
        t1 = float(np.interp(s1, np.append(s_mono, max(s_end, s_mono[-1] + 1e-9)), np.append(a["time"], t_end)))
        sel = s_mono >= s0
        lowered = tuple(
            (float(self.cs[c][0] * p.spacing_m % p.length_m), float(self.cs[c][1] * p.spacing_m % p.length_m), f)
            for c, f in sorted(self.factors.items())
        )
        return DrivenLap(
            self.target,
            a["time"][sel] - t0,
            s_mono[sel] - s0,
            a["speed"][sel],
            a["ax"][sel],
            a["an"][sel],
            a["e"][sel],
            a["thr"][sel],
            a["p"][sel],
            a["swa"][sel],
            a["beta"][sel],
            a["gear"][sel],
            a["x"][sel],
            a["y"][sel],
            t1 - t0,
            lowered,
            self.retries,
            self.simulated,
            steer_ratio,
            {"wall_s": wall_s, "real_time_factor": self.simulated / wall_s if wall_s > 0 else float("inf")},
            a["motor_energy"][sel] if len(a["motor_energy"]) else None,
        )


def drive_path(
    fmu_path,
    mapping: ExperimentMapping,
    path: DrivenPath,
    options: DriverOptions,
    *,
    start_values: dict,
    brake_pressure_max_pa: float,
    front_slip_peak_rad: float | None = None,
    steer_map: SteerMap | None = None,
    rev_limit_rad_s: float | None = None,
) -> DrivenLap:
    """Drive the vehicle FMU along ``path`` closed loop (in this process; :func:`drive_path_isolated` bounds it).

    Parameters
    ----------
    fmu_path : path
        The vehicle-dynamics FMU (FMI 2.0 co-simulation with get/set FMU state).
    mapping : ExperimentMapping
        Its mapping: ``[signals]`` :data:`SIGNALS`, ``[inputs]`` :data:`CONTROLS` and ``initial_speed``.
    path : DrivenPath
        Line and target speed profile.
    options : DriverOptions
    start_values : dict
        FMU start values by FMU variable (driveline, rack ratio, brake bias, ...), FMU units.
    brake_pressure_max_pa : float
        Line pressure at full brake pedal [Pa].
    front_slip_peak_rad : float, optional
        Front tyres' peak slip angle [rad]: beyond it the curvature loop stops adding steer and the
        steer counts as saturated (None: only the steering stop).
    steer_map : SteerMap, optional
        The vehicle's steady-state steer vs lateral acceleration: the steer feed-forward (None:
        Ackermann, ``L k_cmd``, the curvature loop supplies the rest).
    rev_limit_rad_s : float, optional
        The engine's rev limit [rad/s]: at or above it (the mapping's ``engine_speed``) the speed
        loop's integral does not grow (None, or no ``engine_speed`` signal: no such hold).

    Raises
    ------
    DriverLostPath
        A violation with lowering off, or where there is no corner to lower (distance, path error).
    StageError
        A corner lowered below ``speed_factor_min`` (its distance along the lap), or the end of the
        path not reached within the stop time.
    FmuError
        The FMU failed.
    """
    import time as _time

    wall0 = _time.perf_counter()
    entry = mapping.extra.get("inputs", {}).get("initial_speed")
    if not isinstance(entry, dict) or "variable" not in entry:
        raise InputFileError(
            "[inputs] initial_speed missing; the driven lap starts at the target's speed", mapping.path
        )
    p0 = _to_start_frame(path)
    sess = _Session(fmu_path, mapping, start_values, float(mapping.step_size or 0.01))
    sess.start(entry["variable"], float(p0.speed_m_s[0]))
    y = sess.read()
    wheelbase = y[SIGNALS.index("wheel_x_front")] - y[SIGNALS.index("wheel_x_rear")]
    ratio = sess.steer_ratio()
    i_rpm = sess.signal_index("engine_speed")
    limiter = None if rev_limit_rad_s is None or i_rpm is None else (i_rpm, float(rev_limit_rad_s))
    drv = _Driver(
        p0,
        options,
        wheelbase,
        ratio,
        float(brake_pressure_max_pa),
        sess.step_s,
        front_slip_peak_rad,
        steer_map,
        limiter,
        y[SIGNALS.index("wheel_x_rear")],
    )
    run = _Run(sess, drv, p0, options, entry["variable"])
    run.run()
    return run.result(ratio, _time.perf_counter() - wall0)


_ERRORS = {c.__name__: c for c in (DriverLostPath, CannotFollowTrack, StageError, FmuError, InputFileError)}


def _isolated_main(conn, args, kwargs) -> None:
    try:
        conn.send(("ok", drive_path(*args, **kwargs)))
    except Exception as exc:  # noqa: BLE001 - sent back to the parent and raised there
        conn.send(("err", type(exc).__name__, str(exc)))
    finally:
        conn.close()


def _drive_outcome(*args, **kwargs) -> tuple:
    """:func:`drive_path`'s lap, or its exception's type name and text (a pool worker's call)."""
    try:
        return ("ok", drive_path(*args, **kwargs))
    except Exception as exc:  # noqa: BLE001 - raised again by the caller with its type
        return ("err", type(exc).__name__, str(exc))


def _lap_timeout_s(path: DrivenPath, options: DriverOptions) -> float:
    """The wall-time bound of one driven lap: the runner's timeout of the longest span it may simulate [s]."""
    from carparam.fmu.defaults import default_timeout_s

    laps = options.laps if path.closed else 1
    return default_timeout_s(options.stop_time_factor * _travel_time(path) * laps + 10.0)


def drive_paths(jobs: list[dict], pool) -> list[DrivenLap]:
    """Several driven laps (cars, tracks) at once, one per worker of ``pool`` (:class:`carparam.fmu.FmuPool`).

    Each job is the keyword arguments of :func:`drive_path` (``fmu_path``, ``mapping``, ``path``,
    ``options``, ``start_values``, ``brake_pressure_max_pa``, ...). Each lap is bounded by its own
    timeout (as :func:`drive_path_isolated`); the laps come back in the order of ``jobs``.

    Raises
    ------
    DriverLostPath, CannotFollowTrack, StageError, FmuError, InputFileError
        The first job that failed, with its own type (its path's name in the message).
    """
    calls = [(_drive_outcome, (), dict(job)) for job in jobs]
    names = [f"{job['fmu_path']}: the driven lap of {job['path'].name}" for job in jobs]
    outcomes = pool.run_calls(
        calls, timeout_s=[_lap_timeout_s(job["path"], job["options"]) for job in jobs], names=names
    )
    for out in outcomes:
        if out[0] != "ok":
            raise _ERRORS.get(out[1], StageError)(out[2])
    return [out[1] for out in outcomes]


def drive_path_isolated(
    fmu_path,
    mapping: ExperimentMapping,
    path: DrivenPath,
    options: DriverOptions,
    *,
    timeout_s: float | None = None,
    **kwargs,
) -> DrivenLap:
    """:func:`drive_path` in a worker process, killed and reported when it runs past ``timeout_s``.

    ``timeout_s`` defaults to :func:`carparam.fmu.default_timeout_s` of the longest simulated span
    the run may take (``stop_time_factor`` x the target's time, per lap); a crash of the FMU is
    reported the same way, and this process stays up.

    Raises
    ------
    FmuError
        The run hung (past the timeout) or its process died; or as :func:`drive_path`.
    """
    from carparam.fmu.pool import _context

    limit = float(timeout_s) if timeout_s is not None else _lap_timeout_s(path, options)
    ctx = _context()
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_isolated_main, args=(child, (fmu_path, mapping, path, options), kwargs), daemon=True)
    proc.start()
    child.close()
    try:
        if not parent.poll(limit):
            raise FmuError(
                f"{fmu_path}: the driven lap of {path.name} gave no result within the {limit:g} s timeout; "
                "worker killed"
            )
        try:
            msg = parent.recv()
        except EOFError:
            proc.join(5)
            raise FmuError(f"{fmu_path}: the driven lap of {path.name} died (exit code {proc.exitcode})") from None
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join(5)
        parent.close()
    if msg[0] == "ok":
        return msg[1]
    raise _ERRORS.get(msg[1], StageError)(msg[2])
