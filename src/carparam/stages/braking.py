"""Braking stage: maximum brake torque per axle.

From the thesis (sec. 4.2), per axle, both wheels::

    M_front = 2 * BB       * p_max * A_front * R_front * mu_front
    M_rear  = 2 * (1 - BB) * p_max * A_rear  * R_rear  * mu_rear

``BB`` is the brake bias as the front share (0..1) of the balance-bar force, ``p_max`` the line
pressure the whole pedal force would make on one master cylinder [Pa], ``A`` the total piston area
of one caliper (all pistons, both sides) [m^2] (each pad is clamped with p A / 2 and the disc has
two friction faces, so the friction force per disc is mu p A), ``R`` the effective radius [m] and
``mu`` the pad friction coefficient. Pressure and bias are driver inputs: run options, not XML.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydantic import Field

from carparam.errors import InputFileError
from carparam.results import ParameterValue, StageResult
from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions
from carparam.units import to_si

__all__ = ["BrakeAxle", "compute_braking_parameters", "BrakingOptions", "BrakingStage", "STAGE"]


@dataclass(frozen=True)
class BrakeAxle:
    """Brake hardware of one axle (per caliper / disc)."""

    piston_area_m2: float
    effective_radius_m: float
    pad_friction: float


def _positive(name, value, upper=None):
    if not (value > 0) or (upper is not None and value > upper):
        raise InputFileError(f"braking option {name} = {value!r}; expected > 0" + (f" and <= {upper}" if upper else ""))


def compute_braking_parameters(
    front: BrakeAxle, rear: BrakeAxle, *, max_pressure_pa: float, brake_bias_front: float
) -> StageResult:
    """Maximum brake torque front, rear and total [N m].

    Parameters
    ----------
    front, rear : BrakeAxle
        Brake hardware per axle.
    max_pressure_pa : float
        Maximum brake line pressure [Pa].
    brake_bias_front : float
        Front share of the brake balance, 0 < BB < 1 [-].
    """
    _positive("max_pressure_pa", max_pressure_pa)
    if not (0.0 < brake_bias_front < 1.0):
        raise InputFileError(
            f"braking option brake_bias_front = {brake_bias_front!r}; expected 0 < BB < 1 (front share, e.g. 0.6)"
        )
    for axle, b in (("front", front), ("rear", rear)):
        _positive(f"{axle} piston_area_m2", b.piston_area_m2)
        _positive(f"{axle} effective_radius_m", b.effective_radius_m)
        _positive(f"{axle} pad_friction", b.pad_friction, 2.0)
    mf = 2.0 * brake_bias_front * max_pressure_pa * front.piston_area_m2 * front.effective_radius_m * front.pad_friction
    mr = (
        2.0
        * (1.0 - brake_bias_front)
        * max_pressure_pa
        * rear.piston_area_m2
        * rear.effective_radius_m
        * rear.pad_friction
    )
    src = "2 BB p A R mu (thesis sec. 4.2)"
    P = ParameterValue
    return StageResult(
        "braking",
        {
            "max_brake_torque_front": P(mf, "N.m", "maximum brake torque, front axle (both wheels)", src),
            "max_brake_torque_rear": P(mr, "N.m", "maximum brake torque, rear axle (both wheels)", src),
            "max_brake_torque": P(mf + mr, "N.m", "maximum brake torque, whole car", src),
            "brake_bias_front": P(brake_bias_front, "1", "brake bias used (front share)", "run option"),
            "max_brake_pressure": P(max_pressure_pa, "Pa", "maximum line pressure used", "run option"),
        },
    )


class BrakingOptions(StageOptions):
    """``[options.braking]``: driver inputs of the DiL simulator (not in the vehicle XML)."""

    max_pressure_bar: float = Field(gt=0.0, description="maximum brake line pressure [bar], e.g. 120")
    brake_bias_front: float = Field(gt=0.0, lt=1.0, description="front share of the brake balance, e.g. 0.6")


class BrakingStage(Stage[BrakingOptions]):
    """Maximum brake torque per axle from the XML's brake system and the run's pressure and bias."""

    name = "braking"
    option_examples = OptionExamples(("max_pressure_bar", [120]), ("brake_bias_front", 1.5, "less than 1"))
    description = "vehicle XML brakes + pressure and bias -> maximum brake torque per axle"
    files = ("vehicle_xml", "vehicle_mapping")
    vehicle_values = tuple(
        f"{a}.{k}"
        for a in ("front", "rear")
        for k in ("brake_piston_area", "brake_effective_radius", "brake_pad_friction")
    )
    Options = BrakingOptions

    def run(self, inputs: StageInputs, options: BrakingOptions) -> StageResult:
        v = inputs.car.vehicle
        axles = {
            a: BrakeAxle(v[f"{a}.brake_piston_area"], v[f"{a}.brake_effective_radius"], v[f"{a}.brake_pad_friction"])
            for a in ("front", "rear")
        }
        return compute_braking_parameters(
            axles["front"],
            axles["rear"],
            max_pressure_pa=to_si(options.max_pressure_bar, "bar"),
            brake_bias_front=options.brake_bias_front,
        )


STAGE = BrakingStage()
