"""The workbook's traction curve: wheel torque over wheel speed from the method the vehicle picks.

``powertrain.method`` (vehicle XML / overrides) is ``engine`` (the engine-map envelope of the
``engine`` stage) or ``experiment`` (the cleaned curve of the ``acceleration`` stage, completed
below its first speed by the envelope: the run starts at speed). For a hybrid (``hybrid.motor_max_torque``
and ``hybrid.motor_max_power`` > 0) that completion adds the motor, ``min(T_m, P_m / w)`` at the
wheels, as the experiment's own curve has it above its first speed.
"""

from __future__ import annotations

from carparam.errors import StageError
from carparam.results import StageResult

__all__ = ["METHODS", "traction_curve"]

METHODS = ("engine", "experiment")


def traction_curve(
    method: str,
    engine: StageResult,
    acceleration: StageResult | None = None,
    *,
    motor_max_torque_nm: float = 0.0,
    motor_max_power_w: float = 0.0,
) -> dict:
    """The traction sheet's columns.

    Parameters
    ----------
    method : {"engine", "experiment"}
        Which curve (``powertrain.method``).
    engine : StageResult
        The engine stage (curve ``wheel_torque`` over ``wheel_speed``).
    acceleration : StageResult, optional
        The acceleration stage (needed for ``experiment``).
    motor_max_torque_nm, motor_max_power_w : float
        A hybrid's driven-axle motor (vehicle ``hybrid.*``, at the wheels) [N m], [W]: added to the
        envelope where it completes the experiment's curve below its first speed (0: none).

    Returns
    -------
    dict
        ``{"method": [method, None, ...], "wheel_speed [rad/s]": [...], "wheel_torque [N.m]": [...]}``.

    Raises
    ------
    StageError
        An unknown method, or ``experiment`` without an acceleration result.
    """
    if method not in METHODS:
        raise StageError(f"powertrain.method = {method!r}; expected 'engine' or 'experiment'")
    env_w, env_t = list(engine.value("wheel_speed")), list(engine.value("wheel_torque"))
    if method == "engine":
        w, t = env_w, env_t
    else:
        if acceleration is None:
            raise StageError("powertrain.method = 'experiment' but the car has no [experiments.acceleration]")
        exp_w, exp_t = list(acceleration.value("wheel_speed")), list(acceleration.value("wheel_torque"))
        hybrid = motor_max_torque_nm > 0 and motor_max_power_w > 0

        def motor(w):
            return min(motor_max_torque_nm, motor_max_power_w / w) if hybrid and w > 0 else 0.0

        low = [(a, b + motor(a)) for a, b in zip(env_w, env_t) if a < exp_w[0]]
        w = [p[0] for p in low] + exp_w
        t = [p[1] for p in low] + exp_t
    return {"method": [method] + [None] * (len(w) - 1), "wheel_speed [rad/s]": w, "wheel_torque [N.m]": t}
