"""The simplified model's parameter set, read from ``parameters.json`` (+ ``aero_nn.json``) only.

:func:`read_model_parameters` opens an output folder (or its ``parameters.json``);
:func:`parse_model_parameters` does the work on the document (a dict), so tests build parameter sets
synthetically. Every key comes from :data:`carparam.model.keys.MODEL_KEYS`; every problem (missing key,
wrong unit, bad value) is collected and raised once.

The traction curve: the stage ``traction`` of ``parameters.json`` (``wheel_speed`` [rad/s],
``wheel_torque`` [N.m], the curve ``powertrain.method`` picked); where the flow wrote it only to the
workbook's ``traction`` sheet, that sheet of ``parameters.xlsx`` beside the JSON is read.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, cast

import numpy as np

from carparam.aero.network import AeroNetwork
from carparam.errors import InputFileError, StageError
from carparam.model.keys import MODEL_KEYS, ModelKey
from carparam.model.polynomial import MotionRatioPolynomial

__all__ = [
    "AxleTyre",
    "AxleSuspension",
    "ModelParameters",
    "HybridMotor",
    "parse_model_parameters",
    "read_model_parameters",
    "AERO_INPUTS",
    "DEFAULT_ROLLING_RESISTANCE",
]

#: the aero network's inputs, in this order, as the model feeds them [m, m, rad, rad, rad]
#: flat rolling-resistance coefficient (force / Fz) where the workbook has no .tir law
DEFAULT_ROLLING_RESISTANCE = 0.012

AERO_INPUTS = ("front_ride_height", "rear_ride_height", "yaw_angle", "roll_angle", "steer_angle")
_AERO_OUTPUTS = ("Cx", "Czf", "Czr")


@dataclass(frozen=True)
class AxleTyre:
    """Simple Magic Formula of one axle's tyres, with the D load sensitivity.

    ``F = D(Fz) Fz sin(C atan(B s - E (B s - atan(B s))))`` with ``D(Fz) = D0 + D1 (Fz - Fz_ref) / Fz_ref``;
    ``s`` is the longitudinal slip [-] (Fx) or the slip angle [rad] (Fy). Peak factors are kept as
    magnitudes (the ISO-W sign of the published Fy D is dropped: the model works with force sizes).

    Parameters
    ----------
    fx_B, fx_C, fx_E, fx_D0, fx_D1 : float
        Longitudinal coefficients [B: 1, others 1].
    fy_B, fy_C, fy_E, fy_D0, fy_D1 : float
        Lateral coefficients [B: 1/rad, others 1].
    reference_load_n : float
        Fz_ref of the D line (the fit's wheel load) [N].
    vertical_stiffness_n_per_m : float
        Tyre vertical rate [N/m].
    unloaded_radius_m : float
        Free tyre radius R0 [m] (NaN where unknown).
    rolling_moment : tuple of float or None
        ``(QSY1, QSY3, QSY4, LONGVL [m/s])`` of the .tir's rolling-resistance moment
        ``My = R0 Fz (QSY1 + QSY3 |Vx / LONGVL| + QSY4 (Vx / LONGVL)^4)``; None where the workbook has
        none (the model then takes ``ModelOptions.rolling_resistance``).
    drive_limit : tuple of ndarray or None
        ``(slip_caps, lateral_usages, share)``: the largest drive force over the pure peak a slip cap
        leaves while the tyre carries a share of its pure lateral peak, MF5.2 combined slip at the
        reference load (the tyre stage's ``drive_limit_*_rear``, :mod:`carparam.tyre.combined`;
        ``share`` of shape (caps, usages)); None where the workbook has none.
    fy_B1 : float
        Load sensitivity of the lateral B [1/rad]: ``B(Fz) = fy_B + fy_B1 (Fz - Fz_ref) / Fz_ref``
        with C and E held, so the slip angle at a given usage scales with ``fy_B / B(Fz)`` (0: B
        independent of load).
    fx_B1 : float
        Load sensitivity of the longitudinal B [1]: ``B(Fz) = fx_B + fx_B1 (Fz - Fz_ref) / Fz_ref``
        with C and E held, so the slip ratio at a given usage scales with ``fx_B / B(Fz)`` (0: B
        independent of load).
    """

    fx_B: float
    fx_C: float
    fx_E: float
    fx_D0: float
    fx_D1: float
    fy_B: float
    fy_C: float
    fy_E: float
    fy_D0: float
    fy_D1: float
    reference_load_n: float
    vertical_stiffness_n_per_m: float
    fy_B1: float = 0.0
    fx_B1: float = 0.0
    unloaded_radius_m: float = float("nan")
    rolling_moment: tuple[float, float, float, float] | None = None
    drive_limit: tuple | None = None

    #: smallest B(Fz) / B: the B line is not extrapolated below this (loads far above the fit's)
    B_FLOOR = 0.25

    def rolling_resistance_n(self, fz_n, v_m_s):
        """Rolling-resistance force of one wheel at the contact [N]: ``My / R_l``, the .tir's moment over
        the loaded radius ``R_l = R0 - Fz / Cz``, floored at R0 / 2 (loads far beyond any tyre's, met only
        inside the limit search); NaN without ``rolling_moment``."""
        if self.rolling_moment is None:
            return np.full(np.broadcast(fz_n, v_m_s).shape, np.nan)
        q1, q3, q4, vref = self.rolling_moment
        fz = np.maximum(np.asarray(fz_n, dtype=float), 0.0)
        vr = np.abs(np.asarray(v_m_s, dtype=float)) / vref
        r0 = self.unloaded_radius_m
        rl = np.maximum(r0 - fz / self.vertical_stiffness_n_per_m, 0.5 * r0)
        return r0 * fz * (q1 + q3 * vr + q4 * vr**4) / rl

    def lateral_b(self, fz_n):
        """Lateral stiffness factor B(Fz) [1/rad], held at ``B_FLOOR * fy_B`` or above."""
        b = self.fy_B + self.fy_B1 * (np.asarray(fz_n, dtype=float) - self.reference_load_n) / self.reference_load_n
        return np.maximum(b, self.B_FLOOR * self.fy_B)

    def longitudinal_b(self, fz_n):
        """Longitudinal stiffness factor B(Fz) [1], held at ``B_FLOOR * fx_B`` or above."""
        b = self.fx_B + self.fx_B1 * (np.asarray(fz_n, dtype=float) - self.reference_load_n) / self.reference_load_n
        return np.maximum(b, self.B_FLOOR * self.fx_B)

    def mu_x(self, fz_n):
        """Longitudinal peak friction |D| at wheel load ``fz_n`` [N] -> [-]."""
        return np.abs(self.fx_D0 + self.fx_D1 * (np.asarray(fz_n) - self.reference_load_n) / self.reference_load_n)

    def mu_y(self, fz_n):
        """Lateral peak friction |D| at wheel load ``fz_n`` [N] -> [-]."""
        return np.abs(self.fy_D0 + self.fy_D1 * (np.asarray(fz_n) - self.reference_load_n) / self.reference_load_n)

    def lateral_shape(self, alpha_rad):
        """sin(C atan(B a - E (B a - atan(B a)))): Fy / (D Fz) at slip angle ``alpha_rad`` [rad] -> [-]."""
        x = self.fy_B * np.asarray(alpha_rad, dtype=float)
        return np.sin(self.fy_C * np.arctan(x - self.fy_E * (x - np.arctan(x))))

    def peak_slip_angle(self) -> float:
        """Slip angle of the lateral peak [rad] (numerically, on a fine grid)."""
        a = np.linspace(0.0, 1.0, 20001)
        return float(a[np.argmax(self.lateral_shape(a))])

    def longitudinal_shape(self, kappa):
        """sin(C atan(B k - E (B k - atan(B k)))): Fx / (D Fz) at slip ratio ``kappa`` [-] -> [-]."""
        x = self.fx_B * np.asarray(kappa, dtype=float)
        return np.sin(self.fx_C * np.arctan(x - self.fx_E * (x - np.arctan(x))))

    def peak_slip_ratio(self) -> float:
        """Slip ratio of the longitudinal peak [-] (numerically, on a fine grid)."""
        k = np.linspace(0.0, 1.0, 20001)
        return float(k[np.argmax(self.longitudinal_shape(k))])


@dataclass(frozen=True)
class AxleSuspension:
    """Springs of one axle with their motion-ratio polynomials.

    Parameters
    ----------
    spring_rate : float
        Corner spring rate [N/m] (acting through ``corner_mr``, dz_w/ds) or, for a torsion bar,
        [N.m/rad] (acting through ``corner_mr`` = the torsion-bar MR dz_w/dtheta [m/rad]).
    heave_spring_rate : float
        Heave spring rate [N/m] (MR 2 dz_avg/ds).
    arb_rate : float
        Anti-roll bar torsional rate [N.m/rad] (MR t dtheta_car/dtheta_arb [m/rad]).
    corner_mr, heave_mr, arb_mr : MotionRatioPolynomial
        Motion ratios as published by the suspension stage.
    track_m : float
        Track of the axle [m].
    """

    spring_rate: float
    heave_spring_rate: float
    arb_rate: float
    corner_mr: MotionRatioPolynomial
    heave_mr: MotionRatioPolynomial
    arb_mr: MotionRatioPolynomial
    track_m: float

    def wheel_rates(self, z_avg_m=0.0, dz_m=0.0):
        """Corner, heave (per wheel, per metre of parallel travel) and ARB roll rates.

        Parameters
        ----------
        z_avg_m : array_like
            Mean wheel travel of the axle (bump +) [m].
        dz_m : array_like
            Left minus right wheel travel [m].

        Returns
        -------
        corner_n_per_m, heave_n_per_m, roll_n_m_per_rad : ndarray
            Corner wheel rate k/MR^2 [N/m]; heave contribution per wheel in parallel travel
            2 k_h / MR_h^2 [N/m]; roll stiffness of springs + ARB, k_w t^2/2 + k_arb (t/MR_arb)^2
            [N.m/rad].
        """
        z = np.asarray(z_avg_m, dtype=float)
        mr_c = self.corner_mr.evaluate(**{self.corner_mr.variables[0]: z})
        kw = self.spring_rate / mr_c**2
        mr_h = self.heave_mr.evaluate(**{self.heave_mr.variables[0]: z})
        kh = 2.0 * self.heave_spring_rate / mr_h**2
        arb_in = {"dz": dz_m, "z_avg": z}
        mr_a = self.arb_mr.evaluate(**{k: v for k, v in arb_in.items() if k in self.arb_mr.variables})
        t = self.track_m
        k_roll = kw * t**2 / 2.0 + self.arb_rate * (t / mr_a) ** 2
        return kw, kh, k_roll


@dataclass(frozen=True, eq=False)
class ModelParameters:
    """Everything the simplified double-track model uses, in SI.

    Parameters
    ----------
    mass_kg, yaw_inertia_kgm2 : float
        Total mass [kg] and yaw inertia [kg.m2].
    wheelbase_m, cog_x_m, cog_height_m : float
        Wheelbase, CoG behind the front axle, CoG height [m].
    track_front_m, track_rear_m : float
        Tracks [m].
    wheel_load_front_n, wheel_load_rear_n : float
        Static load per tyre [N].
    ride_height_front_m, ride_height_rear_m : float
        Static ride heights [m].
    rolling_radius_front_m, rolling_radius_rear_m, loaded_radius_front_m, loaded_radius_rear_m : float
        Effective rolling radius (wheel speed = v / R_e) and loaded radius (torque = F R_l) [m].
    tyre_front, tyre_rear : AxleTyre
    max_brake_torque_front_nm, max_brake_torque_rear_nm : float
        Brake torque per axle at ``max_brake_pressure_pa`` [N.m].
    max_brake_pressure_pa : float
        [Pa].
    traction_wheel_speed_rad_s, traction_wheel_torque_nm : ndarray
        Driven-axle wheel torque over wheel speed [rad/s], [N.m].
    shift_wheel_speed_rad_s : ndarray
        Wheel speeds of the upshifts [rad/s] (gear numbering).
    shift_time_s : float or None
        Traction cut per upshift [s]: the acceleration stage's shift_loss_time, else the engine stage's
        shift_time; None where the workbook carries neither.
    launch : LaunchPhase or None
        End of the standing start's launch measured by the acceleration experiment (the
        acceleration stage's launch_time, launch_speed, launch_distance); None where the workbook
        has none (the model's standing start is then quasi-steady from 0).
    roll_centre_height_front_m, roll_centre_height_rear_m : float
        Roll-centre heights [m] (0, ground level, where the workbook does not carry them).
    wheel_spin_inertia_front_kgm2, wheel_spin_inertia_rear_kgm2 : float
        Spin inertia per wheel [kg.m2] (0 where the workbook does not carry it).
    ride_height_x_front_m, ride_height_x_rear_m : float or None
        Where the ride heights are measured (the aero network's inputs): the reference points'
        distance behind the front axle [m]; None where the workbook does not carry them
        (``ModelOptions.ride_height_points`` then cannot be used).
    engine_inertia_kgm2 : float
        Engine-side rotating inertia [kg.m2] (0 where absent).
    overall_ratios : tuple of float
        Engine-to-wheel ratio per gear, primary x gear x final drive [-] (empty where absent).
    motor : HybridMotor or None
        A hybrid's driven-axle motor and its energy budget (the traction curve already includes its
        torque); None without one.
    drive_transfer_height_m : float or None
        The height [m] the longitudinal load transfer acts at while the car accelerates (``ax > 0``),
        from the standing start's measured driven-axle load per acceleration (``m h / L``); None
        where the workbook does not carry it (``cog_height_m`` then; braking always uses it).
    suspension_front, suspension_rear : AxleSuspension
    aero : AeroNetwork
    assumptions : tuple of str
        What the model assumed because the workbook does not say.
    source : str
        The file read.
    """

    mass_kg: float
    yaw_inertia_kgm2: float
    wheelbase_m: float
    cog_x_m: float
    cog_height_m: float
    track_front_m: float
    track_rear_m: float
    wheel_load_front_n: float
    wheel_load_rear_n: float
    ride_height_front_m: float
    ride_height_rear_m: float
    rolling_radius_front_m: float
    rolling_radius_rear_m: float
    loaded_radius_front_m: float
    loaded_radius_rear_m: float
    tyre_front: AxleTyre
    tyre_rear: AxleTyre
    max_brake_torque_front_nm: float
    max_brake_torque_rear_nm: float
    max_brake_pressure_pa: float
    traction_wheel_speed_rad_s: np.ndarray
    traction_wheel_torque_nm: np.ndarray
    shift_wheel_speed_rad_s: np.ndarray
    shift_time_s: float | None
    suspension_front: AxleSuspension
    suspension_rear: AxleSuspension
    aero: AeroNetwork
    launch: LaunchPhase | None = None
    roll_centre_height_front_m: float = 0.0
    roll_centre_height_rear_m: float = 0.0
    wheel_spin_inertia_front_kgm2: float = 0.0
    wheel_spin_inertia_rear_kgm2: float = 0.0
    ride_height_x_front_m: float | None = None
    ride_height_x_rear_m: float | None = None
    engine_inertia_kgm2: float = 0.0
    overall_ratios: tuple = ()
    motor: HybridMotor | None = None
    drive_transfer_height_m: float | None = None
    assumptions: tuple = ()
    source: str = ""
    extra: dict = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class LaunchPhase:
    """End of a standing start's launch, as the acceleration experiment measured it.

    A standing start of the model begins here instead of at standstill: the measured launch
    (clutch ramp, slip overshoot, traction-control recovery) replaces the quasi-steady model below
    ``speed_m_s``.

    Attributes
    ----------
    time_s : float
        Time from standstill to the launch end [s].
    speed_m_s : float
        Vehicle speed at the launch end [m/s].
    distance_m : float
        Distance travelled by then [m].
    shift_speed_m_s : tuple of float
        Vehicle speed at each upshift's request in the standing start [m/s] (empty where the workbook
        has none: the model then shifts where its rim speed reaches the engine stage's wheel speeds).
    slip_speed_m_s, slip : tuple of float
        The standing start's driven-wheel slip against vehicle speed from the launch end on, as its
        traction control holds it [m/s], [-] (empty where the workbook has none): the standing start's
        slip cap (``ModelOptions.drive_slip_profile``).
    lockup_speed_m_s : float or None
        Vehicle speed at which the standing start's launch clutch first locks [m/s] (None where the
        workbook has none): below it the engine is held at its lock-up speed by the slipping clutch
        (a lock-up inside the measured launch, below ``speed_m_s``, changes nothing).
    shift_profile_time_s : tuple of float
        Time since an upshift's request of the standing start's drive profiles [s] (empty where the
        workbook has none: each upshift then cuts the drive for the shift time).
    shift_drive_fraction : tuple of tuple of float
        Per upshift of ``shift_speed_m_s``, the drive the car kept over the drive before the request at
        ``shift_profile_time_s`` [-] (the acceleration stage's ``standing_start_shift_drive_fraction``).
    """

    time_s: float
    speed_m_s: float
    distance_m: float
    shift_speed_m_s: tuple = ()
    slip_speed_m_s: tuple = ()
    slip: tuple = ()
    lockup_speed_m_s: float | None = None
    shift_profile_time_s: tuple = ()
    shift_drive_fraction: tuple = ()


_LAUNCH_KEYS = ("launch_time", "launch_speed", "launch_distance")
_MOTOR_KEYS = ("motor_max_torque", "motor_max_power", "motor_energy_max", "motor_speed_min", "motor_speed_max")


@dataclass(frozen=True)
class HybridMotor:
    """A driven-axle electric motor and its deployment rule (the engine stage's ``motor_*`` keys; SI).

    The rule, as the reference vehicle's controller applies it: while the vehicle speed lies inside
    ``[speed_min_m_s, speed_max_m_s]`` and the energy used since the start line is below
    ``energy_max_j``, the motor adds ``throttle x min(T_max, P_max / w)`` at the driven wheels
    (``w`` their speed); once the budget is spent it adds nothing until the next lap.

    Attributes
    ----------
    max_torque_nm : float
        Torque at the driven wheels [N m].
    max_power_w : float
        Power limit [W].
    energy_max_j : float
        Energy budget per lap, counted at the wheels (``integral T_m w dt``) [J].
    speed_min_m_s, speed_max_m_s : float
        Deployment window of vehicle speed [m/s].
    drag_wheel_speed_rad_s, drag_wheel_torque_nm : tuple of float
        The engine's closed-throttle drag at the driven wheels over wheel speed [rad/s], [N m] (< 0),
        the engine stage's ``closed_throttle_wheel_torque``; empty where the workbook has none (a
        part-load drive then splits in proportion to the full-load torques).
    """

    max_torque_nm: float
    max_power_w: float
    energy_max_j: float
    speed_min_m_s: float
    speed_max_m_s: float
    drag_wheel_speed_rad_s: tuple = ()
    drag_wheel_torque_nm: tuple = ()

    def drag_torque_nm(self, wheel_speed_rad_s):
        """The engine's closed-throttle wheel torque at ``wheel_speed_rad_s`` [N m] (0 without the curve)."""
        w = np.asarray(wheel_speed_rad_s, dtype=float)
        if not self.drag_wheel_speed_rad_s:
            return np.zeros_like(w)
        return np.interp(w, self.drag_wheel_speed_rad_s, self.drag_wheel_torque_nm)

    def torque_nm(self, wheel_speed_rad_s, vehicle_speed_m_s):
        """Full-throttle motor torque at the driven wheels [N m] (0 outside the speed window)."""
        w = np.asarray(wheel_speed_rad_s, dtype=float)
        v = np.asarray(vehicle_speed_m_s, dtype=float)
        with np.errstate(divide="ignore"):
            t = np.minimum(self.max_torque_nm, np.where(w > 0, self.max_power_w / np.maximum(w, 1e-12), np.inf))
        return np.where((v >= self.speed_min_m_s) & (v <= self.speed_max_m_s), t, 0.0)


def _hybrid_motor(vals: dict, problems: list) -> HybridMotor | None:
    """The engine stage's motor keys (all five or none), checked."""
    group = _key_group(
        vals, "engine", _MOTOR_KEYS, problems, "expected all five motor keys (torque, power, energy budget, window)"
    )
    if group is None:
        return None
    t, p, e, lo, hi = group
    bad = [f"{k} = {x!r}" for k, x in zip(_MOTOR_KEYS, group) if not (math.isfinite(x) and x >= 0)]
    if not t > 0 or not p > 0:
        bad.append(f"motor_max_torque = {t!r} N.m, motor_max_power = {p!r} W (expected both > 0)")
    if not lo < hi:
        bad.append(f"motor_speed_min = {lo!r} m/s >= motor_speed_max = {hi!r} m/s (expected min < max)")
    if bad:
        problems.append(f"stages.engine: {'; '.join(bad)}; expected a motor with a budget >= 0 J and a window")
        return None
    drag: tuple = ((), ())
    if ("engine", "closed_throttle_wheel_torque") in vals:
        w = tuple(float(x) for x in vals.get(("engine", "wheel_speed"), ()))
        d = tuple(float(x) for x in vals[("engine", "closed_throttle_wheel_torque")])
        if len(w) != len(d) or len(w) < 2 or np.any(np.diff(w) < 0) or not np.all(np.isfinite(d)):
            problems.append(
                f"stages.engine: closed_throttle_wheel_torque has {len(d)} values over {len(w)} wheel speeds; "
                "expected one finite torque per non-decreasing wheel speed"
            )
            return None
        drag = (w, d)
    return HybridMotor(t, p, e, lo, hi, *drag)


def _key_group(vals: dict, stage: str, keys, problems: list, what: str) -> tuple[float, ...] | None:
    """The values of optional keys a stage publishes together: all of them, or None where the workbook
    has none; a partial set is a problem naming what is there and what is missing (``what``: the rest
    of the message, e.g. "expected all three launch keys of the standing-start run (or none)")."""
    have = [(stage, k) in vals for k in keys]
    if all(have):
        return tuple(float(vals[(stage, k)]) for k in keys)
    if any(have):
        problems.append(
            f"stages.{stage} has {', '.join(k for k, h in zip(keys, have) if h)} but not "
            f"{', '.join(k for k, h in zip(keys, have) if not h)}; {what}"
        )
    return None


def _launch_phase(vals: dict, first_shift_m_s: float | None, problems: list) -> LaunchPhase | None:
    """The acceleration stage's launch end (all three keys or none), checked."""
    group = _key_group(
        vals,
        "acceleration",
        _LAUNCH_KEYS,
        problems,
        "expected all three launch keys of the standing-start run (or none)",
    )
    if group is None:
        return None
    t, v, s = group
    ok = True
    for key, x, unit in (("launch_time", t, "s"), ("launch_distance", s, "m")):
        if not x >= 0:
            problems.append(f"stages.acceleration.{key} = {x!r} {unit}; expected >= 0")
            ok = False
    if not v >= 0:
        problems.append(f"stages.acceleration.launch_speed = {v!r} m/s; expected >= 0")
        ok = False
    elif first_shift_m_s is not None and not v < first_shift_m_s:
        problems.append(
            f"stages.acceleration.launch_speed = {v!r} m/s; expected below the first upshift's speed "
            f"{first_shift_m_s:.4g} m/s (engine.shift_wheel_speed[0] x rolling_radius_rear): the launch is "
            "in first gear"
        )
        ok = False
    if not ok:
        return None
    speeds: tuple = ()
    if ("acceleration", "standing_start_shift_speed") in vals:
        speeds = tuple(float(x) for x in vals[("acceleration", "standing_start_shift_speed")])
        if np.any(np.diff(speeds) <= 0) or any(not x > 0 for x in speeds):
            problems.append(
                f"stages.acceleration.standing_start_shift_speed = {list(speeds)} m/s; expected increasing speeds > 0 "
                "(the vehicle speed at each upshift of the standing start)"
            )
            return None
    slip_v: tuple = ()
    slip: tuple = ()
    keys = ("standing_start_slip_speed", "standing_start_slip")
    if all(("acceleration", k) in vals for k in keys):
        slip_v, slip = (tuple(float(x) for x in vals[("acceleration", k)]) for k in keys)
        if len(slip_v) != len(slip) or not slip_v or np.any(np.diff(slip_v) <= 0) or any(not 0 < k < 1 for k in slip):
            problems.append(
                f"stages.acceleration.standing_start_slip_speed ({len(slip_v)} values), standing_start_slip "
                f"({len(slip)} values, {min(slip, default=0):g}..{max(slip, default=0):g}); expected equal lengths, "
                "increasing speeds and slips 0 < kappa < 1"
            )
            return None
    elif any(("acceleration", k) in vals for k in keys):
        problems.append("stages.acceleration has one of standing_start_slip_speed, standing_start_slip; expected both")
        return None
    lockup = None
    if ("acceleration", "standing_start_lockup_speed") in vals:
        lockup = float(vals[("acceleration", "standing_start_lockup_speed")])
        if not lockup > 0:
            problems.append(
                f"stages.acceleration.standing_start_lockup_speed = {lockup!r} m/s; expected > 0 (the vehicle "
                "speed at the launch clutch's first lock-up)"
            )
            return None
    profiles = _shift_profiles(vals, len(speeds), problems)
    if profiles is None:
        return None
    return LaunchPhase(t, v, s, speeds, slip_v, slip, lockup, *profiles)


_PROFILE_KEYS = ("standing_start_shift_profile_time", "standing_start_shift_drive_fraction")


def _shift_profiles(vals: dict, n_shifts: int, problems: list) -> tuple[tuple, tuple] | None:
    """The standing start's upshift drive profiles (both keys or neither; ``((), ())`` where none), checked
    against the ``n_shifts`` upshift speeds; None (and a problem) where they do not fit."""
    have = [("acceleration", k) in vals for k in _PROFILE_KEYS]
    if not any(have):
        return (), ()
    if not all(have):
        problems.append(f"stages.acceleration has one of {', '.join(_PROFILE_KEYS)}; expected both")
        return None
    tau, frac = (tuple(float(x) for x in vals[("acceleration", k)]) for k in _PROFILE_KEYS)
    if (
        not tau
        or tau[0] != 0.0
        or np.any(np.diff(tau) <= 0)
        or not frac
        or len(frac) % len(tau)
        or len(frac) > n_shifts * len(tau)
        or not np.all(np.isfinite(frac))
    ):
        problems.append(
            f"stages.acceleration.standing_start_shift_profile_time ({len(tau)} values from "
            f"{tau[0] if tau else float('nan'):g} s), standing_start_shift_drive_fraction ({len(frac)} values); "
            f"expected increasing times from 0 and one block of as many finite fractions per profiled upshift, "
            f"the first upshifts of standing_start_shift_speed ({n_shifts} upshifts: at most {n_shifts * len(tau)} "
            "values)"
        )
        return None
    n = len(tau)
    return tau, tuple(frac[i * n : (i + 1) * n] for i in range(len(frac) // n))


def _lookup(stages: dict, row: ModelKey):
    params = stages.get(row.stage, {})
    for name in (row.key,) + row.aliases:
        if name in params:
            return name, params[name]
    return None, None


def _raise_if_problems(where: str, problems: list[str]) -> None:
    """One :class:`StageError` listing every problem found so far (none: nothing)."""
    if problems:
        raise StageError(
            f"{where}: the simplified model cannot be filled: "
            + (
                "; ".join(problems)
                if len(problems) < 3
                else f"{len(problems)} problems:\n  - " + "\n  - ".join(problems)
            )
        )


def _entry_problem(row: ModelKey, name: str, entry) -> str | None:
    """Why a workbook entry cannot fill the model key ``row`` (its shape, unit or value), or None."""
    if not isinstance(entry, dict) or "value" not in entry:
        return f"stages.{row.stage}.{name} = {entry!r}; expected {{'value': .., 'unit': ..}}"
    unit = entry.get("unit", "")
    if unit not in row.units:
        return f"stages.{row.stage}.{name} has unit {unit!r}; expected " + " or ".join(repr(u) for u in row.units)
    value = entry["value"]
    if row.kind == "number":
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            return f"stages.{row.stage}.{name} = {value!r} {unit}; expected a finite number"
    elif row.kind in ("curve", "polynomial"):
        if (
            not isinstance(value, list)
            or not value
            or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in value)
        ):
            return f"stages.{row.stage}.{name} = {str(value)[:60]}; expected a list of finite numbers"
    return None


@dataclass
class _Workbook:
    """The model keys found in a document, and what filling the model from them found.

    ``vals``: (stage, key) -> value; ``entries``: (stage, key) -> (name used, entry, unit);
    ``problems`` and ``assumptions``: sentences, in the order they were found.
    """

    vals: dict = field(default_factory=dict)
    entries: dict = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    assumptions: list[str] = field(default_factory=list)

    @classmethod
    def collect(cls, stages: dict) -> _Workbook:
        """Every key of :data:`MODEL_KEYS` the stages hold; a missing required or malformed one is a problem."""
        wb = cls()
        for row in MODEL_KEYS:
            name, entry = _lookup(stages, row)
            if entry is None:
                if row.required:
                    wb.problems.append(f"stages.{row.stage}.{row.key} missing (produced by {row.experiment})")
                continue
            problem = _entry_problem(row, name, entry)
            if problem is not None:
                wb.problems.append(problem)
                continue
            wb.vals[(row.stage, row.key)] = entry["value"]
            wb.entries[(row.stage, row.key)] = (name, entry, entry.get("unit", ""))
        return wb

    def has(self, stage: str, key: str) -> bool:
        return (stage, key) in self.vals

    def v(self, stage: str, key: str) -> float:
        return float(self.vals[(stage, key)])

    def optional(self, stage: str, key: str) -> float | None:
        return self.v(stage, key) if self.has(stage, key) else None

    def positive(self, stage: str, key: str) -> float:
        x = self.v(stage, key)
        if not x > 0:
            self.problems.append(f"stages.{stage}.{self.entries[(stage, key)][0]} = {x!r}; expected > 0")
        return x


_STATIC_POSITIVE = (
    "total_mass",
    "yaw_inertia",
    "wheelbase",
    "cog_height",
    "track_front",
    "track_rear",
    "wheel_load_front",
    "wheel_load_rear",
    "ride_height_front",
    "ride_height_rear",
    "rolling_radius_front",
    "rolling_radius_rear",
    "loaded_radius_front",
    "loaded_radius_rear",
)


def _static_geometry(wb: _Workbook) -> tuple[float, float]:
    """The static stage's positive values checked; ``(wheelbase, cog_x)`` [m], cog_x within the wheelbase."""
    for key in _STATIC_POSITIVE:
        wb.positive("static", key)
    L, a = wb.v("static", "wheelbase"), wb.v("static", "cog_x")
    if not 0.0 < a < L:
        wb.problems.append(f"stages.static.cog_x = {a!r} m; expected between 0 and the wheelbase {L!r} m")
    return L, a


def _tyre_vertical_stiffness(wb: _Workbook, axle: str, fz_ref: float) -> float:
    """The tyre's vertical stiffness [N/m]: the workbook's, else wheel load over the static deflection."""
    if wb.has("tyre", f"vertical_stiffness_{axle}"):
        return wb.positive("tyre", f"vertical_stiffness_{axle}")
    r0, rl = wb.v("tyre", f"unloaded_radius_{axle}"), wb.v("tyre", f"loaded_radius_{axle}")
    if not r0 > rl:
        wb.problems.append(
            f"stages.tyre unloaded radius {r0!r} m <= loaded radius {rl!r} m ({axle}); expected a deflected tyre"
        )
        return float("nan")
    kt = fz_ref / (r0 - rl)
    wb.assumptions.append(
        f"{axle} tyre vertical stiffness {kt:.0f} N/m = wheel load / (unloaded - loaded "
        "radius): the workbook has no vertical_stiffness_" + axle
    )
    return kt


def _tyre_rolling_moment(wb: _Workbook, axle: str) -> tuple[float, float, float, float] | None:
    """The .tir rolling-resistance law of the axle's tyre (QSY1, QSY3, QSY4, LONGVL), or None."""
    roll_keys = [f"rolling_resistance_{q}_{axle}" for q in ("qsy1", "qsy3", "qsy4")]
    roll_keys.append(f"longitudinal_reference_speed_{axle}")
    rolling = _key_group(
        wb.vals,
        "tyre",
        roll_keys,
        wb.problems,
        "expected all four (the tyre stage publishes them together from the .tir) or none",
    )
    if rolling is None:
        return None
    qsy1, qsy3, qsy4, longvl = rolling
    if not (qsy1 >= 0 and longvl > 0):
        wb.problems.append(
            f"stages.tyre rolling resistance {axle}: QSY1 = {qsy1!r}, LONGVL = {longvl!r} m/s; "
            "expected QSY1 >= 0 and LONGVL > 0"
        )
    return qsy1, qsy3, qsy4, longvl


_DRIVE_LIMIT_KEYS = ("drive_limit_slip_cap_rear", "drive_limit_lateral_usage_rear", "drive_limit_share_rear")


def _drive_limit(wb: _Workbook, axle: str) -> tuple | None:
    """The driven (rear) axle's MF5.2 drive-limit table ``(slip_caps, usages, share)``, checked; None where absent."""
    if axle != "rear":
        return None
    have = [wb.has("tyre", k) for k in _DRIVE_LIMIT_KEYS]
    if not any(have):
        wb.assumptions.append(
            "driven tyres under a slip cap and side force: the friction ellipse times the pure curve's share at "
            "the cap (the workbook has no drive_limit_share_rear)"
        )
        return None
    if not all(have):
        wb.problems.append(
            f"stages.tyre has {', '.join(k for k, h in zip(_DRIVE_LIMIT_KEYS, have) if h)} but not "
            f"{', '.join(k for k, h in zip(_DRIVE_LIMIT_KEYS, have) if not h)}; expected all three (or none)"
        )
        return None
    caps, usages, share = (np.asarray(wb.vals[("tyre", k)], dtype=float) for k in _DRIVE_LIMIT_KEYS)
    if (
        caps.size < 2
        or usages.size < 2
        or np.any(np.diff(caps) <= 0)
        or np.any(np.diff(usages) <= 0)
        or share.size != caps.size * usages.size
        or np.any((share < 0) | (share > 1.0 + 1e-9))
    ):
        wb.problems.append(
            f"stages.tyre drive limit: {caps.size} slip caps, {usages.size} usages, {share.size} shares "
            f"(range {share.min():.3g}..{share.max():.3g}); expected increasing caps and usages and "
            "caps x usages shares in 0..1"
        )
        return None
    return caps, usages, share.reshape(caps.size, usages.size)


def _axle_tyre(wb: _Workbook, axle: str) -> AxleTyre:
    """The axle's simple Magic Formula tyre, checked (B, C > 0, D0 non-zero), D1 signed as D0."""
    c = {f"{ch}_{k}": wb.v("tyre", f"{ch}_{k}_{axle}") for ch in ("fx", "fy") for k in ("B", "C", "E", "D0", "D1")}
    fz_ref = wb.positive("tyre", f"wheel_load_{axle}")
    kt = _tyre_vertical_stiffness(wb, axle, fz_ref)
    for ch in ("fx", "fy"):
        for k in ("B", "C"):
            if not c[f"{ch}_{k}"] > 0:
                wb.problems.append(f"stages.tyre.{ch}_{k}_{axle} = {c[f'{ch}_{k}']!r}; expected > 0")
        if c[f"{ch}_D0"] == 0:
            wb.problems.append(f"stages.tyre.{ch}_D0_{axle} = 0; expected a non-zero peak factor")
    b1 = wb.optional("tyre", f"fy_B1_{axle}")
    if b1 is None:
        wb.assumptions.append(
            f"{axle} lateral B independent of load (the workbook has no fy_B1_{axle}): the slip angle "
            "at the peak stays the static load's"
        )
    bx1 = wb.optional("tyre", f"fx_B1_{axle}")
    if bx1 is None:
        wb.assumptions.append(
            f"{axle} longitudinal B independent of load (the workbook has no fx_B1_{axle}): the slip ratio "
            "at a given force stays the static load's"
        )
    rolling = _tyre_rolling_moment(wb, axle)
    coefficients = {k: (abs(x) if k.endswith("D0") else x) for k, x in c.items()}
    for ch in ("fx", "fy"):  # D1 keeps its meaning relative to |D0|: the published D0/D1 share the ISO-W sign
        coefficients[f"{ch}_D1"] = c[f"{ch}_D1"] if c[f"{ch}_D0"] > 0 else -c[f"{ch}_D1"]
    return AxleTyre(
        **coefficients,
        reference_load_n=fz_ref,
        vertical_stiffness_n_per_m=kt,
        fy_B1=0.0 if b1 is None else b1,
        fx_B1=0.0 if bx1 is None else bx1,
        unloaded_radius_m=wb.v("tyre", f"unloaded_radius_{axle}"),
        rolling_moment=rolling,
        drive_limit=_drive_limit(wb, axle),
    )


def _polynomial(wb: _Workbook, key: str) -> MotionRatioPolynomial | None:
    """The suspension stage's motion-ratio polynomial ``key`` (a bad one is a problem: None)."""
    name, entry, _ = wb.entries[("suspension", key)]
    try:
        return MotionRatioPolynomial.from_parameter(f"stages.suspension.{name}", entry)
    except StageError as exc:
        wb.problems.append(str(exc))
        return None


def _axle_suspension(wb: _Workbook, axle: str) -> AxleSuspension | None:
    """The axle's spring, heave and ARB rates with their motion ratios (None: a bad polynomial, a problem)."""
    unit = wb.entries[("suspension", f"spring_rate_{axle}")][2]
    if unit == "N/m" and wb.has("suspension", f"spring_motion_ratio_{axle}"):
        # the workbook pairs the spring rate with the XML's nominal MR: use it as it says
        mr = wb.positive("suspension", f"spring_motion_ratio_{axle}")
        corner: MotionRatioPolynomial | None = MotionRatioPolynomial(
            f"stages.suspension.spring_motion_ratio_{axle}", (mr,), ("1",), ("z",), {}, "1"
        )
    else:
        corner = _polynomial(wb, f"torsion_bar_{axle}" if unit == "N.m/rad" else f"corner_damper_{axle}")
        if unit == "N/m":
            wb.assumptions.append(
                f"{axle} corner spring through the corner-damper MR polynomial (the workbook "
                f"has no spring_motion_ratio_{axle})"
            )
    spring, heave_spring, arb_rate = (
        wb.positive("suspension", f"{e}_rate_{axle}") for e in ("spring", "heave_spring", "arb")
    )
    heave, arb = _polynomial(wb, f"heave_spring_{axle}"), _polynomial(wb, f"arb_{axle}")
    if corner is None or heave is None or arb is None:
        return None
    return AxleSuspension(spring, heave_spring, arb_rate, corner, heave, arb, wb.v("static", f"track_{axle}"))


def _traction(wb: _Workbook) -> tuple[np.ndarray, np.ndarray]:
    """The traction curve ``(wheel speed [rad/s], wheel torque [N m])``, checked."""
    w = np.asarray(wb.vals[("traction", "wheel_speed")], float)
    t = np.asarray(wb.vals[("traction", "wheel_torque")], float)
    if len(w) != len(t) or len(w) < 2 or np.any(np.diff(w) <= 0):
        wb.problems.append(
            f"traction curve: {len(w)} wheel speeds, {len(t)} torques; expected equal lengths >= 2 "
            "with strictly increasing wheel speed"
        )
    if np.any(t < 0):
        wb.problems.append("traction curve: negative wheel torque; expected >= 0")
    return w, t


def _shift_time(wb: _Workbook) -> float | None:
    """The drive cut per upshift [s]: the acceleration experiment's equivalent loss where the workbook
    has it (the interruption as the run measured it), else the XML's shift time as a full cut."""
    if wb.has("acceleration", "shift_loss_time"):
        shift = wb.v("acceleration", "shift_loss_time")
        if shift < 0:
            wb.problems.append(
                f"stages.acceleration.shift_loss_time = {shift!r} s; expected >= 0 (the model cuts the drive "
                "for this time at each upshift)"
            )
        return shift
    shift_time = wb.optional("engine", "shift_time")
    if shift_time is not None and shift_time < 0:
        wb.problems.append(f"stages.engine.shift_time = {shift_time!r} s; expected >= 0")
    if shift_time is None:
        wb.assumptions.append("no shift time in the workbook: upshifts without traction interruption")
    else:
        wb.assumptions.append(
            "no acceleration-experiment shift loss in the workbook: each upshift cuts the drive for the "
            "XML's whole shift time"
        )
    return shift_time


def _roll_centres(wb: _Workbook) -> tuple[float, float]:
    """The roll-centre heights front, rear [m]: the workbook's, else at ground level (said)."""
    front = wb.optional("suspension", "roll_centre_height_front")
    rear = wb.optional("suspension", "roll_centre_height_rear")
    if front is not None and rear is not None:
        return front, rear
    wb.assumptions.append(
        "roll centres at ground level (the workbook has no roll-centre heights): all lateral "
        "load transfer is elastic, split by the axles' roll stiffness (springs + ARB through "
        "their MRs, tyres in series)"
    )
    return 0.0, 0.0


def _drive_transfer_height(wb: _Workbook, wheelbase_m: float) -> float | None:
    """The load-transfer height in drive [m]: the acceleration stage's ``standing_start_load_transfer``
    (``m h / L`` [kg]) x L / m, else None (the CoG height, said)."""
    k = wb.optional("acceleration", "standing_start_load_transfer")
    if k is None:
        wb.assumptions.append(
            "no measured load transfer of the standing start in the workbook: the pitch transfer in drive "
            "acts at the CoG height"
        )
        return None
    h = k * wheelbase_m / wb.v("static", "total_mass")
    if not 0.0 < h < wheelbase_m:
        wb.problems.append(
            f"stages.acceleration.standing_start_load_transfer = {k!r} kg (a transfer height of {h:.4g} m); "
            f"expected a height between 0 and the wheelbase {wheelbase_m:.4g} m"
        )
        return None
    return h


def _wheel_spin_inertias(wb: _Workbook) -> tuple[float, float]:
    """The wheels' spin inertias front, rear [kg m2]: the workbook's, else none (said)."""
    front = wb.optional("static", "wheel_spin_inertia_front")
    rear = wb.optional("static", "wheel_spin_inertia_rear")
    if front is None or rear is None:
        wb.assumptions.append("no wheel spin inertia in the workbook: wheels without rotating inertia")
    return front or 0.0, rear or 0.0


def _ride_height_points(wb: _Workbook, wheelbase_m: float, where: str) -> tuple[float | None, float | None]:
    """The ride heights' reference points front, rear [m rearward of the front axle], or None, None (said).

    Raises
    ------
    StageError
        A point more than one wheelbase from the axles.
    """
    points = (wb.optional("static", "ride_height_x_front"), wb.optional("static", "ride_height_x_rear"))
    for axle, x in zip(("front", "rear"), points):
        if x is not None and not -wheelbase_m <= x <= 2.0 * wheelbase_m:
            raise StageError(
                f"{where}: stages.static.ride_height_x_{axle} = {x!r} m; expected a reference point within "
                f"one wheelbase ({wheelbase_m!r} m) of the axles, measured rearward from the front axle"
            )
    if None in points:
        wb.assumptions.append(
            "no ride-height reference points in the workbook: each ride height moves with the axle below it "
            "(ModelOptions.ride_height_points unavailable)"
        )
        return None, None
    return points


def _drivetrain(wb: _Workbook, where: str) -> tuple[tuple[float, ...], float]:
    """The overall ratio of each gear (gearbox x final drive x primary) and the engine inertia [kg m2].

    Raises
    ------
    StageError
        Not one more gear than upshifts.
    """
    if not all(wb.has("engine", k) for k in ("engine_inertia", "gear_ratios", "final_drive", "primary_ratio")):
        wb.assumptions.append("no engine inertia and gear ratios in the workbook: engine without rotating inertia")
        return (), 0.0
    ratios = tuple(
        float(g) * wb.v("engine", "final_drive") * wb.v("engine", "primary_ratio")
        for g in wb.vals[("engine", "gear_ratios")]
    )
    upshifts = len(wb.vals[("engine", "shift_wheel_speed")])
    if len(ratios) != upshifts + 1:
        raise StageError(
            f"{where}: {len(ratios)} gear ratios for {upshifts} upshifts; expected one more gear than upshifts"
        )
    return ratios, wb.v("engine", "engine_inertia")


class _Parts(NamedTuple):
    """The checked parts of the model that every workbook has (wheelbase, CoG x [m], tyres, suspension,
    traction curve [rad/s], [N m], shift time [s], launch, motor, load-transfer height in drive [m])."""

    wheelbase_m: float
    cog_x_m: float
    tyres: tuple[AxleTyre, AxleTyre]
    suspension: tuple[AxleSuspension | None, AxleSuspension | None]
    traction: tuple[np.ndarray, np.ndarray]
    shift_time_s: float | None
    launch: LaunchPhase | None
    motor: HybridMotor | None
    drive_transfer_height_m: float | None


def _required_parts(wb: _Workbook, network: AeroNetwork | None) -> _Parts:
    """Static geometry, tyres, suspension, traction, shift, brakes, launch and network, their problems collected."""
    L, a = _static_geometry(wb)
    tf, tr = _axle_tyre(wb, "front"), _axle_tyre(wb, "rear")
    if tf.rolling_moment is None or tr.rolling_moment is None:
        wb.assumptions.append(
            "rolling resistance a flat ModelOptions.rolling_resistance x Fz (default "
            f"{DEFAULT_ROLLING_RESISTANCE}): the workbook has no .tir rolling-resistance coefficients "
            "(tyre stage rolling_resistance_qsy1/3/4_<axle>, longitudinal_reference_speed_<axle>)"
        )
    suspension = (_axle_suspension(wb, "front"), _axle_suspension(wb, "rear"))
    traction = _traction(wb)
    shift = _shift_time(wb)
    for k in ("max_brake_torque_front", "max_brake_torque_rear", "max_brake_pressure"):
        wb.positive("braking", k)
    shifts = wb.vals[("engine", "shift_wheel_speed")]
    first_shift_m_s = float(shifts[0]) * wb.v("static", "rolling_radius_rear") if shifts else None
    launch = _launch_phase(wb.vals, first_shift_m_s, wb.problems)
    motor = _hybrid_motor(wb.vals, wb.problems)
    if network is None:
        wb.problems.append(
            "aero network (aero_nn.json) not given; expected the aero stage's network "
            "(produced by [experiments.aero_map])"
        )
    else:
        _check_network(network, wb.v("static", "ride_height_front"), wb.v("static", "ride_height_rear"), wb.problems)
    return _Parts(L, a, (tf, tr), suspension, traction, shift, launch, motor, _drive_transfer_height(wb, L))


def _assemble(wb: _Workbook, parts: _Parts, network: AeroNetwork, where: str) -> ModelParameters:
    """The model's parameters: the checked parts and the optional values (each absent one an assumption)."""
    rc = _roll_centres(wb)
    if parts.launch is None:
        wb.assumptions.append(
            "no launch in the workbook (acceleration stage without standing_start): a standing start is "
            "quasi-steady from standstill (no clutch ramp, slip overshoot or traction-control recovery)"
        )
    wb.assumptions += [
        "no anti-dive / anti-squat geometry (not in the workbook): pitch follows the springs",
        "driven axle: rear (the traction curve is the driven-axle wheel torque)",
        "open differential and one pressure per axle: equal drive / brake force on both wheels of an axle",
    ]
    wheel_i = _wheel_spin_inertias(wb)
    rh_x = _ride_height_points(wb, parts.wheelbase_m, where)
    ratios, engine_i = _drivetrain(wb, where)
    return ModelParameters(
        mass_kg=wb.v("static", "total_mass"),
        yaw_inertia_kgm2=wb.v("static", "yaw_inertia"),
        wheelbase_m=parts.wheelbase_m,
        cog_x_m=parts.cog_x_m,
        cog_height_m=wb.v("static", "cog_height"),
        track_front_m=wb.v("static", "track_front"),
        track_rear_m=wb.v("static", "track_rear"),
        wheel_load_front_n=wb.v("static", "wheel_load_front"),
        wheel_load_rear_n=wb.v("static", "wheel_load_rear"),
        ride_height_front_m=wb.v("static", "ride_height_front"),
        ride_height_rear_m=wb.v("static", "ride_height_rear"),
        rolling_radius_front_m=wb.v("static", "rolling_radius_front"),
        rolling_radius_rear_m=wb.v("static", "rolling_radius_rear"),
        loaded_radius_front_m=wb.v("static", "loaded_radius_front"),
        loaded_radius_rear_m=wb.v("static", "loaded_radius_rear"),
        tyre_front=parts.tyres[0],
        tyre_rear=parts.tyres[1],
        max_brake_torque_front_nm=wb.v("braking", "max_brake_torque_front"),
        max_brake_torque_rear_nm=wb.v("braking", "max_brake_torque_rear"),
        max_brake_pressure_pa=wb.v("braking", "max_brake_pressure"),
        traction_wheel_speed_rad_s=parts.traction[0],
        traction_wheel_torque_nm=parts.traction[1],
        shift_wheel_speed_rad_s=np.asarray(wb.vals[("engine", "shift_wheel_speed")], float),
        shift_time_s=parts.shift_time_s,
        suspension_front=cast(AxleSuspension, parts.suspension[0]),  # no None left: refused above
        suspension_rear=cast(AxleSuspension, parts.suspension[1]),
        aero=network,
        launch=parts.launch,
        roll_centre_height_front_m=rc[0],
        roll_centre_height_rear_m=rc[1],
        wheel_spin_inertia_front_kgm2=wheel_i[0],
        wheel_spin_inertia_rear_kgm2=wheel_i[1],
        ride_height_x_front_m=rh_x[0],
        ride_height_x_rear_m=rh_x[1],
        engine_inertia_kgm2=engine_i,
        overall_ratios=ratios,
        motor=parts.motor,
        drive_transfer_height_m=parts.drive_transfer_height_m,
        assumptions=tuple(wb.assumptions),
        source=where,
    )


def parse_model_parameters(
    doc: dict, *, network: AeroNetwork | None = None, traction: dict | None = None, where: str = "parameters.json"
) -> ModelParameters:
    """Build :class:`ModelParameters` from a ``parameters.json`` document.

    Parameters
    ----------
    doc : dict
        ``{"stages": {stage: {key: {"value", "unit", ...}}}, ...}``.
    network : AeroNetwork, optional
        The aero network (``aero_nn.json``); required.
    traction : dict, optional
        ``{"wheel_speed": {"value", "unit"}, "wheel_torque": {...}}`` where ``doc`` has no
        ``traction`` stage (read from the workbook's sheet by :func:`read_model_parameters`).
    where : str
        Name of the document for messages.

    Raises
    ------
    StageError
        Missing parameters (each with its stage, key and the experiment that produces it), wrong
        units, non-finite or non-positive values, an aero network whose inputs or ride-height range
        do not match the workbook.
    """
    stages = dict(doc.get("stages", {}))
    if "traction" not in stages and traction is not None:
        stages["traction"] = traction
    wb = _Workbook.collect(stages)
    _raise_if_problems(where, wb.problems)  # the checks below read every required key
    parts = _required_parts(wb, network)
    _raise_if_problems(where, wb.problems)
    # a missing network or a bad polynomial (no suspension) is one of the problems raised above
    assert network is not None and None not in parts.suspension
    return _assemble(wb, parts, network, where)


def _check_network(net: AeroNetwork, rh_front: float, rh_rear: float, problems: list) -> None:
    where = net.path or "aero_nn.json"
    if tuple(net.input_names) != AERO_INPUTS:
        problems.append(f"{where}: inputs {list(net.input_names)}; expected {list(AERO_INPUTS)}")
        return
    if tuple(net.input_units) != ("m", "m", "rad", "rad", "rad"):
        problems.append(f"{where}: input units {list(net.input_units)}; expected ['m', 'm', 'rad', 'rad', 'rad']")
    missing = [o for o in _AERO_OUTPUTS if o not in net.output_names]
    if missing:
        problems.append(f"{where}: outputs {list(net.output_names)} lack {missing}")
    if net.input_min is None or net.input_max is None:
        problems.append(f"{where}: no training domain (input min/max); expected one to check the ride heights")
        return
    for i, (label, rh) in enumerate((("front", rh_front), ("rear", rh_rear))):
        lo, hi = net.input_min[i], net.input_max[i]
        if not lo <= rh <= hi:
            problems.append(
                f"{where}: {label}_ride_height range [{lo * 1e3:.1f}, {hi * 1e3:.1f}] mm does not contain "
                f"the workbook's static ride_height_{label} = {rh * 1e3:.1f} mm; expected a network "
                "trained around the car's ride heights"
            )


def _traction_from_workbook(xlsx: Path) -> dict | None:
    if not xlsx.is_file():
        return None
    from openpyxl import load_workbook

    wb = load_workbook(xlsx, read_only=True)
    if "traction" not in wb.sheetnames:
        return None
    rows = list(wb["traction"].iter_rows(values_only=True))
    head = list(rows[0])
    try:
        iw, it = head.index("wheel_speed [rad/s]"), head.index("wheel_torque [N.m]")
    except ValueError:
        raise InputFileError(
            f"traction sheet columns {head}; expected 'wheel_speed [rad/s]' and 'wheel_torque [N.m]'", xlsx
        ) from None
    w = [r[iw] for r in rows[1:] if r[iw] is not None]
    t = [r[it] for r in rows[1:] if r[it] is not None]
    return {
        "wheel_speed": {"value": [float(x) for x in w], "unit": "rad/s"},
        "wheel_torque": {"value": [float(x) for x in t], "unit": "N.m"},
    }


def read_model_parameters(path: str | os.PathLike) -> ModelParameters:
    """Read the model's parameters from an output folder (or its ``parameters.json``).

    Parameters
    ----------
    path : path
        ``out/<car>`` or ``out/<car>/parameters.json``. The aero network is the file the aero stage's
        ``network`` names (relative to the folder), else ``aero_nn.json`` beside the JSON.

    Raises
    ------
    InputFileError
        The JSON is missing or malformed.
    StageError
        See :func:`parse_model_parameters`.
    """
    p = Path(path)
    js = p / "parameters.json" if p.is_dir() else p
    if not js.is_file():
        raise InputFileError("parameters.json not found; expected the output folder of a full-car run", js)
    try:
        doc = json.loads(js.read_text())
    except json.JSONDecodeError as exc:
        raise InputFileError(f"not JSON: {exc}", js, exc.lineno) from None
    folder = js.parent
    net_entry = doc.get("stages", {}).get("aero", {}).get("network")
    candidates = []
    if isinstance(net_entry, dict) and isinstance(net_entry.get("value"), str):
        candidates.append(folder / net_entry["value"])
    candidates.append(folder / "aero_nn.json")
    net = next((AeroNetwork.load(c) for c in candidates if c.is_file()), None)
    traction = None if "traction" in doc.get("stages", {}) else _traction_from_workbook(folder / "parameters.xlsx")
    return parse_model_parameters(doc, network=net, traction=traction, where=str(js))
