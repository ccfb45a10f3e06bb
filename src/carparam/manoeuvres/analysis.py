"""Analyses of the reference manoeuvres' runs (semantic signals in, SI results out) and their result types.

Each analysis trims one run at its limit (top speed, the braking end speed, the largest steady
lateral acceleration, the g-g point) and raises :class:`~carparam.errors.StageError` naming the
manoeuvre, the speed and what was reached when the run did not get there.

Each manoeuvre has its decision point (``*_end``): the last sample its analysis reads, found from
the samples up to it only (a run's later samples never move it). The analysis reads the run up to
that sample, and the run may end there (:class:`carparam.manoeuvres.stops.ManoeuvreStop`): a run
stopped at its decision point and one run to its stop time give the same result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from carparam.errors import StageError
from carparam.manoeuvres.cases import GG_AY_RAMP, RAMP_START_S

if TYPE_CHECKING:
    from carparam.stages.reference_manoeuvres import ManoeuvreOptions

#: Band around the lateral target that counts as held in a g-g run, as a fraction of the limit [1].
GG_AY_TOLERANCE = 0.03
#: Bin width of the published steer / body-slip vs lateral-acceleration curves [m/s2].
CURVE_AY_STEP_M_S2 = 0.25
#: Output resolution of the published time curves [s].
CURVE_TIME_STEP_S = 0.01
#: A cornering run's limit is its first maximum: the steady path-normal acceleration of the steer
#: ramp falling this far below its largest value so far ends the run [1] (5 times the 0.2 % by
#: which a maximum must stand out, :func:`_limit_kind`).
CORNERING_FALL = 0.01
#: Duration of the averaging window of the standing start's acceleration [s] (shift gaps do not read as top speed).
ACCELERATION_AVERAGE_S = 0.5


def _upto(sig: dict, end: int | None) -> dict:
    """The signals up to and including sample ``end`` (all of them for ``None``)."""
    return sig if end is None else {k: v[: end + 1] for k, v in sig.items()}


def path_normal_acceleration(sig: dict) -> np.ndarray:
    """Acceleration normal to the path ``(ay vx - ax vy) / v`` [m/s2] (the tyres' resultant has a body-x part with body slip)."""
    return (sig["ay"] * sig["vx"] - sig["ax"] * sig["vy"]) / np.maximum(sig["speed"], 1e-6)


def _gg_masks(sig: dict, ay_target_m_s2: float, ay_tolerance_m_s2: float, lock_slip_ratio: float):
    """``(after, held, ok)`` masks of a g-g run: after the longitudinal ramp's start, lateral target
    held, and both with no wheel past ``lock_slip_ratio``."""
    t = sig["time"]
    a_n = path_normal_acceleration(sig)
    slip = np.max(np.abs(np.stack([sig[f"kappa_{w}"] for w in ("fl", "fr", "rl", "rr")])), axis=0)
    after = t >= GG_AY_RAMP[2]
    held = np.abs(a_n - ay_target_m_s2) <= ay_tolerance_m_s2
    return after, held, after & held & (slip <= lock_slip_ratio)


def gg_end(sig: dict, ay_target_m_s2: float, ay_tolerance_m_s2: float, lock_slip_ratio: float) -> int | None:
    """Decision point of a g-g run: its first sample after the ramp start with the lateral target
    lost or a wheel past ``lock_slip_ratio`` (``None``: none yet)."""
    after, _, ok = _gg_masks(sig, ay_target_m_s2, ay_tolerance_m_s2, lock_slip_ratio)
    bad = np.nonzero(after & ~ok)[0]
    return int(bad[0]) if bad.size else None


def _average_samples(t: np.ndarray) -> int:
    """Samples in the acceleration's averaging window (:data:`ACCELERATION_AVERAGE_S`)."""
    return max(1, int(round(ACCELERATION_AVERAGE_S / max(np.median(np.diff(t)), 1e-9))))


def _top_speed_candidates(t: np.ndarray, ax: np.ndarray, tolerance_m_s2: float) -> np.ndarray:
    """Samples after 2 s whose centred average acceleration is below ``tolerance_m_s2``, with their whole window."""
    n = _average_samples(t)
    a_avg = np.convolve(ax, np.ones(n) / n, mode="same")
    return np.nonzero((a_avg < tolerance_m_s2) & (t > 2.0) & (t < t[-1] - 0.5 * n * (t[1] - t[0])))[0]


def acceleration_end(sig: dict, tolerance_m_s2: float) -> int | None:
    """Decision point of a standing start: one averaging window after top speed (``None``: not reached yet)."""
    t = sig["time"]
    if t.size < 2 or t.size <= _average_samples(t):
        return None
    after = _top_speed_candidates(t, sig["ax"], tolerance_m_s2)
    end = int(after[0]) + _average_samples(t) if after.size else t.size
    return end if end < t.size else None


def braking_end(sig: dict, end_speed_m_s: float) -> int | None:
    """Decision point of a braking run: its first sample at or below the end speed (``None``: not yet)."""
    below = np.nonzero(sig["speed"] <= end_speed_m_s)[0]
    return int(below[0]) if below.size else None


def _steady_mask(sig: dict, speed_m_s: float, body_slip_rate_max: float, speed_error_max: float):
    """``(steady, body-slip rate)`` of each sample of a cornering run (options ``steady_*``)."""
    mismatch = np.abs(sig["ay"] - sig["vx"] * sig["yaw_rate"]) / np.maximum(np.abs(sig["vx"]), 1.0)
    steady = (mismatch <= body_slip_rate_max) & (np.abs(sig["speed"] - speed_m_s) <= speed_error_max)
    return steady, mismatch


def cornering_end(sig: dict, speed_m_s: float, body_slip_rate_max: float, speed_error_max: float) -> int | None:
    """Decision point of a cornering run: during the steer ramp, its first unsteady sample or the
    first at which the path-normal acceleration has fallen :data:`CORNERING_FALL` below its largest
    value so far (``None``: neither yet)."""
    ramp = np.nonzero(sig["time"] >= RAMP_START_S)[0]
    if ramp.size == 0:
        return None
    steady, _ = _steady_mask(sig, speed_m_s, body_slip_rate_max, speed_error_max)
    ay = np.abs(path_normal_acceleration(sig)[ramp])
    fallen = ay < (1.0 - CORNERING_FALL) * np.maximum.accumulate(ay)
    end = np.nonzero(~steady[ramp] | fallen)[0]
    return int(ramp[end[0]]) if end.size else None


@dataclass(frozen=True)
class GGPoint:
    """One g-g point: the largest longitudinal acceleration while the lateral target is held.

    Attributes
    ----------
    target_speed_m_s, speed_m_s : float
        Speed of the run and at the point [m/s].
    ax_m_s2, ay_m_s2 : float
        Tangential (negative: braking) and path-normal acceleration at the point [m/s2].
    """

    target_speed_m_s: float
    speed_m_s: float
    ax_m_s2: float
    ay_m_s2: float


def analyse_gg_run(
    sig: dict,
    options: ManoeuvreOptions,
    speed_m_s: float,
    ay_target_m_s2: float,
    direction: str,
    ay_tolerance_m_s2: float,
) -> GGPoint:
    """The g-g point of one run: the most negative (brake) or most positive (drive) tangential
    acceleration after the longitudinal ramp starts while
    ``|a_n - target| <= ay_tolerance`` and no wheel exceeds ``lock_slip_ratio``.

    Raises
    ------
    StageError
        The lateral target was not held when the longitudinal ramp started.
    """
    sig = _upto(sig, gg_end(sig, ay_target_m_s2, ay_tolerance_m_s2, options.lock_slip_ratio))
    t = sig["time"]
    v = np.maximum(sig["speed"], 1e-6)
    a_n = path_normal_acceleration(sig)
    a_t = (sig["ax"] * sig["vx"] + sig["ay"] * sig["vy"]) / v
    after, held, ok = _gg_masks(sig, ay_target_m_s2, ay_tolerance_m_s2, options.lock_slip_ratio)
    k0 = int(np.argmax(after))
    if not held[k0]:
        raise StageError(
            f"g-g at {speed_m_s * 3.6:.0f} km/h: the lateral-acceleration controller did not hold "
            f"{ay_target_m_s2:.2f} m/s2 (reached {a_n[k0]:.2f} m/s2 at t = {t[k0]:.2f} s); expected it "
            f"within {ay_tolerance_m_s2:.2f} m/s2 before the {direction} ramp"
        )
    bad = np.nonzero(after & ~ok)[0]
    last = bad[0] if bad.size else t.size
    seg = np.arange(k0, last)
    k = seg[np.argmin(a_t[seg])] if direction == "brake" else seg[np.argmax(a_t[seg])]
    return GGPoint(float(speed_m_s), float(v[k]), float(a_t[k]), float(a_n[k]))


@dataclass(frozen=True)
class AccelerationRun:
    """Standing start to top speed: time [s], speed [m/s], distance [m]; top speed [m/s]."""

    time_s: np.ndarray
    speed_m_s: np.ndarray
    distance_m: np.ndarray
    top_speed_m_s: float
    time_to_100kmh_s: float


@dataclass(frozen=True)
class BrakingRun:
    """Braking from the start to the end speed at ``pressure_pa``; distance 0 at brake onset."""

    time_s: np.ndarray
    speed_m_s: np.ndarray
    distance_m: np.ndarray
    pressure_pa: float
    start_speed_m_s: float
    end_speed_m_s: float
    locked: bool
    largest_slip: float


@dataclass(frozen=True)
class CorneringPoint:
    """Steady-state cornering at one speed.

    Attributes
    ----------
    speed_m_s : float
        Target speed [m/s].
    ay_max_m_s2 : float
        Largest steady lateral acceleration [m/s2], normal to the path: ``(ay vx - ax vy) / v``
        (body-y ay is about this times cos(body slip)).
    ay_m_s2, steer_rad, steering_wheel_rad, body_slip_rad : numpy.ndarray
        Steady curve binned on ay (``CURVE_AY_STEP_M_S2``): lateral acceleration [m/s2], mean front
        road-wheel steer [rad], steering-wheel angle [rad], body slip at the CoG [rad].
    understeer_gradient_rad_per_m_s2 : float
        ``d(steer)/d(ay) - L / v^2`` over the linear range (ay up to half the limit) [rad/(m/s2)].
    limit : str
        How the limit showed: ``"maximum"`` (ay fell again) or ``"unsteady"`` (the car left steady
        state after the maximum).
    """

    speed_m_s: float
    ay_max_m_s2: float
    ay_m_s2: np.ndarray
    steer_rad: np.ndarray
    steering_wheel_rad: np.ndarray
    body_slip_rad: np.ndarray
    understeer_gradient_rad_per_m_s2: float
    limit: str


@dataclass(frozen=True)
class ReferenceManoeuvres:
    """Everything the reference-manoeuvres stage computed (before publication)."""

    acceleration: AccelerationRun
    braking: BrakingRun
    braking_pressures_tried_pa: tuple
    cornering: tuple
    wall_time_s: dict = field(default_factory=dict)
    gg: tuple = ()
    #: ``(speed [m/s], reason)`` of each cornering speed that reached no steady limit
    cornering_skipped: tuple = ()


def _resample(t, *ys, step=CURVE_TIME_STEP_S):
    grid = np.arange(t[0], t[-1] + 0.5 * step, step)
    grid = grid[grid <= t[-1]]
    if grid[-1] < t[-1]:
        grid = np.append(grid, t[-1])
    return (grid,) + tuple(np.interp(grid, t, y) for y in ys)


def analyse_acceleration(sig: dict, options: ManoeuvreOptions) -> AccelerationRun:
    """Trim a standing-start run at top speed.

    Raises
    ------
    StageError
        Top speed not reached within the stop time (names the speed and acceleration reached).
    """
    sig = _upto(sig, acceleration_end(sig, options.top_speed_tolerance_m_per_s2))
    t, v, x, a = sig["time"], sig["speed"], sig["distance"], sig["ax"]
    n = _average_samples(t)
    after = _top_speed_candidates(t, a, options.top_speed_tolerance_m_per_s2)
    if after.size == 0:
        a_avg = np.convolve(a, np.ones(n) / n, mode="same")
        raise StageError(
            f"acceleration: top speed not reached within the stop time {options.acceleration_stop_time_s:g} s "
            f"(speed {v[-1]:.2f} m/s = {v[-1] * 3.6:.1f} km/h, acceleration {a_avg[-n]:.3f} m/s2 at the end); "
            f"expected the acceleration to fall below {options.top_speed_tolerance_m_per_s2:g} m/s2 "
            "(raise acceleration_stop_time_s)"
        )
    k = after[0]
    tt, vv, xx = _resample(t[: k + 1], v[: k + 1], x[: k + 1])
    t100 = float(np.interp(100 / 3.6, v[: k + 1], t[: k + 1])) if v[k] > 100 / 3.6 else float("nan")
    return AccelerationRun(tt - tt[0], vv, xx - xx[0], float(v[k]), t100)


def analyse_braking_run(sig: dict, options: ManoeuvreOptions, pressure_pa: float) -> BrakingRun:
    """Cut a braking run at the end speed and check for locked wheels.

    Raises
    ------
    StageError
        The end speed was not reached within the stop time.
    """
    t, v, x = sig["time"], sig["speed"], sig["distance"]
    end = options.braking_end_speed_kmh / 3.6
    below = np.nonzero(v <= end)[0]  # the first one is the decision point (braking_end)
    if below.size == 0:
        raise StageError(
            f"braking at {pressure_pa / 1e5:.1f} bar: end speed {end:.2f} m/s not reached within "
            f"{t[-1]:.2f} s (speed {v[-1]:.2f} m/s at the end); expected a stop time long enough"
        )
    k = below[0]
    slip = max(float(np.max(np.abs(sig[f"kappa_{w}"][: k + 1]))) for w in ("fl", "fr", "rl", "rr"))
    tt, vv, xx = _resample(t[: k + 1], v[: k + 1], x[: k + 1])
    return BrakingRun(
        tt - tt[0], vv, xx - xx[0], float(pressure_pa), float(v[0]), float(v[k]), slip > options.lock_slip_ratio, slip
    )


def analyse_cornering(sig: dict, options: ManoeuvreOptions, speed_m_s: float, wheelbase_m: float) -> CorneringPoint:
    """Steady points, limit and understeer gradient of one steer-ramp run.

    Raises
    ------
    StageError
        The limit was not reached within the stop time, the speed controller could not hold the
        target before the limit, or the steering reached its stop before the limit.
    """
    sig = _upto(
        sig,
        cornering_end(
            sig, speed_m_s, options.steady_body_slip_rate_max_rad_per_s, options.steady_speed_error_max_m_per_s
        ),
    )
    seg, first_bad, mismatch = _steady_segment(sig, options, speed_m_s)
    a_n = path_normal_acceleration(sig)
    ay = np.abs(a_n[seg])
    k = int(np.argmax(ay))
    limit = _limit_kind(sig, options, speed_m_s, seg, first_bad, mismatch, a_n, k)
    ay_max = float(ay[k])
    upto = seg[: k + 1]
    ay_c = np.abs(a_n[upto])
    side = np.sign(a_n[upto])
    steer = 0.5 * (sig["steer_fl"][upto] + sig["steer_fr"][upto]) * side
    sw = sig["steering_wheel_angle"][upto] * side
    beta = sig["body_slip"][upto] * side
    ay_bins, steer_bins, sw_bins, beta_bins = _binned_on_ay(ay_c, ay_max, steer, sw, beta)
    lin = (ay_c > 0.05 * ay_max) & (ay_c < 0.5 * ay_max)
    if np.count_nonzero(lin) < 5:
        raise StageError(
            f"cornering at {speed_m_s * 3.6:.0f} km/h: fewer than 5 steady points below half the limit; "
            "expected a slower steer ramp (cornering_steer_rate_rad_per_s)"
        )
    slope = float(np.polyfit(ay_c[lin], steer[lin], 1)[0])
    return CorneringPoint(
        float(speed_m_s), ay_max, ay_bins, steer_bins, sw_bins, beta_bins, slope - wheelbase_m / speed_m_s**2, limit
    )


def _steady_segment(sig: dict, options: ManoeuvreOptions, speed_m_s: float):
    """The steady samples from the start of the steer ramp: ``(indices, unsteady ramp indices, body-slip rate)``.

    Steady: body-slip rate ``|ay - vx r| / vx`` and speed error within their options; the segment
    ends at the first unsteady sample of the ramp.

    Raises
    ------
    StageError
        Fewer than 10 steady samples: the speed not held, or the car not settled at the ramp start.
    """
    kmh = speed_m_s * 3.6
    t = sig["time"]
    ramp = t >= RAMP_START_S
    steady, mismatch = _steady_mask(
        sig, speed_m_s, options.steady_body_slip_rate_max_rad_per_s, options.steady_speed_error_max_m_per_s
    )
    idx = np.nonzero(ramp)[0]
    first_bad = idx[~steady[idx]]
    end = first_bad[0] if first_bad.size else idx[-1] + 1
    seg = np.arange(idx[0], end)
    if (
        first_bad.size
        and seg.size < 10
        and abs(sig["speed"][first_bad[0]] - speed_m_s) > options.steady_speed_error_max_m_per_s
    ):
        j = first_bad[0]
        raise StageError(
            f"cornering at {kmh:.0f} km/h: the speed controller could not hold {speed_m_s:.2f} m/s "
            f"(speed {sig['speed'][j]:.2f} m/s at t = {t[j]:.2f} s, command saturated: "
            f"{bool(sig['speed_command_saturated'][j] > 0.5)}) before the lateral limit; expected the speed held "
            f"within {options.steady_speed_error_max_m_per_s:g} m/s"
        )
    if seg.size < 10:
        raise StageError(
            f"cornering at {kmh:.0f} km/h: not steady at the start of the steer ramp "
            f"(speed {sig['speed'][idx[0]]:.2f} m/s, body-slip rate {mismatch[idx[0]]:.3g} rad/s); expected a settled car"
        )
    return seg, first_bad, mismatch


def _limit_kind(sig: dict, options: ManoeuvreOptions, speed_m_s: float, seg, first_bad, mismatch, a_n, k: int) -> str:
    """How the largest steady ``|a_n|`` (sample ``seg[k]``) showed: ``"unsteady"`` or ``"maximum"``.

    Raises
    ------
    StageError
        Not a maximum: the speed lost, the car unsteady or the steering at its stop, or the stop
        time reached, while the lateral acceleration was still rising.
    """
    kmh = speed_m_s * 3.6
    t = sig["time"]
    ay = np.abs(a_n[seg])
    ay_max = float(ay[k])
    if first_bad.size:
        j = first_bad[0]
        if abs(sig["speed"][j] - speed_m_s) > options.steady_speed_error_max_m_per_s and k >= seg.size - 5:
            raise StageError(
                f"cornering at {kmh:.0f} km/h: the speed controller could not hold {speed_m_s:.2f} m/s "
                f"(speed {sig['speed'][j]:.2f} m/s at t = {t[j]:.2f} s, command saturated: "
                f"{bool(sig['speed_command_saturated'][j] > 0.5)}) at ay = {abs(a_n[j]):.2f} m/s2 before the "
                "lateral limit; expected the speed held "
                f"within {options.steady_speed_error_max_m_per_s:g} m/s"
            )
        if k >= seg.size - 5 and not (ay_max - ay[-1] > 0.002 * ay_max):
            raise StageError(
                f"cornering at {kmh:.0f} km/h: the car left steady state (body-slip rate {mismatch[j]:.3g} rad/s, "
                f"speed {sig['speed'][j]:.2f} m/s) at ay = {abs(sig['ay'][j]):.2f} m/s2 while the lateral "
                "acceleration was still rising; expected a maximum first (a slower steer ramp: "
                "cornering_steer_rate_rad_per_s)"
            )
        return "unsteady"
    if not (k < seg.size - 5 and ay_max - ay[-1] > 0.002 * ay_max):
        sw = float(np.abs(sig["steering_wheel_angle"][seg[-1]]))
        what = (
            "the steering reached its stop"
            if sig["steer_saturated"][seg[-1]] > 0.5
            else f"the stop time {t[-1]:.1f} s came"
        )
        raise StageError(
            f"cornering at {kmh:.0f} km/h: lateral acceleration still rising when {what} (reached "
            f"{ay_max:.2f} m/s2 at steering-wheel angle {sw:.3f} rad); expected a maximum "
            "(raise cornering_stop_time_s or cornering_steer_rate_rad_per_s)"
        )
    return "maximum"


def _binned_on_ay(ay_c, ay_max: float, *curves) -> tuple[np.ndarray, ...]:
    """Means of ``ay_c`` and each curve in bins of ``CURVE_AY_STEP_M_S2`` of ``ay_c`` (empty bins left out)."""
    bins = np.arange(0.0, ay_max + CURVE_AY_STEP_M_S2, CURVE_AY_STEP_M_S2)
    which = np.digitize(ay_c, bins)
    cols: list[list[float]] = [[] for _ in range(1 + len(curves))]
    for b in np.unique(which):
        sel = which == b
        for col, arr in zip(cols, (ay_c, *curves)):
            col.append(float(np.mean(arr[sel])))
    return tuple(np.array(c) for c in cols)


def analyse_cornering_runs(sigs, options: ManoeuvreOptions, speeds, wheelbase_m: float) -> tuple[tuple, tuple]:
    """The steady cornering points, and ``(speed [m/s], reason)`` of each run that gave none.

    A run that does not reach a steady limit (the speed not held, the lateral acceleration still
    rising at the stop time or the steering stop, the car unsteady before a maximum) skips that
    speed only, with :func:`analyse_cornering`'s message as the reason.

    Raises
    ------
    StageError
        No run reached a steady limit (nothing to compare with); every run's reason.
    """
    corners, skipped = [], []
    for sig, v in zip(sigs, speeds):
        try:
            corners.append(analyse_cornering(sig, options, v, wheelbase_m))
        except StageError as exc:
            skipped.append((float(v), str(exc)))
    if not corners:
        raise StageError(
            "cornering: no speed reached a steady limit; expected at least one: " + "; ".join(r for _, r in skipped)
        )
    return tuple(corners), tuple(skipped)
