"""Acceleration experiment: a clean wheel-torque curve from a simulated straight-line run.

Method 2 of the acceleration analysis (thesis, sec. 4.1.2). A full-throttle run (an FMU, e.g. the
reference car's ``acceleration`` experiment) logs time, driven-wheel speed, wheel torque and the
clutch engagement. The raw torque versus wheel speed has spikes and gaps at each upshift (torque
interruption, slipping re-engagement) and a transient at the start. The post-processing:

1. finds shift windows: runs of samples with ``clutch < clutch_threshold``, widened by
   ``margin_before_s`` / ``margin_after_s`` (overlapping windows merge);
2. drops the samples inside the windows and the first ``start_transient_s`` of the run;
3. splits what is left into segments (between windows), keeps in each segment the samples where
   the wheel speed reaches a new maximum (so each segment is a function of wheel speed), puts each
   segment on a regular wheel-speed grid (``speed_step_rad_s`` or ``n_points``), takes the upper
   envelope where segments overlap in speed, and interpolates linearly across speeds no segment
   covers (the speed the car gained during a shift); those grid points are flagged ``filled``.

:func:`compare_to_envelope` checks the result against the engine-analysis envelope
(:func:`carparam.stages.engine.wheel_torque_envelope`).

:func:`shift_loss_times` measures what each upshift costs as a time of full traction loss: in each
shift window, ``t_loss = integral (1 - T(t) / T_clean(omega(t))) dt`` with ``T_clean`` the cleaned
curve at the logged wheel speed. The interruption, the slipping re-engagement and its overshoot (the
engine's speed drop released through the clutch) all enter, so a quasi-steady model that cuts the
drive for ``t_loss`` at each upshift loses the same speed as the run does.

**Standing start** (``[options.acceleration] standing_start = true``): the stage runs the experiment
a second time from standstill (the mapping's ``option:standing_start`` source, 1 for this run, 0
for the main one) with the car's own launch procedure, and :func:`find_launch_end` finds where the
launch is over (published as ``launch_time``, ``launch_speed``, ``launch_distance``). The launch is
the part of a standing start a quasi-steady model cannot describe: the clutch-limited force while
the launch clutch ramps in, the driven-wheel slip's overshoot when the tyres' grip is reached, the
traction control's recovery. It is over when the driven wheels are held at the traction control's
slip target (``launch_slip_target``): the first sample after the slip's peak from which the slip
stays within ``launch_slip_band`` of the target for ``launch_hold_s`` (the car is then
traction-limited in steady state, what the quasi-steady model under the same slip cap describes,
whether or not the clutch still slips), or, if the slip does not settle while the clutch slips, the
first sample after the clutch locks at which the slip is at or below the target (plus the band).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import Field, StrictBool, model_validator

from carparam.errors import InputFileError, StageError
from carparam.io.car import ExperimentSpec
from carparam.results import Curve, ParameterValue, StageResult, Table
from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions
from carparam.stages.engine import ENVELOPE_PARAMETERS

__all__ = [
    "DEFAULTS",
    "DEFAULT_MAPPING",
    "AccelerationLog",
    "ExperimentCurve",
    "EnvelopeComparison",
    "acceleration_log_from_signals",
    "extract_wheel_torque_curve",
    "compare_to_envelope",
    "LaunchEnd",
    "find_launch_end",
    "standing_start_shifts",
    "standing_start_slip",
    "StandingStartShifts",
    "plot_standing_start",
    "plot_experiment_curve",
    "shift_loss_times",
]

#: Filter options of the post-processing (one place). Times [s], speeds [rad/s].
DEFAULTS: dict = {
    "clutch_threshold": 0.99,  # clutch engagement below this marks a shift [1]
    "margin_before_s": 0.02,  # window widened before the clutch starts to open [s]
    "margin_after_s": 0.15,  # ... and after it is closed again (slip, tyre transient) [s]
    "start_transient_s": 0.5,  # dropped at the start of the run (tyre slip build-up) [s]
    "speed_step_rad_s": 1.0,  # output grid step in wheel speed [rad/s]
    "launch_slip_band": 0.005,  # |slip - slip target| within which the launch's slip counts as settled [1]
    "launch_hold_s": 0.1,  # ... and for this long [s]
    "plot_dpi": 120,
}

#: Semantic signal name -> log column (override per FMU, e.g. with refcar's SIGNAL_MAPPING).
DEFAULT_MAPPING: dict = {
    "time": "time",
    "wheel_speed": "wheel_speed",
    "wheel_torque": "wheel_torque",
    "clutch": "clutch",
    "gear": "gear",
}

_TIME_TOL_S = 1e-9  # window edges that fall on a sample include it despite rounding [s]
_REQUIRED = ("time", "wheel_speed", "wheel_torque", "clutch")


@dataclass(frozen=True)
class AccelerationLog:
    """Logged signals of a straight-line acceleration run.

    Attributes
    ----------
    time_s : numpy.ndarray
        Time, strictly increasing [s].
    wheel_speed_rad_s : numpy.ndarray
        Driven-wheel rotational speed [rad/s].
    wheel_torque_nm : numpy.ndarray
        Powertrain torque at the driven wheels [N m].
    clutch : numpy.ndarray
        Clutch engagement, 0 open .. 1 closed [1].
    gear : numpy.ndarray or None
        Engaged gear (1-based), if logged.
    """

    time_s: np.ndarray
    wheel_speed_rad_s: np.ndarray
    wheel_torque_nm: np.ndarray
    clutch: np.ndarray
    gear: np.ndarray | None = None

    def __post_init__(self):
        n = np.asarray(self.time_s).size
        for name in ("wheel_speed_rad_s", "wheel_torque_nm", "clutch", "gear"):
            value = getattr(self, name)
            if value is not None and np.asarray(value).size != n:
                raise InputFileError(
                    f"acceleration log: {name} has {np.asarray(value).size} samples; expected {n} (as time)"
                )
        t = np.asarray(self.time_s, dtype=float)
        if n < 2 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise InputFileError(
                f"acceleration log: time has {n} samples, not all finite and strictly "
                "increasing; expected a strictly increasing time vector of >= 2 samples"
            )
        for name in ("wheel_speed_rad_s", "wheel_torque_nm", "clutch"):
            value = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(value)):
                k = int(np.flatnonzero(~np.isfinite(value))[0])
                raise InputFileError(
                    f"acceleration log: {name}[{k}] = {value[k]} at t = {t[k]:g} s; expected a finite number"
                )


@dataclass(frozen=True)
class ExperimentCurve:
    """Clean wheel-torque curve of an acceleration run.

    Attributes
    ----------
    wheel_speed : numpy.ndarray
        Regular wheel-speed grid, strictly increasing [rad/s].
    wheel_torque : numpy.ndarray
        Wheel torque on the grid (upper envelope of the kept samples) [N m].
    filled : numpy.ndarray
        True where no kept sample covers the grid point and the torque is interpolated.
    gear : numpy.ndarray
        Gear of the samples that gave each grid value (0 where filled or gear not logged).
    shift_windows : numpy.ndarray
        Removed time windows, shape (n_shifts, 2) [s].
    shift_wheel_speed_ranges : numpy.ndarray
        Wheel-speed range seen inside each window, shape (n_shifts, 2) [rad/s].
    points_removed_per_shift : numpy.ndarray
        Log samples removed in each shift window (int).
    points_removed_start : int
        Log samples removed as start transient (outside shift windows).
    points_removed_total : int
        All removed log samples.
    kept : numpy.ndarray
        Mask over the log samples that were used.
    options : dict
        Filter options used.
    """

    wheel_speed: np.ndarray
    wheel_torque: np.ndarray
    filled: np.ndarray
    gear: np.ndarray
    shift_windows: np.ndarray
    shift_wheel_speed_ranges: np.ndarray
    points_removed_per_shift: np.ndarray
    points_removed_start: int
    points_removed_total: int
    kept: np.ndarray
    options: dict = field(default_factory=dict)

    @property
    def n_shifts(self) -> int:
        """Number of shift windows found."""
        return int(self.shift_windows.shape[0])


@dataclass(frozen=True)
class EnvelopeComparison:
    """Experiment curve against the engine-analysis envelope.

    Attributes
    ----------
    wheel_speed : numpy.ndarray
        Grid points compared [rad/s].
    relative_difference : numpy.ndarray
        (experiment - envelope) / envelope at those points [1].
    max_abs_relative_difference : float
        Largest |relative difference| [1].
    mean_abs_relative_difference : float
        Mean |relative difference| [1].
    mean_relative_difference : float
        Signed mean relative difference (> 0: experiment above the envelope) [1].
    mean_difference_nm : float
        Signed mean of experiment - envelope [N m].
    n_points : int
        Number of points compared.
    """

    wheel_speed: np.ndarray
    relative_difference: np.ndarray
    difference_nm: np.ndarray
    max_abs_relative_difference: float
    mean_abs_relative_difference: float
    mean_relative_difference: float
    mean_difference_nm: float
    n_points: int


def _column(signals, name):
    names = getattr(getattr(signals, "dtype", None), "names", None)
    if names is not None:
        return (name in names), (lambda: signals[name]), list(names)
    keys = list(signals.keys()) if hasattr(signals, "keys") else list(getattr(signals, "columns", []))
    return (name in keys), (lambda: signals[name]), keys


def acceleration_log_from_signals(signals, mapping: dict | None = None) -> AccelerationLog:
    """Pick the acceleration-run signals out of a log by a semantic mapping.

    Parameters
    ----------
    signals : numpy structured array, dict of arrays or pandas.DataFrame
        The log (e.g. the result of ``carparam.fmu.simulate.simulate_fmu``).
    mapping : dict, optional
        Semantic name -> column name for ``time``, ``wheel_speed``, ``wheel_torque``, ``clutch``
        and optionally ``gear`` (default :data:`DEFAULT_MAPPING`; given keys override it).

    Returns
    -------
    AccelerationLog

    Raises
    ------
    InputFileError
        A required mapping key is missing or its column is not in the log.
    """
    full = dict(DEFAULT_MAPPING)
    if mapping is not None:
        full = {k: v for k, v in full.items() if k not in _REQUIRED or k in mapping} | dict(mapping)
    values: dict[str, np.ndarray] = {}  # no gear column: no "gear" key
    for key in _REQUIRED + ("gear",):
        if key not in full or full[key] is None:
            if key == "gear":
                continue  # no gear signal: AccelerationLog.gear is None
            raise InputFileError(
                f"mapping key '{key}' missing; expected the log column of the {key} signal"
                + (" (the shift detection needs the clutch engagement)" if key == "clutch" else "")
            )
        present, get, cols = _column(signals, full[key])
        if not present:
            if key == "gear" and (mapping is None or "gear" not in mapping):
                continue  # no gear signal: AccelerationLog.gear is None
            raise InputFileError(
                f"mapping key '{key}' -> column '{full[key]}' not in the log (columns: "
                f"{', '.join(map(str, cols[:20]))}); expected the {key} signal"
                + (" (the shift detection needs the clutch engagement)" if key == "clutch" else "")
            )
        values[key] = np.asarray(get(), dtype=float)
    return AccelerationLog(
        values["time"], values["wheel_speed"], values["wheel_torque"], values["clutch"], values.get("gear")
    )


def _runs(mask: np.ndarray) -> np.ndarray:
    """Start/stop indices (stop exclusive) of the True runs of a boolean mask, shape (n, 2)."""
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return np.column_stack((np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def extract_wheel_torque_curve(
    log: AccelerationLog,
    *,
    clutch_threshold: float | None = None,
    margin_before_s: float | None = None,
    margin_after_s: float | None = None,
    start_transient_s: float | None = None,
    speed_step_rad_s: float | None = None,
    n_points: int | None = None,
) -> ExperimentCurve:
    """Clean wheel-torque curve over wheel speed from an acceleration run.

    Parameters
    ----------
    log : AccelerationLog
        The run's signals.
    clutch_threshold : float, optional
        Clutch engagement below which a sample is in a shift [1].
    margin_before_s, margin_after_s : float, optional
        Widening of each shift window before / after [s].
    start_transient_s : float, optional
        Time dropped at the start of the run [s].
    speed_step_rad_s : float, optional
        Output grid step [rad/s]; ignored when ``n_points`` is given.
    n_points : int, optional
        Number of output grid points instead of a step.

    Returns
    -------
    ExperimentCurve

    Raises
    ------
    StageError
        The clutch never drops below the threshold (the run reaches no shift), or no sample is
        left after filtering.
    InputFileError
        A filter option out of range.
    """
    opt = _curve_options(
        clutch_threshold, margin_before_s, margin_after_s, start_transient_s, speed_step_rad_s, n_points
    )
    t = np.asarray(log.time_s, dtype=float)
    w = np.asarray(log.wheel_speed_rad_s, dtype=float)
    tq = np.asarray(log.wheel_torque_nm, dtype=float)
    c = np.asarray(log.clutch, dtype=float)
    gear = None if log.gear is None else np.asarray(log.gear, dtype=float)

    windows = _shift_windows(t, c, opt)
    in_win, per_shift, ranges = _window_samples(t, w, windows)
    start = (t < t[0] + opt["start_transient_s"] - _TIME_TOL_S) & ~in_win
    kept = ~in_win & ~start
    if kept.sum() < 2:
        raise StageError(
            f"acceleration log: {int(kept.sum())} sample(s) left after removing "
            f"{len(windows)} shift window(s) and the start transient; expected a longer run"
        )
    segs = _rising_segments(w, tq, gear, kept)
    grid = _speed_grid(segs, opt["n_points"], opt["speed_step_rad_s"])
    torque, filled, best_gear = _upper_envelope(grid, segs)
    return ExperimentCurve(
        grid,
        torque,
        filled,
        best_gear.astype(int),
        windows,
        ranges,
        per_shift,
        int(start.sum()),
        int((~kept).sum()),
        kept,
        opt,
    )


def _curve_options(
    clutch_threshold, margin_before_s, margin_after_s, start_transient_s, speed_step_rad_s, n_points
) -> dict[str, Any]:
    """The filter options of :func:`extract_wheel_torque_curve`, ``DEFAULTS`` where None, checked.

    Raises InputFileError for a negative margin or start transient, a step <= 0 (without
    ``n_points``) or ``n_points`` < 2.
    """
    opt: dict[str, Any] = {
        "clutch_threshold": DEFAULTS["clutch_threshold"] if clutch_threshold is None else float(clutch_threshold),
        "margin_before_s": DEFAULTS["margin_before_s"] if margin_before_s is None else float(margin_before_s),
        "margin_after_s": DEFAULTS["margin_after_s"] if margin_after_s is None else float(margin_after_s),
        "start_transient_s": DEFAULTS["start_transient_s"] if start_transient_s is None else float(start_transient_s),
        "speed_step_rad_s": DEFAULTS["speed_step_rad_s"] if speed_step_rad_s is None else float(speed_step_rad_s),
        "n_points": None if n_points is None else int(n_points),
    }
    for key in ("margin_before_s", "margin_after_s", "start_transient_s"):
        if not opt[key] >= 0:
            raise InputFileError(f"acceleration filter option {key} = {opt[key]} s; expected >= 0")
    if opt["n_points"] is None and not opt["speed_step_rad_s"] > 0:
        raise InputFileError(
            f"acceleration filter option speed_step_rad_s = {opt['speed_step_rad_s']} rad/s; expected > 0"
        )
    if opt["n_points"] is not None and opt["n_points"] < 2:
        raise InputFileError(f"acceleration filter option n_points = {opt['n_points']}; expected >= 2")
    return opt


def _shift_windows(t: np.ndarray, c: np.ndarray, opt: dict[str, Any]) -> np.ndarray:
    """Time windows [s] of the shifts, shape (n, 2): clutch below the threshold, widened by the margins, overlaps merged.

    Raises StageError when the clutch never drops below the threshold.
    """
    low = c < opt["clutch_threshold"]
    if not np.any(low):
        raise StageError(
            f"acceleration log: clutch never below {opt['clutch_threshold']:g} (min {c.min():.4g} over "
            f"t = {t[0]:g}..{t[-1]:g} s): the run reaches no shift; expected at least one upshift "
            "(run longer, start slower or lower the upshift engine speed)"
        )
    runs = _runs(low)
    win = np.column_stack((t[runs[:, 0]] - opt["margin_before_s"], t[runs[:, 1] - 1] + opt["margin_after_s"]))
    merged = [win[0].copy()]
    for a, b in win[1:]:
        if a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append(np.array([a, b]))
    return np.array(merged)


def _window_samples(t: np.ndarray, w: np.ndarray, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples inside the shift windows: ``(in any window, count per window, wheel-speed range [rad/s] per window)``."""
    in_win = np.zeros(t.size, dtype=bool)
    per_shift = np.zeros(len(windows), dtype=int)
    ranges = np.zeros((len(windows), 2))
    for k, (a, b) in enumerate(windows):
        sel = (t >= a - _TIME_TOL_S) & (t <= b + _TIME_TOL_S)
        in_win |= sel
        per_shift[k] = int(sel.sum())
        ranges[k] = (w[sel].min(), w[sel].max()) if sel.any() else (np.nan, np.nan)
    return in_win, per_shift, ranges


