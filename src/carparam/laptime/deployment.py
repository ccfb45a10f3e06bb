"""A hybrid's energy budget on the QSS lap: the motor deploys by the car's rule until the budget is spent.

The rule is the reference vehicle's controller's (:class:`carparam.model.parameters.HybridMotor`):
inside the speed window and while the energy used since the start line is below the budget
``E_max``, the motor adds ``u min(T_max, P_max / w)`` at the driven wheels, ``u`` the driver's
throttle (times the traction control's factor), ``w`` the driven wheels' speed; then nothing until
the lap ends. The budget is counted at the wheels, ``E = integral T_m w dt``.

On the model's lap:

* Two envelopes: the workbook's model (its traction curve includes the motor) and the same model
  with the motor's torque ``min(T_max, P_max / w)`` (inside the window) taken off its traction curve
  (:func:`engine_only_model`).
* Energy of the segment from point ``i`` to ``i+1`` (:func:`motor_segment_energy_j`):
  ``dE_i = thr_i T_m(w_i) w_i dt_i`` with ``thr_i`` the throttle of the drive the lap needs there
  (:func:`part_load_throttle`: from ``u_i``, the drive force over the traction curve's force at the
  lap's ``(v, ax, ay)``, the model's ``power_usage``, and the engine's closed-throttle drag),
  ``w_i = v_i (1 + kappa_i) / R_e`` and ``dt_i`` the segment's time.
* The lap (:func:`deploy_lap`): the QSS lap with the motor everywhere; where its energy from the
  start line stays within the budget that is the lap. Else the motor is switched off from the first
  point ``k`` where the energy used before it reaches ``E_max`` (``sum_{j<k} dE_j >= E_max``, the
  controller's test at each step) and the lap is run again on the motor's envelope before ``k``
  and the engine's from ``k`` on (one QSS forward/backward pass on both); the energy is
  integrated again along that lap and ``k`` moved until it repeats (the lap before ``k`` changes only
  where a braking zone reaches back across it, so this settles in a few passes).

A budget of 0 is the motor-less car; a budget larger than the lap uses is the lap without a budget.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from carparam.errors import StageError
from carparam.laptime.qss import LapResult, LapTables, simulate_on_tables
from carparam.laptime.track import Track
from carparam.model.vehicle import DoubleTrackModel

__all__ = [
    "DeployedLap",
    "engine_only_model",
    "motor_segment_energy_j",
    "part_load_throttle",
    "motor_energy_on_lap",
    "deploy_lap",
    "budgeted_lap",
]

_MAX_PASSES = 30


@dataclass(frozen=True)
class DeployedLap:
    """A QSS lap under an energy budget (SI).

    Attributes
    ----------
    lap : LapResult
    energy_used_j : float
        Motor energy used on the lap, counted at the wheels [J].
    energy_max_j : float
        The budget [J].
    spent_at_m : float or None
        Distance from the start line where the budget ran out [m]; None where it lasted the lap.
    passes : int
        QSS laps run to settle the point where the budget runs out.
    """

    lap: LapResult
    energy_used_j: float
    energy_max_j: float
    spent_at_m: float | None
    passes: int


def engine_only_model(model: DoubleTrackModel) -> DoubleTrackModel:
    """``model`` without its motor: the motor's full-throttle torque taken off the traction curve.

    The curve is resampled on its own wheel speeds plus the motor's corner ``P_max / T_max`` and the
    window's edges (vehicle speed over the rolling radius), so the difference is exact at its kinks.
    """
    p = model.params
    motor = p.motor
    if motor is None:
        raise StageError("engine_only_model: the model has no motor (the workbook's engine stage has no motor_* keys)")
    r = p.rolling_radius_rear_m
    w0 = np.asarray(p.traction_wheel_speed_rad_s, float)
    extra = [motor.max_power_w / motor.max_torque_nm, motor.speed_min_m_s / r, motor.speed_max_m_s / r]
    eps = 1e-9 * max(float(w0[-1]), 1.0)
    edges = [x for e in extra for x in (e - eps, e + eps) if w0[0] < x < w0[-1]]
    w = np.unique(np.concatenate([w0, edges]))
    t = np.interp(w, w0, np.asarray(p.traction_wheel_torque_nm, float)) - motor.torque_nm(w, w * r)
    params = replace(p, traction_wheel_speed_rad_s=w, traction_wheel_torque_nm=np.maximum(t, 0.0), motor=None)
    return DoubleTrackModel(params, model.options, brake_pressure_pa=model.brake_pressure_pa)


def motor_segment_energy_j(model: DoubleTrackModel, lap: LapResult) -> np.ndarray:
    """Energy the motor uses from each point to the next on ``lap`` were it deploying there [J] (track order)."""
    p = model.params
    if p.motor is None:
        return np.zeros(len(lap.s_m))
    v = lap.speed_m_s
    st = model.state(v, lap.ax_m_s2, lap.ay_m_s2)
    u = np.clip(np.nan_to_num(st.power_usage), 0.0, 1.0)
    w = v * (1.0 + np.asarray(st.drive_slip_ratio, float)) / p.rolling_radius_rear_m
    dt = np.diff(np.append(lap.time_s, lap.lap_time_s))
    return part_load_throttle(model, u, w) * p.motor.torque_nm(w, v) * w * dt


def part_load_throttle(model: DoubleTrackModel, usage, wheel_speed_rad_s) -> np.ndarray:
    """The driver's throttle for a drive of ``usage`` x the traction curve's torque at ``wheel_speed_rad_s`` [-].

    The engine's torque is linear in throttle from its closed-throttle drag ``T_0(w)`` (< 0) to full
    load, the motor's ``thr T_m(w)``: a drive ``u T_c(w)`` (``T_c`` the traction curve, engine and motor
    at full load) needs ``thr = (u T_c - T_0) / (T_c - T_0)``; 0 where the car does not drive. Without
    the drag curve (``T_0 = 0``) that is ``u``.
    """
    p = model.params
    assert p.motor is not None
    u = np.asarray(usage, dtype=float)
    w = np.asarray(wheel_speed_rad_s, dtype=float)
    t_c = np.interp(w, p.traction_wheel_speed_rad_s, p.traction_wheel_torque_nm)
    t_0 = np.minimum(p.motor.drag_torque_nm(w), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        thr = np.where(t_c - t_0 > 0, (u * t_c - t_0) / (t_c - t_0), u)
    return np.where(u > 0, np.clip(thr, 0.0, 1.0), 0.0)


def motor_energy_on_lap(model: DoubleTrackModel, lap: LapResult) -> tuple[float, float | None]:
    """Motor energy used on ``lap`` under the model's budget [J] and where the budget ran out [m] (None: it lasted).

    The deployment rule applied along the lap's speeds from the start line: the segments before the
    first point where the energy used reaches the budget (the point :func:`deploy_lap` switched at).
    """
    motor = model.params.motor
    if motor is None:
        raise StageError("motor_energy_on_lap: the model has no motor")
    energy = motor_segment_energy_j(model, lap)
    k = _spent_index(energy, motor.energy_max_j)
    if k is None:
        return float(np.sum(energy)), None
    return float(np.sum(energy[:k])), float(lap.s_m[k])


def _spent_index(segment_j: np.ndarray, budget_j: float) -> int | None:
    """First point at which the energy used before it reaches the budget (None: never)."""
    before = np.concatenate([[0.0], np.cumsum(segment_j)[:-1]])
    hit = np.nonzero(before >= budget_j)[0]
    return int(hit[0]) if hit.size else None


def deploy_lap(
    tables_motor: LapTables,
    tables_engine: LapTables,
    track: Track,
    budget_j: float,
    segment_energy: Callable[[LapResult], np.ndarray],
    *,
    sectors_m=None,
    shift_speed_m_s=None,
    standing_start: bool = False,
    upshifts=None,
) -> DeployedLap:
    """The QSS lap of ``track`` with the motor's envelope until ``budget_j`` is spent (module docstring).

    Parameters
    ----------
    tables_motor, tables_engine : LapTables
        Envelope tables with the motor deploying and without it.
    budget_j : float
        Energy budget per lap [J] (>= 0).
    segment_energy : callable
        ``LapResult -> ndarray``: the energy the motor would use from each point to the next on that
        lap [J] (:func:`motor_segment_energy_j` of the motor's model).
    sectors_m, shift_speed_m_s, standing_start, upshifts
        As :func:`carparam.laptime.qss.simulate_lap`'s.
    """
    if not (np.isfinite(budget_j) and budget_j >= 0):
        raise StageError(f"motor energy budget {budget_j!r} J; expected a finite budget >= 0 J")
    n = len(track.s_m)
    tables = [tables_motor, tables_engine]

    def run(k: int) -> LapResult:
        which = (np.arange(n) >= k).astype(int)
        return simulate_on_tables(
            tables,
            which,
            track,
            sectors_m=sectors_m,
            shift_speed_m_s=shift_speed_m_s,
            standing_start=standing_start,
            upshifts=upshifts,
        )

    lap = run(n)
    energy = segment_energy(lap)
    k = _spent_index(energy, budget_j)
    if k is None:
        return DeployedLap(lap, float(np.sum(energy)), float(budget_j), None, 1)
    passes, seen = 1, [k]
    while True:
        lap = run(k)
        energy = segment_energy(lap)
        passes += 1
        hit = _spent_index(energy, budget_j)
        k_new = n if hit is None else hit
        if k_new == k:
            break
        if k_new in seen:  # a cycle: the earliest of its points keeps the energy within the budget
            k = min(seen[seen.index(k_new) :])
            lap = run(k)
            energy = segment_energy(lap)
            break
        if passes >= _MAX_PASSES:
            raise StageError(
                f"{track.name}: the point where the motor's budget runs out did not settle in {_MAX_PASSES} laps "
                f"(last two: s = {track.s_m[min(k, n - 1)]:.1f} m, {track.s_m[min(k_new, n - 1)]:.1f} m)"
            )
        seen.append(k_new)
        k = k_new
    used = float(np.sum(energy[:k]))
    return DeployedLap(lap, used, float(budget_j), float(track.s_m[k]) if k < n else None, passes)


def budgeted_lap(
    model: DoubleTrackModel, envelope, track: Track, *, n_speeds: int, n_directions: int, **lap_options
) -> DeployedLap | None:
    """The lap of a model with a motor under its budget (``envelope``: the model's own); None without a motor.

    The engine-only envelope is built on the same grid (``n_speeds``, ``n_directions``);
    ``lap_options`` as :func:`deploy_lap`'s.
    """
    from carparam.model import build_envelope

    motor = model.params.motor
    if motor is None:
        return None
    engine = build_envelope(engine_only_model(model), n_speeds=n_speeds, n_directions=n_directions)
    return deploy_lap(
        LapTables.from_envelope(envelope),
        LapTables.from_envelope(engine),
        track,
        motor.energy_max_j,
        lambda lap: motor_segment_energy_j(model, lap),
        **lap_options,
    )
