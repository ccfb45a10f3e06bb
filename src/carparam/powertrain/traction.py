"""The workbook's traction curve: wheel torque over wheel speed from the method the vehicle picks.

``powertrain.method`` (vehicle XML / overrides) is ``engine`` (the engine-map envelope of the
``engine`` stage) or ``experiment`` (the cleaned curve of the ``acceleration`` stage, completed
below its first speed by the envelope: the run starts at speed). For a hybrid (``hybrid.motor_max_torque``
and ``hybrid.motor_max_power`` > 0) that completion adds the motor, ``min(T_m, P_m / w)`` at the
wheels, as the experiment's own curve has it above its first speed.

The ``traction`` stage publishes the curve (``method``, ``wheel_torque`` over ``wheel_speed``) like
any other result: the workbook's ``traction`` sheet (columns, :attr:`TractionStage.workbook_columns`),
``parameters.json`` and the stages that fill the simplified model from their upstream results.
"""

from __future__ import annotations

from carparam.errors import StageError
from carparam.results import Curve, ParameterValue, StageResult
from carparam.stage import Stage, StageInputs

__all__ = ["METHODS", "STAGE", "TractionStage", "traction_curve"]

#: the experiment whose cleaned curve the ``experiment`` method takes
EXPERIMENT = "acceleration"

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


class TractionStage(Stage):
    """The traction curve ``powertrain.method`` picks, from the engine and acceleration stages."""

    name = "traction"
    description = "engine envelope or cleaned acceleration curve (powertrain.method) -> traction curve"
    upstream = ("engine",)
    publishes = ("method", "wheel_speed", "wheel_torque")
    #: the method, and a hybrid's motor limits (they complete the experiment's curve below its first
    #: speed); all optional in the XML
    vehicle_values = ("powertrain.method", "hybrid.motor_max_torque", "hybrid.motor_max_power")
    workbook_columns = True

    def upstream_for(self, car) -> tuple:
        """The engine stage, and the acceleration stage where the car has its experiment."""
        return super().upstream_for(car) + ((EXPERIMENT,) if EXPERIMENT in car.experiments else ())

    def run(self, inputs: StageInputs, options) -> StageResult:
        v = inputs.car.vehicle
        method = v.get("powertrain.method") or "engine"
        acc = inputs.upstream.get(EXPERIMENT)
        sheet = traction_curve(
            method,
            inputs.upstream["engine"].result,
            acc.result if acc else None,
            motor_max_torque_nm=float(v.get("hybrid.motor_max_torque") or 0.0),
            motor_max_power_w=float(v.get("hybrid.motor_max_power") or 0.0),
        )
        source = (
            "engine stage: wheel-torque envelope"
            if method == "engine"
            else "acceleration stage: cleaned curve; below its first speed the engine envelope (+ hybrid motor)"
        )
        return StageResult(
            self.name,
            {
                "method": ParameterValue(
                    method, "", "the curve powertrain.method picks (engine or experiment)", "vehicle"
                )
            },
            curves={
                "wheel_torque": Curve(
                    "wheel_speed",
                    sheet["wheel_speed [rad/s]"],
                    "rad/s",
                    sheet["wheel_torque [N.m]"],
                    "N.m",
                    "driven-axle wheel torque at full throttle",
                    source,
                    x_description="driven-axle wheel speed",
                )
            },
        )


STAGE = TractionStage()