def _rising_segments(
    w: np.ndarray, tq: np.ndarray, gear: np.ndarray | None, kept: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Runs of kept samples, each made a function of wheel speed (its running maximum).

    Returns ``(wheel speed [rad/s], torque [N m], most frequent gear or 0)`` per run with at least
    two new maxima. Raises StageError when none has.
    """
    segs = []
    for a, b in _runs(kept):
        ws, ts = w[a:b], tq[a:b]
        new_max = np.concatenate(([True], ws[1:] > np.maximum.accumulate(ws)[:-1]))
        if new_max.sum() < 2:
            continue
        g = 0.0
        if gear is not None:
            vals, counts = np.unique(gear[a:b], return_counts=True)
            g = float(vals[np.argmax(counts)])
        segs.append((ws[new_max], ts[new_max], g))
    if not segs:
        raise StageError(
            "acceleration log: no segment with increasing wheel speed left after filtering; "
            "expected the wheel speed to rise between shifts"
        )
    return segs


def _speed_grid(segs: list, n_points: int | None, step: float) -> np.ndarray:
    """The output wheel-speed grid [rad/s] over the segments: ``n_points`` evenly, else multiples of ``step``."""
    lo = min(s[0][0] for s in segs)
    hi = max(s[0][-1] for s in segs)
    if n_points is not None:
        return np.linspace(lo, hi, n_points)
    grid = np.arange(np.ceil(lo / step) * step, hi + 1e-12, step)
    return np.array([lo, hi]) if grid.size < 2 else grid


def _upper_envelope(grid: np.ndarray, segs: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segments' largest torque [N m] at each grid speed: ``(torque, filled, gear)``.

    Grid points no segment covers are ``filled`` by interpolating their neighbours; ``gear`` is the
    gear of the segment that gave each point (0 where filled).
    """
    best = np.full(grid.size, -np.inf)
    best_gear = np.zeros(grid.size)
    for ws, ts, g in segs:
        inside = (grid >= ws[0]) & (grid <= ws[-1])
        vals = np.interp(grid[inside], ws, ts)
        idx = np.flatnonzero(inside)
        better = vals > best[idx]
        best[idx[better]] = vals[better]
        best_gear[idx[better]] = g
    filled = ~np.isfinite(best)
    torque = best.copy()
    if filled.any():
        torque[filled] = np.interp(grid[filled], grid[~filled], best[~filled])
    return torque, filled, best_gear


def shift_loss_times(log: AccelerationLog, curve: ExperimentCurve) -> np.ndarray:
    """Equivalent time of full traction loss of each shift window [s].

    ``integral over the window of (1 - T(t) / T_clean(omega(t))) dt`` (trapezoid over the log samples),
    ``T`` the logged wheel torque, ``T_clean`` the cleaned curve interpolated at the logged wheel
    speed. Windows as :func:`extract_wheel_torque_curve` found them (margins included, so the
    re-engagement's overshoot is counted against the interruption).

    Raises
    ------
    StageError
        The cleaned curve is not positive at a window's wheel speeds (no torque to lose).
    """
    t = np.asarray(log.time_s, dtype=float)
    w = np.asarray(log.wheel_speed_rad_s, dtype=float)
    T = np.asarray(log.wheel_torque_nm, dtype=float)
    out = []
    for k, (a, b) in enumerate(curve.shift_windows):
        sel = (t >= a - _TIME_TOL_S) & (t <= b + _TIME_TOL_S)
        clean = np.interp(w[sel], curve.wheel_speed, curve.wheel_torque)
        if sel.sum() < 2 or np.any(clean <= 0):
            raise StageError(
                f"shift window {k + 1} (t = {a:g}..{b:g} s): cleaned wheel torque {clean.min() if clean.size else 0:g} "
                "N m or fewer than 2 samples; expected a positive torque curve across the window"
            )
        out.append(float(np.trapezoid(1.0 - T[sel] / clean, t[sel])))
    return np.asarray(out)


@dataclass(frozen=True)
class LaunchEnd:
    """End of the launch phase of a standing start (:func:`find_launch_end`).

    Attributes
    ----------
    time_s : float
        Time at which the launch is over, from the start of the run [s].
    speed_m_s : float
        Vehicle speed then [m/s].
    distance_m : float
        Distance travelled by then [m].
    index : int
        Log sample of the launch end.
    reason : str
        ``"slip settled"`` (the slip held at the target while the clutch still slipped) or
        ``"clutch locked"`` (the first sample after the lock-up with the slip at or below the target).
    """

    time_s: float
    speed_m_s: float
    distance_m: float
    index: int
    reason: str


def find_launch_end(
    time_s,
    speed_m_s,
    distance_m,
    slip_ratio,
    clutch_locked,
    *,
    slip_target: float,
    slip_band: float | None = None,
    hold_s: float | None = None,
) -> LaunchEnd:
    """Where the launch of a standing start is over.

    The launch is over at the earlier of: (a) the first sample after the slip's peak before the
    clutch locks from which ``|slip - slip_target| <= slip_band`` holds for ``hold_s`` (the driven
    wheels held at the traction control's target: traction-limited steady state); (b) the first
    sample from the clutch's lock-up on with ``slip <= slip_target + slip_band``.

    Parameters
    ----------
    time_s, speed_m_s, distance_m : array_like
        Time [s] (strictly increasing, from the start), vehicle speed [m/s] (0 at the first sample)
        and distance [m] of the run.
    slip_ratio : array_like
        Longitudinal slip ratio of the driven tyres [1].
    clutch_locked : array_like
        1 where the clutch sticks, 0 where it slips [1].
    slip_target : float
        The traction control's slip target [1].
    slip_band : float, optional
        Half-width of the settled band around the target [1] (default ``DEFAULTS["launch_slip_band"]``).
    hold_s : float, optional
        How long the slip stays in the band [s] (default ``DEFAULTS["launch_hold_s"]``).

    Returns
    -------
    LaunchEnd

    Raises
    ------
    InputFileError
        A target, band or hold time out of range.
    StageError
        The run is not a standing start (speed or clutch at the first sample), or the launch never
        ends (the slip neither settles nor comes back under the target after a lock-up).
    """
    band = DEFAULTS["launch_slip_band"] if slip_band is None else float(slip_band)
    hold = DEFAULTS["launch_hold_s"] if hold_s is None else float(hold_s)
    if not 0.0 < slip_target < 1.0:
        raise InputFileError(f"launch_slip_target = {slip_target!r}; expected a slip ratio 0 < kappa < 1")
    if not band >= 0.0:
        raise InputFileError(f"launch_slip_band = {band!r}; expected >= 0")
    if not hold >= 0.0:
        raise InputFileError(f"launch_hold_s = {hold!r} s; expected >= 0")
    t, v, x, k, locked = _standing_start_arrays(time_s, speed_m_s, distance_m, slip_ratio, clutch_locked)
    n = t.size
    i_lock = int(np.argmax(locked)) if locked.any() else n
    candidates = _launch_end_candidates(t, k, i_lock, slip_target, band, hold)
    if not candidates:
        raise StageError(
            f"standing-start log: the launch does not end within t = {t[0]:g}..{t[-1]:g} s (slip peak "
            f"{k.max():.3g}, last slip {k[-1]:.3g}, clutch "
            + (f"locked at t = {t[i_lock]:g} s" if i_lock < n else "never locked")
            + f"); expected the slip to settle within {band:g} of the slip target {slip_target:g} for "
            f"{hold:g} s, or to come back under it after the clutch locks (run longer or check the target)"
        )
    i, reason = min(candidates)
    return LaunchEnd(float(t[i] - t[0]), float(v[i]), float(x[i] - x[0]), i, reason)


def _standing_start_arrays(time_s, speed_m_s, distance_m, slip_ratio, clutch_locked):
    """The standing start's signals as arrays ``(t [s], v [m/s], x [m], slip [-], clutch locked)``, checked.

    Raises StageError for lengths that differ or are below 2, a time not strictly increasing, or a
    start that is not from standstill with the clutch slipping.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    x = np.asarray(distance_m, dtype=float)
    k = np.asarray(slip_ratio, dtype=float)
    locked = np.asarray(clutch_locked, dtype=float) > 0.5
    n = t.size
    if any(a.size != n for a in (v, x, k, locked)) or n < 2 or np.any(np.diff(t) <= 0):
        raise StageError(
            f"standing-start log: {n} time samples (strictly increasing expected), speed {v.size}, distance "
            f"{x.size}, slip {k.size}, clutch_locked {locked.size}; expected equal lengths >= 2"
        )
    if abs(v[0]) > 1e-6 or locked[0]:
        raise StageError(
            f"standing-start log: speed {v[0]:g} m/s and clutch_locked {int(locked[0])} at t = {t[0]:g} s; "
            "expected a start from standstill with the clutch slipping (the FMU's standing_start = 1)"
        )
    return t, v, x, k, locked


def _launch_end_candidates(
    t: np.ndarray, k: np.ndarray, i_lock: int, slip_target: float, band: float, hold: float
) -> list[tuple[int, str]]:
    """Sample indices where the launch may end, with their reason.

    ``slip settled``: the first run after the slip peak and before the clutch locks (sample
    ``i_lock``) that stays within ``band`` of ``slip_target`` for ``hold`` [s]; ``clutch locked``:
    the first sample from the lock on with the slip at most ``slip_target + band``.
    """
    candidates = []
    if i_lock > 0:
        i_peak = int(np.argmax(k[:i_lock]))
        in_band = np.abs(k - slip_target) <= band
        in_band[:i_peak] = False
        for a, b in _runs(in_band):
            if a >= i_lock:
                break
            if t[b - 1] >= t[a] + hold - _TIME_TOL_S:
                candidates.append((int(a), "slip settled"))
                break
    if i_lock < t.size:
        after = np.flatnonzero(k[i_lock:] <= slip_target + band)
        if after.size:
            candidates.append((i_lock + int(after[0]), "clutch locked"))
    return candidates


def plot_standing_start(time_s, speed_m_s, launch: LaunchEnd, path, *, title: str | None = None):
    """Speed over time of the standing-start run, the launch end marked.

    Returns
    -------
    pathlib.Path
    """
    from carparam.io.figures import new_figure, save_figure

    fig = new_figure(figsize=(8, 5))
    ax = fig.subplots()
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    ax.plot(t, v * 3.6, color="k", lw=1.4, label="standing start")
    ax.axvline(launch.time_s + t[0], color="tab:red", lw=1.0, ls="--")
    ax.plot(
        [launch.time_s + t[0]],
        [launch.speed_m_s * 3.6],
        "o",
        color="tab:red",
        label=f"launch end ({launch.reason}): {launch.time_s:.3f} s, {launch.speed_m_s * 3.6:.1f} km/h, "
        f"{launch.distance_m:.2f} m",
    )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("vehicle speed [km/h]")
    ax.set_title(title or "Acceleration experiment: standing start")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path, dpi=DEFAULTS["plot_dpi"])


def compare_to_envelope(
    experiment: ExperimentCurve,
    envelope,
    *,
    same_gear_only: bool = False,
    speed_range: tuple[float, float] | None = None,
) -> EnvelopeComparison:
    """Relative difference of an experiment curve to the engine-analysis envelope.

    Only grid points backed by kept samples (not ``filled``, i.e. outside the shift windows) and
    inside the envelope's speed range are compared.

    Parameters
    ----------
    experiment : ExperimentCurve
        From :func:`extract_wheel_torque_curve`.
    envelope : carparam.stages.engine.WheelTorqueEnvelope
        From :func:`carparam.stages.engine.wheel_torque_envelope`.
    same_gear_only : bool
        Compare only where the experiment's gear equals the envelope's gear (needs the gear log).
    speed_range : (float, float), optional
        Restrict to this wheel-speed range [rad/s].

    Returns
    -------
    EnvelopeComparison

    Raises
    ------
    StageError
        No grid point is left to compare.
    """
    w = experiment.wheel_speed
    sel = ~experiment.filled & (w >= envelope.wheel_speed[0]) & (w <= envelope.wheel_speed[-1])
    if speed_range is not None:
        sel &= (w >= speed_range[0]) & (w <= speed_range[1])
    if same_gear_only:
        sel &= experiment.gear == envelope.gear_at(w)
    if not np.any(sel):
        raise StageError(
            "envelope comparison: no experiment point inside the envelope's speed range "
            f"{envelope.wheel_speed[0]:.4g}..{envelope.wheel_speed[-1]:.4g} rad/s outside the "
            "shift windows; expected overlapping speed ranges"
        )
    ref = envelope.torque_at(w[sel])
    diff = experiment.wheel_torque[sel] - ref
    rel = diff / ref
    return EnvelopeComparison(
        w[sel],
        rel,
        diff,
        float(np.max(np.abs(rel))),
        float(np.mean(np.abs(rel))),
        float(np.mean(rel)),
        float(np.mean(diff)),
        int(sel.sum()),
    )


def plot_experiment_curve(
    log: AccelerationLog, result: ExperimentCurve, path, *, envelope=None, title: str | None = None
):
    """Plot the raw and cleaned experiment curve, shift windows shaded.

    Parameters
    ----------
    log : AccelerationLog
        The raw run.
    result : ExperimentCurve
        The cleaned curve.
    path : str or os.PathLike
        Image file to write.
    envelope : carparam.stages.engine.WheelTorqueEnvelope, optional
        Drawn for comparison if given.
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
    """
    from carparam.io.figures import new_figure, save_figure

    fig = new_figure(figsize=(8, 5))
    ax = fig.subplots()
    for k, (a, b) in enumerate(result.shift_wheel_speed_ranges):
        if np.isfinite(a):
            ax.axvspan(a, max(b, a + 1e-3), color="0.85", label="shift window" if k == 0 else None)
    ax.plot(log.wheel_speed_rad_s, log.wheel_torque_nm, color="tab:red", lw=0.6, alpha=0.7, label="raw")
    ax.plot(result.wheel_speed, result.wheel_torque, color="k", lw=1.8, label="cleaned")
    if envelope is not None:
        ax.plot(
            envelope.wheel_speed,
            envelope.wheel_torque,
            "--",
            color="tab:blue",
            lw=1.2,
            label="engine-analysis envelope",
        )
    ax.set_xlabel("wheel speed [rad/s]")
    ax.set_ylabel("wheel torque [N m]")
    ax.set_title(
        title or f"Acceleration experiment: {result.n_shifts} shifts, {result.points_removed_total} samples removed"
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path, dpi=DEFAULTS["plot_dpi"])


# ----------------------------------------------------------------------------- stage


#: signals of the standing-start run (besides time)
STANDING_START_SIGNALS = ("vehicle_speed", "distance", "slip_ratio", "clutch_locked")
#: ... and those of its upshifts (:func:`standing_start_shifts`; the gear where the mapping has it)
STANDING_START_SHIFT_SIGNALS = ("wheel_speed", "wheel_torque", "clutch", "gear")
#: ... and those of its pitch transfer (:func:`standing_start_load_transfer`)
STANDING_START_LOAD_SIGNALS = ("driven_axle_load", "longitudinal_acceleration")


def _first_upshift_time(sig: dict, windows) -> float:
    """Time [s] the standing start's first upshift begins: the earliest of the clutch's first opening
    after the launch clutch's lock-up, the gear signal's first change and the first measured upshift's
    request (those the mapping has), else the run's end."""
    t = np.asarray(sig["time"], dtype=float)
    ends = [float(t[-1])]
    if "gear" in sig:
        g = np.asarray(sig["gear"], dtype=float)
        up = np.nonzero(g > g[0] + 0.5)[0]
        ends += [float(t[up[0]])] if up.size else []
    if windows:
        ends.append(float(windows[0][0]))
    if "clutch" in sig and "clutch_locked" in sig:
        locked = np.nonzero(np.asarray(sig["clutch_locked"], dtype=float) > 0.5)[0]
        if locked.size:
            opens = np.nonzero((np.asarray(sig["clutch"], dtype=float) < 0.99) & (t > t[locked[0]]))[0]
            ends += [float(t[opens[0]])] if opens.size else []
    return min(ends)


def standing_start_load_transfer(
    time_s,
    speed_m_s,
    driven_axle_load_n,
    acceleration_m_s2,
    launch_time_s: float,
    end_time_s: float,
    lockup_time_s: float | None = None,
    settle_s: float = 0.5,
) -> float:
    """Driven-axle load the car gains per unit of longitudinal acceleration [N/(m/s2) = kg].

    A least-squares fit ``Fz_r(t) - Fz_r(0) = k a(t) + c v(t)^2`` over the standing start's samples
    from ``settle_s`` [s] after the launch end ``launch_time_s`` [s] to ``end_time_s`` [s] (the first
    upshift), leaving out ``settle_s`` after the launch clutch's lock-up ``lockup_time_s`` [s]: the
    traction-limited first gear with the body's pitch settled (its transients after the launch's
    slip overshoot and the lock-up are not the quasi-static transfer). ``c v^2`` takes the downforce
    on the driven axle and the drag's pitch moment. ``k`` is ``m h / L`` with ``h`` the height the
    car's pitch transfer acts at (the CoG height of a rigid car).

    Raises
    ------
    StageError
        Fewer than 20 such samples, or an acceleration and speed that do not separate ``k`` from
        ``c`` (a singular fit).
    """
    t, v, fz, a = (np.asarray(x, dtype=float) for x in (time_s, speed_m_s, driven_axle_load_n, acceleration_m_s2))
    sel = (t >= launch_time_s + settle_s) & (t < end_time_s)
    if lockup_time_s is not None:
        sel &= ~((t >= lockup_time_s) & (t < lockup_time_s + settle_s))
    if int(sel.sum()) < 20:
        raise StageError(
            f"standing start: {int(sel.sum())} samples from {settle_s:g} s after the launch end "
            f"({launch_time_s:.3f} s) to the first upshift ({end_time_s:.3f} s) with the pitch settled; "
            "expected at least 20 to measure the driven axle's load transfer"
        )
    x = np.column_stack([a[sel], v[sel] ** 2])
    if np.linalg.matrix_rank(x) < 2:
        raise StageError(
            "standing start: the driven-axle load cannot be split into acceleration and speed terms "
            "(singular fit between the launch end and the first upshift)"
        )
    coef, *_ = np.linalg.lstsq(x, fz[sel] - fz[0], rcond=None)
    return float(coef[0])


def standing_start_slip(
    time_s,
    speed_m_s,
    slip,
    clutch,
    clutch_locked,
    launch_time_s: float,
    *,
    step_m_s: float = 0.5,
    torque_fraction=None,
    slip_target: float | None = None,
    full_torque: float = 0.99,
    upshift_windows=(),
):
    """The driven-wheel slip a standing start's traction control holds, against vehicle speed.

    The samples from the launch end (``launch_time_s``) on, outside the upshifts' interruptions (after
    the launch clutch's first lock-up, a clutch command below 0.999 is an upshift) and outside
    ``upshift_windows`` (``(start, end)`` times [s]: each upshift from its request to the drive's
    recovery, :func:`standing_start_shifts`, whose drive profile holds that part), binned by vehicle
    speed every ``step_m_s`` [m/s]; per bin its mean speed and the median slip, held within
    0.001..0.99. Returns ``(speed [m/s], slip [-])``, the speeds increasing.

    With ``torque_fraction`` (per sample, the wheel torque over the full-throttle traction curve at
    the wheel speed [-]) and ``slip_target`` (the traction control's slip target [-]): a bin whose
    median fraction is ``full_torque`` or more is one where the engine, not the traction control,
    limits the drive; the slip there is what the engine's torque needs at the car's wheel load, not
    a limit the controller holds, so the bin holds ``slip_target`` (the most the controller allows).
    """
    t, v, k, c, lk = (np.asarray(x, dtype=float) for x in (time_s, speed_m_s, slip, clutch, clutch_locked))
    frac = None if torque_fraction is None else np.asarray(torque_fraction, dtype=float)
    if (frac is None) != (slip_target is None):
        raise ValueError("standing_start_slip: torque_fraction and slip_target go together")
    locked = np.nonzero(lk > 0.5)[0]
    t_lock = t[locked[0]] if locked.size else np.inf
    sel = (t >= launch_time_s) & ((c >= 0.999) | (t < t_lock))
    for a, b in upshift_windows:
        sel &= (t < a) | (t > b)
    v, k = v[sel], k[sel]
    bins = np.floor(v / step_m_s)
    speeds, slips = [], []
    for b in np.unique(bins):
        m = bins == b
        speeds.append(float(v[m].mean()))
        held = float(np.median(k[m]))
        if frac is not None and float(np.median(frac[sel][m])) >= full_torque:
            held = float(slip_target)  # type: ignore[arg-type]  # given with torque_fraction
        slips.append(float(np.clip(held, 1e-3, 0.99)))
    return np.asarray(speeds), np.asarray(slips)


#: time step of the standing start's upshift drive profiles (:func:`standing_start_shifts`) [s]
SHIFT_PROFILE_STEP_S = 0.005


@dataclass(frozen=True)
class StandingStartShifts:
    """The upshifts of a standing start (:func:`standing_start_shifts`).

    Attributes
    ----------
    speed_m_s : numpy.ndarray
        Vehicle speed at each upshift's request (the last sample with the clutch closed) [m/s].
    loss_time_s : numpy.ndarray
        Equivalent time of full traction loss of each upshift, the traction control's recovery after
        the clutch closes included: ``integral of (1 - drive fraction) dt`` over its window [s].
    request_time_s, end_time_s : numpy.ndarray
        Each upshift's window: from its request to the drive's recovery [s].
    profile_time_s : numpy.ndarray, shape (n,)
        Time since the request, every :data:`SHIFT_PROFILE_STEP_S` up to the longest window [s].
    drive_fraction : numpy.ndarray, shape (n_upshifts, n)
        Per upshift, the car's acceleration over the acceleration it had before its request, at
        ``profile_time_s`` (1 after its window) [1].
    traction_limited : numpy.ndarray of bool
        Per upshift, whether the traction control, not the engine, held the drive before the request.
    """

    speed_m_s: np.ndarray
    loss_time_s: np.ndarray
    request_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    end_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    profile_time_s: np.ndarray = field(default_factory=lambda: np.zeros(1))
    drive_fraction: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))
    traction_limited: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


