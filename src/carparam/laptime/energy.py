"""Energy of a lap: traction work at the wheels, the engine's share, braking; fuel where a map exists.

At each lap point the model's state at the lap's (v, ax, ay) gives the axle tyre forces.

* Traction work at the wheels ``W_t = sum Fx_rear ds`` over the driving points (the driven tyres'
  force at the contact; a point drives where the front tyres carry no braking force, constant-speed
  cruising against drag included).
* Driveline output ``W_d = sum (Fx_rear + m_rot,driven ax + F_roll,rear) ds``: what the wheel hubs
  receive, the tyre force plus what spins up the driven wheels and the engine (their inertia torque
  comes from the engine) and the driven wheels' rolling-resistance moment, as the model balances it.
* Engine energy ``W_e = W_d / eta`` with ``eta`` the workbook's drivetrain efficiency (the engine
  stage's ``drivetrain_efficiency``, the factor its wheel-torque curve carries); not given where the
  workbook has none.
* Braking work ``W_b = -sum (Fx_front + Fx_rear) ds`` over the braking points.

* A hybrid's motor (the workbook's engine-stage ``motor_*`` keys): the energy it used on the lap
  under its budget, counted at the wheels, and where the budget ran out
  (:func:`carparam.laptime.deployment.motor_energy_on_lap`).

Fuel per lap needs a fuel-consumption map (fuel flow over engine speed and torque); the workbook's
stages publish none today, so the summary says so and gives no fuel figure.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from carparam.laptime.qss import LapResult
from carparam.model.vehicle import DoubleTrackModel

__all__ = ["LapEnergy", "lap_energy", "workbook_drivetrain_efficiency", "NO_FUEL_MAP"]

NO_FUEL_MAP = (
    "fuel per lap not computed: the workbook has no fuel-consumption map (fuel flow over engine speed and torque)"
)


@dataclass(frozen=True)
class LapEnergy:
    """Energy per lap (SI).

    Attributes
    ----------
    traction_work_j : float
        Driven tyres' force times distance while driving [J].
    driveline_work_j : float
        Work delivered to the driven wheel hubs [J].
    engine_energy_j : float or None
        Driveline work over the drivetrain efficiency [J]; None without an efficiency.
    braking_work_j : float
        Tyre braking force times distance [J].
    drivetrain_efficiency : float or None
        [-].
    fuel_note : str
        Why no fuel figure is given.
    motor_energy_j, motor_energy_max_j : float or None
        A hybrid motor's energy used on the lap and its budget [J]; None without a motor.
    motor_spent_at_m : float or None
        Distance from the start line where the motor's budget ran out [m]; None where it lasted
        (or without a motor).
    """

    traction_work_j: float
    driveline_work_j: float
    engine_energy_j: float | None
    braking_work_j: float
    drivetrain_efficiency: float | None
    fuel_note: str = NO_FUEL_MAP
    motor_energy_j: float | None = None
    motor_energy_max_j: float | None = None
    motor_spent_at_m: float | None = None


def workbook_drivetrain_efficiency(folder: str | os.PathLike) -> float | None:
    """The engine stage's ``drivetrain_efficiency`` in ``parameters.json`` of ``folder`` [-], or None."""
    try:
        doc = json.loads((Path(folder) / "parameters.json").read_text())
        entry = doc["stages"]["engine"]["drivetrain_efficiency"]
    except (OSError, KeyError, TypeError, ValueError):
        return None
    value = float(entry["value"] if isinstance(entry, dict) else entry)
    return value if 0.0 < value <= 1.0 else None


def lap_energy(model: DoubleTrackModel, lap: LapResult, *, drivetrain_efficiency: float | None = None) -> LapEnergy:
    """Energy of ``lap`` driven by ``model`` (see the module docstring)."""
    v, ax, ay = lap.speed_m_s, lap.ax_m_s2, lap.ay_m_s2
    st = model.state(v, ax, ay)
    ds = np.diff(np.append(lap.s_m, lap.s_m[0] + lap.s_m[-1] + (lap.s_m[1] - lap.s_m[0])))
    drive = st.fx_front_n >= 0.0  # the model brakes on both axles: no front braking force means driving
    fx_rear = np.where(drive, np.maximum(st.fx_rear_n, 0.0), 0.0)
    m_spin = model.rotating_mass(v, True) - model.rotating_mass(v, False, driven=False)
    _, roll_rear = model.rolling_resistance_n(v, st.fz)
    hub = np.where(drive, fx_rear + m_spin * ax + roll_rear, 0.0)
    brake = np.where(drive, 0.0, -np.minimum(st.fx_front_n + st.fx_rear_n, 0.0))
    w_t = float(np.sum(fx_rear * ds))
    w_d = float(np.sum(hub * ds))
    eta = drivetrain_efficiency
    if model.params.motor is None:
        return LapEnergy(w_t, w_d, None if eta is None else w_d / eta, float(np.sum(brake * ds)), eta)
    from carparam.laptime.deployment import motor_energy_on_lap

    used, spent = motor_energy_on_lap(model, lap)
    return LapEnergy(
        w_t,
        w_d,
        None if eta is None else w_d / eta,
        float(np.sum(brake * ds)),
        eta,
        motor_energy_j=used,
        motor_energy_max_j=model.params.motor.energy_max_j,
        motor_spent_at_m=spent,
    )