def _shift_requests(g: np.ndarray, c: np.ndarray, closed: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Sample of each gear increase and of its request (see :func:`standing_start_shifts`)."""
    changes = np.nonzero(np.diff(g) > 0.5)[0] + 1
    starts = []
    previous = 0
    for k in changes:
        between = np.arange(previous, k)
        before = between[closed[between]]
        if before.size:
            starts.append(int(before[-1]))
        else:
            starts.append(int(between[np.argmax(c[between])]) if between.size else int(k))
        previous = int(k)
    return changes, starts


def _recovered_at(t, ok: np.ndarray, k: int, stop: int, hold_s: float) -> int:
    """First sample from ``k`` on (before ``stop``) from which ``ok`` holds for ``hold_s``; else ``stop``."""
    for i in np.nonzero(ok[k:stop])[0]:
        held = (t[k:stop] >= t[k + i]) & (t[k:stop] <= t[k + i] + hold_s)
        if ok[k:stop][held].all() and t[k + i] + hold_s <= t[stop]:
            return int(k + i)
    return stop


def _spike_over(slip: np.ndarray, closed: np.ndarray, k: int, stop: int, calm: float) -> int:
    """First sample from ``k`` on (before ``stop``) after the re-engagement's slip spike: the clutch closed
    again and, where the slip rises above ``calm`` after that, back at ``calm`` or below."""
    shut = np.nonzero(closed[k:stop])[0]
    if not shut.size:
        return stop
    first = k + int(shut[0])
    above = np.nonzero(slip[first:stop] > calm)[0]
    if not above.size:
        return first
    back = np.nonzero(slip[first + int(above[0]) : stop] <= calm)[0]
    return first + int(above[0]) + int(back[0]) if back.size else stop


def standing_start_shifts(
    time_s,
    speed_m_s,
    wheel_speed_rad_s,
    wheel_torque_nm,
    gear,
    clutch,
    curve_wheel_speed,
    curve_wheel_torque,
    slip_ratio=None,
    *,
    recovered: float = 0.99,
    hold_s: float = 0.05,
    before_s: float = 0.05,
    slip_band: float = 0.005,
    traction_limit: float = 0.95,
) -> StandingStartShifts:
    """Where the car upshifts in its standing start and what each upshift costs, over time.

    An upshift is a sample where ``gear`` increases. It starts at the last sample before it, and
    after the previous upshift's gear change, with the clutch closed (``clutch >= 0.999``: the
    request), or where no sample between the two is closed (an upshift requested while the last one
    re-engages), at the clutch's largest engagement between them.

    The drive it interrupts, ``T_drive``: where the car drove at the full-throttle curve
    (``curve_wheel_speed`` [rad/s], ``curve_wheel_torque`` [N m]: the traction curve, no traction
    control) in the ``before_s`` before the request (median torque fraction ``recovered`` or more), that
    curve at the logged wheel speed; where the traction control held it below, the smaller of the
    curve and the median wheel torque of those samples (the torque the driven tyres' grip took). The
    upshift is traction-limited where that median fraction is below ``traction_limit``.
    The upshift ends at the first sample after the gear change with the clutch closed and (with
    ``slip_ratio``) the driven wheels' slip back within ``slip_band`` of its median before the request
    (the re-engagement's slip spike is over) from which the wheel torque stays at ``recovered`` of
    ``T_drive`` or above for ``hold_s`` (the traction control has let the drive back), or at the next
    upshift's request.

    Its drive fraction, from the request to that end, is the car's acceleration ``a`` (the gradient of
    ``speed_m_s``) over the acceleration it had before, ``a / a_0`` with ``a_0`` the median
    acceleration of the ``before_s`` before the request (negative while the car coasts; a hybrid's
    motor driving through the shift keeps it above 0): the wheel torque is not the force on the road
    while the re-engagement spins the driven wheels beyond the tyre's peak slip, the acceleration is.
    After an engine-limited upshift it ends at the new gear's lower acceleration (its fraction
    below 1), from where a model's own acceleration in that gear takes over. Its loss is ``integral
    of (1 - fraction) dt`` (trapezoid), in time of the acceleration before the request (for an
    engine-limited upshift the new gear's lower acceleration counted in).
    """
    t, v, w, T = (np.asarray(x, dtype=float) for x in (time_s, speed_m_s, wheel_speed_rad_s, wheel_torque_nm))
    g, c = np.asarray(gear, dtype=float), np.asarray(clutch, dtype=float)
    k_slip = None if slip_ratio is None else np.asarray(slip_ratio, dtype=float)
    full = np.interp(w, np.asarray(curve_wheel_speed, float), np.asarray(curve_wheel_torque, float))
    acc = np.gradient(v, t)
    closed = c >= 0.999
    changes, starts = _shift_requests(g, c, closed)
    speeds, losses, ends, profiles, held = [], [], [], [], []
    for n, (k, a) in enumerate(zip(changes, starts)):
        stop = starts[n + 1] if n + 1 < len(starts) else len(t) - 1
        pre = (t >= t[a] - before_s) & (t <= t[a]) & closed
        pre[a] = True
        pre_fraction = float(np.median(T[pre] / np.maximum(full[pre], 1e-9)))
        held.append(pre_fraction < traction_limit)
        limited = pre_fraction < recovered
        drive = np.minimum(full, float(np.median(T[pre]))) if limited else full
        ok = closed & (T >= recovered * drive)
        if k_slip is not None:
            ok[k : _spike_over(k_slip, closed, int(k), stop, float(np.median(k_slip[pre])) + slip_band)] = False
        b = _recovered_at(t, ok, int(k), stop, hold_s)
        sel = slice(a, b + 1)
        fraction = acc[sel] / max(float(np.median(acc[pre])), 1e-9)
        losses.append(float(np.trapezoid(1.0 - fraction, t[sel])))
        speeds.append(float(v[a]))
        ends.append(float(t[b]))
        profiles.append((t[sel] - t[a], fraction))
    grid, drive_fraction = _on_profile_grid(profiles)
    requests = t[np.asarray(starts, dtype=int)] if starts else np.zeros(0)
    return StandingStartShifts(
        np.asarray(speeds), np.asarray(losses), requests, np.asarray(ends), grid, drive_fraction, np.asarray(held, bool)
    )


def _on_profile_grid(profiles: list) -> tuple[np.ndarray, np.ndarray]:
    """``(time since the request, fraction)`` per upshift on one grid every :data:`SHIFT_PROFILE_STEP_S` up to
    the longest (1 after each one's end): the grid [s] and the fractions, shape (n_upshifts, n)."""
    longest = max((p[0][-1] for p in profiles), default=0.0)
    grid = np.arange(int(np.ceil(longest / SHIFT_PROFILE_STEP_S - 1e-9)) + 1) * SHIFT_PROFILE_STEP_S
    return grid, np.array([np.interp(grid, tau, f, right=1.0) for tau, f in profiles]).reshape(len(profiles), -1)


def shift_profile_parameters(shifts: StandingStartShifts, src: str) -> dict[str, ParameterValue]:
    """The drive profiles of every upshift of a standing start (:func:`standing_start_shifts`), traction-
    or engine-limited, as published: ``standing_start_shift_profile_time`` [s] (the grid, up to the last
    time any upshift's fraction is not 1, and one step more) and ``standing_start_shift_drive_fraction``
    [1] (one block per upshift, in upshift order); nothing where the run has no upshift."""
    if not len(shifts.speed_m_s):
        return {}
    tau = shifts.profile_time_s
    kept = np.nonzero(np.any(shifts.drive_fraction != 1.0, axis=0))[0]
    tau = tau[: min(int(kept[-1]) + 2 if kept.size else 1, tau.size)]
    P = ParameterValue
    return {
        "standing_start_shift_profile_time": P(
            [float(x) for x in tau],
            "s",
            "standing start: time since an upshift's request, grid of standing_start_shift_drive_fraction",
            src,
        ),
        "standing_start_shift_drive_fraction": P(
            [float(x) for x in shifts.drive_fraction[:, : tau.size].ravel()],
            "1",
            "standing start: per upshift, traction- or engine-limited (one block of "
            "len(standing_start_shift_profile_time) values each, in upshift order), the car's acceleration "
            "over the one before the request (1 after the recovery)",
            src,
        ),
    }


class AccelerationOptions(StageOptions):
    """``[options.acceleration]``: the run's start speed (an FMU input), the clean-up filter and the
    standing-start run (``standing_start``, ``launch_slip_target``, ``launch_slip_band``, ``launch_hold_s``)."""

    start_speed_m_s: float | None = Field(
        None,
        gt=0.0,
        description="vehicle speed at the start of the run [m/s] (the mapping's source option:start_speed_m_s)",
    )
    clutch_threshold: float = Field(DEFAULTS["clutch_threshold"], gt=0.0, le=1.0)
    margin_before_s: float = Field(DEFAULTS["margin_before_s"], ge=0.0)
    margin_after_s: float = Field(DEFAULTS["margin_after_s"], ge=0.0)
    start_transient_s: float = Field(DEFAULTS["start_transient_s"], ge=0.0)
    speed_step_rad_s: float = Field(DEFAULTS["speed_step_rad_s"], gt=0.0)
    n_points: int | None = Field(None, ge=2)
    standing_start: StrictBool = Field(
        False,
        description="run the experiment a second time from standstill (the mapping's option:standing_start "
        "source is 1 there) and publish the end of its launch (launch_time, launch_speed, launch_distance)",
    )
    launch_slip_target: float | None = Field(
        None,
        gt=0.0,
        lt=1.0,
        description="the car's traction-control slip target [1] (required with standing_start; the "
        "mapping may pass it to the FMU as option:launch_slip_target)",
    )
    launch_slip_band: float = Field(DEFAULTS["launch_slip_band"], ge=0.0)
    launch_hold_s: float = Field(DEFAULTS["launch_hold_s"], ge=0.0)

    @model_validator(mode="after")
    def _launch_target_given(self):
        if self.standing_start and self.launch_slip_target is None:
            raise ValueError(
                "standing_start = true needs launch_slip_target (the car's traction-control slip target, "
                "e.g. 0.08): the launch is over when the driven wheels are held at it"
            )
        return self

    _RUN_KEYS = ("start_speed_m_s", "standing_start", "launch_slip_target", "launch_slip_band", "launch_hold_s")

    def filter_options(self) -> dict:
        """Keywords of :func:`extract_wheel_torque_curve`."""
        return {k: v for k, v in self.model_dump().items() if k not in self._RUN_KEYS and v is not None}

    def run_options(self, *, standing_start: bool = False) -> dict:
        """Options the experiment mapping may read (``source = "option:<key>"``) in the main run
        (``standing_start`` 0) or the standing-start run (1)."""
        out: dict = {"standing_start": 1.0 if standing_start else 0.0}
        if self.start_speed_m_s is not None:
            out["start_speed_m_s"] = self.start_speed_m_s
        if self.launch_slip_target is not None:
            out["launch_slip_target"] = self.launch_slip_target
        return out


class AccelerationStage(Stage[AccelerationOptions]):
    """Straight-line acceleration FMU run, shift spikes removed by the clutch signal, cross-checked
    with the engine-map envelope of the same vehicle."""

    name = "acceleration"
    option_examples = OptionExamples(("clutch_threshold", "high"), ("start_speed_m_s", 0.0, "greater than 0"))
    description = "acceleration FMU -> cleaned wheel-torque curve, checked against the engine envelope"
    files = ("acceleration_fmu", "acceleration_mapping", "vehicle_xml", "vehicle_mapping", "tyre_front", "tyre_rear")
    experiments = ("acceleration",)
    # FMU parameters whose built-in start values the car keeps on purpose (no warning)
    experiment_specs = (ExperimentSpec("acceleration", optional=("keep_builtin",)),)
    reads_stage_results = True
    # the engine envelope it is compared with; a hybrid's motor completes it below the run's first speed
    vehicle_values = (*ENVELOPE_PARAMETERS, "hybrid.motor_max_torque", "hybrid.motor_max_power")
    Options = AccelerationOptions

    def run(self, inputs: StageInputs, options: AccelerationOptions) -> StageResult:
        from carparam.fmu.experiment import run_fmu_experiment
        from carparam.fmu.mapping import read_experiment_mapping
        from carparam.stages.engine import envelope_from_vehicle

        car = inputs.car
        envelope = envelope_from_vehicle(car.vehicle)
        mapping = read_experiment_mapping(inputs.file("acceleration_mapping"))
        signals = [s for s in ("wheel_speed", "wheel_torque", "clutch", "gear") if s in mapping.signals or s != "gear"]
        run = run_fmu_experiment(inputs, "acceleration", signals, options.run_options())
        fmu, sig = run.fmu, run.signals
        log = acceleration_log_from_signals(sig, {s: s for s in ["time", *signals]})
        curve = extract_wheel_torque_curve(log, **options.filter_options())
        cmp = compare_to_envelope(curve, envelope)
        losses = shift_loss_times(log, curve)
        src = f"acceleration experiment ({fmu.name}), shift windows removed by the clutch signal"
        launch_params: dict[str, ParameterValue] = {}
        standing: tuple[dict, LaunchEnd] | None = None  # the standing-start run's signals and launch end
        if options.standing_start:
            launch_params, standing = self._standing_start_parameters(
                inputs, options, mapping, fmu.name, curve, envelope, car
            )
        return self._result(sig, log, curve, envelope, cmp, losses, src, launch_params, standing)

    @classmethod
    def _standing_start_parameters(
        cls, inputs: StageInputs, options: AccelerationOptions, mapping, fmu_name: str, curve, envelope, car
    ) -> tuple[dict[str, ParameterValue], tuple[dict, LaunchEnd]]:
        """The standing-start run's parameters: its launch end, the launch clutch's lock-up, its upshifts
        (speeds, losses, drive profiles) and the slip its traction control holds outside them."""
        P = ParameterValue
        standing_signals, launch = cls._standing_start(inputs, options, mapping)
        lsrc = (
            f"acceleration experiment ({fmu_name}) from standstill (standing_start = 1): launch over when the "
            f"driven-wheel slip is held at the slip target {options.launch_slip_target:g} "
            f"(+-{options.launch_slip_band:g} for {options.launch_hold_s:g} s) or back under it after the "
            f"clutch locks ({launch.reason})"
        )
        params = {
            "launch_time": P(launch.time_s, "s", "standing start: time at which the launch is over", lsrc),
            "launch_speed": P(launch.speed_m_s, "m/s", "standing start: vehicle speed at the launch end", lsrc),
            "launch_distance": P(launch.distance_m, "m", "standing start: distance travelled by the launch end", lsrc),
        }
        locked = np.nonzero(np.asarray(standing_signals["clutch_locked"], float) > 0.5)[0]
        if locked.size:
            params["standing_start_lockup_speed"] = P(
                float(standing_signals["vehicle_speed"][locked[0]]),
                "m/s",
                "standing start: vehicle speed at the launch clutch's first lock-up",
                lsrc.split(":")[0] + ": the first sample with clutch_locked",
            )
        windows: list[tuple[float, float]] = []
        if all(x in standing_signals for x in STANDING_START_SHIFT_SIGNALS):
            shift_params, windows = cls._standing_start_shifts(standing_signals, curve, envelope, car, lsrc)
            params |= shift_params
        if all(x in standing_signals for x in STANDING_START_LOAD_SIGNALS):
            lockup = float(standing_signals["time"][locked[0]]) if locked.size else None
            params["standing_start_load_transfer"] = P(
                standing_start_load_transfer(
                    standing_signals["time"],
                    standing_signals["vehicle_speed"],
                    standing_signals["driven_axle_load"],
                    standing_signals["longitudinal_acceleration"],
                    launch.time_s,
                    _first_upshift_time(standing_signals, windows),
                    lockup,
                ),
                "kg",
                "standing start: driven-axle load gained per unit longitudinal acceleration (m h / L)",
                lsrc.split(":")[0] + ": least squares dFz_r = k ax + c v^2 in first gear, 0.5 s after the "
                "launch end and the lock-up left out",
            )
        if "clutch" in standing_signals:
            params |= cls._standing_start_slip(standing_signals, launch, curve, envelope, car, options, lsrc, windows)
        return params, (standing_signals, launch)

    @staticmethod
    def _result(sig, log, curve, envelope, cmp, losses, src: str, launch_params: dict, standing) -> StageResult:
        """The stage's result from the rolling run's curve and losses and the standing start's parameters."""
        import pandas as pd

        cmp_src = "comparison with the engine-map envelope of the same vehicle"
        P = ParameterValue
        return StageResult(
            "acceleration",
            parameters=launch_params
            | {
                "points_removed": P(
                    [int(n) for n in curve.points_removed_per_shift], "1", "samples removed per shift window", src
                ),
                "points_removed_total": P(
                    int(curve.points_removed_total), "1", "samples removed in all (shifts and start transient)", src
                ),
                "shift_loss_times": P(
                    [float(x) for x in losses],
                    "s",
                    "per upshift: time of full traction loss that costs the same speed, "
                    "integral of (1 - T / T_clean) over the shift window",
                    src,
                ),
                "shift_loss_time": P(
                    float(np.mean(losses)),
                    "s",
                    "mean of shift_loss_times: traction cut per upshift for a quasi-steady model",
                    src,
                ),
                "envelope_max_abs_relative_difference": P(
                    cmp.max_abs_relative_difference,
                    "1",
                    "largest |experiment - envelope| / envelope outside the shift windows",
                    cmp_src,
                ),
                "envelope_mean_relative_difference": P(
                    cmp.mean_relative_difference,
                    "1",
                    "signed mean (experiment - envelope) / envelope (> 0: above, e.g. a hybrid motor)",
                    cmp_src,
                ),
            },
            curves={
                "wheel_torque": Curve(
                    "wheel_speed",
                    curve.wheel_speed.tolist(),
                    "rad/s",
                    curve.wheel_torque.tolist(),
                    "N.m",
                    "driven-axle wheel torque, cleaned",
                    src,
                    x_description="wheel speed grid of the cleaned experiment curve",
                ),
            },
            tables={"log": Table(pd.DataFrame(sig), description="the run's semantic signals (SI)")},
            metrics={
                "max_abs_relative_difference": cmp.max_abs_relative_difference,
                "mean_relative_difference": cmp.mean_relative_difference,
                "n_compared": cmp.n_points,
            },
            detail=(log, curve, envelope, standing),
        )

    @classmethod
    def _standing_start_slip(cls, sig: dict, launch, curve, envelope, car, options, lsrc: str, windows) -> dict:
        """The slip the standing start's traction control holds against speed (:func:`standing_start_slip`)
        outside the upshifts' ``windows``; where the mapping has the upshifts' signals, the engine-limited
        bins at the slip target."""
        P = ParameterValue
        limited: dict[str, Any] = {}
        ssrc = lsrc.split(":")[0] + ": from the launch end on, clutch closed, median per 0.5 m/s of speed"
        if windows:
            ssrc += ", each upshift from its request to the drive's recovery left out"
        if all(x in sig for x in STANDING_START_SHIFT_SIGNALS):
            cw, ct = cls._full_traction_curve(curve, envelope, car)
            full = np.interp(np.asarray(sig["wheel_speed"], float), cw, ct)
            limited = dict(
                torque_fraction=np.asarray(sig["wheel_torque"], float) / np.maximum(full, 1e-9),
                slip_target=float(options.launch_slip_target),
            )
            ssrc += (
                f"; where the wheel torque is at the traction curve (the engine limits) the slip "
                f"target {options.launch_slip_target:g}"
            )
        sv, sk = standing_start_slip(
            sig["time"],
            sig["vehicle_speed"],
            sig["slip_ratio"],
            sig["clutch"],
            sig["clutch_locked"],
            launch.time_s,
            upshift_windows=windows,
            **limited,
        )
        return {
            "standing_start_slip_speed": P(
                sv.tolist(), "m/s", "standing start: vehicle speed of each driven-wheel slip bin", ssrc
            ),
            "standing_start_slip": P(
                sk.tolist(), "1", "standing start: driven-wheel slip the traction control holds", ssrc
            ),
        }

    @staticmethod
    def _full_traction_curve(curve, envelope, car) -> tuple[np.ndarray, np.ndarray]:
        """Wheel speed [rad/s] and full-throttle wheel torque [N m] of the traction curve the model
        reads: the cleaned curve, below its first speed the engine envelope (plus a hybrid's motor,
        as :func:`carparam.powertrain.traction.traction_curve`)."""
        t_m = float(car.vehicle.get("hybrid.motor_max_torque") or 0.0)
        p_m = float(car.vehicle.get("hybrid.motor_max_power") or 0.0)
        w_env, t_env = np.asarray(envelope.wheel_speed, float), np.asarray(envelope.wheel_torque, float)
        low = w_env < curve.wheel_speed[0]
        motor = np.minimum(t_m, p_m / np.maximum(w_env[low], 1e-9)) if t_m > 0 and p_m > 0 else 0.0
        cw = np.concatenate([w_env[low], curve.wheel_speed])
        ct = np.concatenate([t_env[low] + motor, curve.wheel_torque])
        return cw, ct

    @classmethod
    def _standing_start_shifts(
        cls, sig: dict, curve, envelope, car, lsrc: str
    ) -> tuple[dict[str, ParameterValue], list[tuple[float, float]]]:
        """The standing start's upshifts (:func:`standing_start_shifts`) against the traction curve the
        model reads (:meth:`_full_traction_curve`), and each one's window (request, recovery) [s]."""
        cw, ct = cls._full_traction_curve(curve, envelope, car)
        shifts = standing_start_shifts(
            sig["time"],
            sig["vehicle_speed"],
            sig["wheel_speed"],
            sig["wheel_torque"],
            sig["gear"],
            sig["clutch"],
            cw,
            ct,
            sig["slip_ratio"],
        )
        src = lsrc.split(":")[0] + ": upshifts where the gear signal changes, loss against the drive before the request"
        P = ParameterValue
        params = {
            "standing_start_shift_speed": P(
                [float(x) for x in shifts.speed_m_s],
                "m/s",
                "standing start: vehicle speed at each upshift's request",
                src,
            ),
            "standing_start_shift_loss_times": P(
                [float(x) for x in shifts.loss_time_s],
                "s",
                "standing start: per upshift, time of full traction loss that costs the same speed, the traction "
                "control's recovery included: integral of (1 - T / T_drive) from the request to the drive's recovery",
                src,
            ),
        }
        params |= shift_profile_parameters(shifts, src)
        windows = zip(shifts.request_time_s, shifts.end_time_s)
        return params, [(float(a), float(b)) for a, b in windows]

    @staticmethod
    def _standing_start(inputs: StageInputs, options: AccelerationOptions, mapping) -> tuple[dict, LaunchEnd]:
        """The second run, from standstill, and the end of its launch."""
        from carparam.fmu.experiment import run_fmu_experiment

        if not any(p.kind == "option" and p.key == "standing_start" for p in mapping.parameters.values()):
            raise StageError(
                f"{mapping.path}: [options.acceleration] standing_start = true, but no [parameters] entry has "
                'source "option:standing_start"; expected the FMU parameter that selects the standing start, '
                'e.g. standing_start = { source = "option:standing_start" } (0: rolling run, 1: from standstill)'
            )
        extra = [x for x in (*STANDING_START_SHIFT_SIGNALS, *STANDING_START_LOAD_SIGNALS) if x in mapping.signals]
        run = run_fmu_experiment(
            inputs, "acceleration", [*STANDING_START_SIGNALS, *extra], options.run_options(standing_start=True)
        )
        sig = run.signals
        launch = find_launch_end(
            sig["time"],
            sig["vehicle_speed"],
            sig["distance"],
            sig["slip_ratio"],
            sig["clutch_locked"],
            slip_target=float(options.launch_slip_target),  # type: ignore[arg-type]  # validated: set
            slip_band=options.launch_slip_band,
            hold_s=options.launch_hold_s,
        )
        return sig, launch

    def figures(self, result: StageResult, folder) -> list:
        from pathlib import Path

        log, curve, envelope, standing = result.detail
        out = [
            plot_experiment_curve(
                log,
                curve,
                Path(folder) / "experiment_curve.png",
                envelope=envelope,
                title="acceleration experiment, raw vs cleaned",
            )
        ]
        if standing is not None:
            sig, launch = standing
            out.append(
                plot_standing_start(sig["time"], sig["vehicle_speed"], launch, Path(folder) / "standing_start.png")
            )
        return out


STAGE = AccelerationStage()
