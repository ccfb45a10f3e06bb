"""Every workbook parameter the simplified model reads, in one table.

Each row: the stage of ``parameters.json``, the key, the accepted unit(s), the car.toml experiment
(or input) that produces it and the names it had before the key unification ("axle last, units
never in keys"). :func:`carparam.model.parameters.parse_model_parameters` reads exactly these rows;
a missing row raises one :class:`~carparam.errors.StageError` that lists every missing key with the
experiment that produces it, a wrong unit the same.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ModelKey", "MODEL_KEYS", "model_key"]


@dataclass(frozen=True)
class ModelKey:
    """One workbook parameter the model reads.

    Parameters
    ----------
    stage, key : str
        Where it sits: ``parameters.json`` ``stages[stage][key]``.
    units : tuple of str
        Accepted units (the first is the SI unit the model uses). A unit outside this tuple is an
        error, never a conversion.
    experiment : str
        What produces it (the car.toml experiment or input), for the error message.
    aliases : tuple of str
        Older names of the same key (accepted where the new one is absent).
    required : bool
        False where the model can do without it (its absence is recorded in the model's
        assumptions).
    kind : str
        ``"number"``, ``"curve"`` (a list of numbers), ``"polynomial"`` (coefficients with a basis)
        or ``"text"``.
    only_for : str
        Non-empty where the stage publishes the key for some cars only (``"a car with a motor"``):
        a mapping cannot take it as a ``source`` for every car, so no FMU parameter is matched to it
        (the scaffold's suggestions, the built-in-value warnings of ``carparam check``).
    """

    stage: str
    key: str
    units: tuple
    experiment: str
    aliases: tuple = ()
    required: bool = True
    kind: str = "number"
    only_for: str = ""


_STATIC = "[experiments.static] (static.fmu)"
_MOTOR = "a car with a motor (hybrid.motor_max_torque and hybrid.motor_max_power > 0)"
_TYRE = "tyre stage (.tir files of the vehicle XML at the static wheel loads)"
_BRAKE = "braking stage (vehicle XML brakes + [options.braking])"
_ENGINE = "engine stage (vehicle XML engine map and gears)"
_SUSP = "[experiments.suspension_{axle}] (suspension sweep)"
_SUSP_XML = "suspension stage (vehicle XML {axle} springs and anti-roll bar)"
_TRACTION = "traction curve of the workbook (engine stage or [experiments.acceleration], by powertrain.method)"


def _static() -> list[ModelKey]:
    rows = [
        ("total_mass", ("kg",)),
        ("yaw_inertia", ("kg.m2",)),
        ("wheelbase", ("m",)),
        ("cog_x", ("m",)),
        ("cog_height", ("m",)),
    ]
    for axle in ("front", "rear"):
        rows += [
            (f"track_{axle}", ("m",)),
            (f"wheel_load_{axle}", ("N",)),
            (f"ride_height_{axle}", ("m",)),
            (f"rolling_radius_{axle}", ("m",)),
            (f"loaded_radius_{axle}", ("m",)),
        ]
    out = [ModelKey("static", k, u, _STATIC) for k, u in rows]
    optional = (
        ("wheel_spin_inertia_{}", "kg.m2", "static stage (vehicle XML {}.wheel_spin_inertia, per wheel)"),
        ("ride_height_x_{}", "m", "static stage (vehicle XML chassis.ride_height_{}_x, behind the front axle)"),
    )
    out += [
        ModelKey("static", key.format(axle), (unit,), text.format(axle), required=False)
        for key, unit, text in optional
        for axle in ("front", "rear")
    ]
    return out


def _tyre() -> list[ModelKey]:
    out = []
    for axle in ("front", "rear"):
        for ch in ("fx", "fy"):
            b_unit = ("1/rad",) if ch == "fy" else ("1",)
            for coef, units in (("B", b_unit), ("C", ("1",)), ("E", ("1",)), ("D0", ("1",)), ("D1", ("1",))):
                out.append(ModelKey("tyre", f"{ch}_{coef}_{axle}", units, _TYRE, aliases=(f"{axle}_{ch}_{coef}",)))
        out.append(ModelKey("tyre", f"fy_B1_{axle}", ("1/rad",), _TYRE + ": load sensitivity of B", required=False))
        out.append(ModelKey("tyre", f"fx_B1_{axle}", ("1",), _TYRE + ": load sensitivity of B", required=False))
        out.append(ModelKey("tyre", f"wheel_load_{axle}", ("N",), _TYRE, aliases=(f"{axle}_wheel_load_n",)))
        out.append(ModelKey("tyre", f"vertical_stiffness_{axle}", ("N/m",), _TYRE, required=False))
        out.append(ModelKey("tyre", f"unloaded_radius_{axle}", ("m",), _TYRE, aliases=(f"{axle}_unloaded_radius_m",)))
        out.append(ModelKey("tyre", f"loaded_radius_{axle}", ("m",), _TYRE, aliases=(f"{axle}_loaded_radius_m",)))
        for coef in ("qsy1", "qsy3", "qsy4"):
            out.append(
                ModelKey(
                    "tyre",
                    f"rolling_resistance_{coef}_{axle}",
                    ("1",),
                    _TYRE + ": .tir rolling resistance",
                    required=False,
                )
            )
        out.append(
            ModelKey("tyre", f"longitudinal_reference_speed_{axle}", ("m/s",), _TYRE + ": .tir LONGVL", required=False)
        )
    for key in ("drive_limit_slip_cap_rear", "drive_limit_lateral_usage_rear", "drive_limit_share_rear"):
        out.append(ModelKey("tyre", key, ("1",), _TYRE + ": MF5.2 combined drive limit", required=False, kind="curve"))
    return out


def _braking() -> list[ModelKey]:
    return [
        ModelKey("braking", "max_brake_torque_front", ("N.m",), _BRAKE),
        ModelKey("braking", "max_brake_torque_rear", ("N.m",), _BRAKE),
        ModelKey("braking", "max_brake_pressure", ("Pa",), _BRAKE),
    ]


def _powertrain() -> list[ModelKey]:
    return (
        [
            ModelKey("traction", "wheel_speed", ("rad/s",), _TRACTION, kind="curve"),
            ModelKey("traction", "wheel_torque", ("N.m",), _TRACTION, kind="curve"),
            ModelKey("engine", "shift_wheel_speed", ("rad/s",), _ENGINE, kind="curve"),
            ModelKey("engine", "engine_inertia", ("kg.m2",), _ENGINE + ": engine.inertia", required=False),
            ModelKey(
                "engine", "gear_ratios", ("1",), _ENGINE + ": drivetrain.gear_ratios", required=False, kind="curve"
            ),
            ModelKey("engine", "final_drive", ("1",), _ENGINE + ": drivetrain.final_drive", required=False),
            ModelKey("engine", "primary_ratio", ("1",), _ENGINE + ": drivetrain.primary_ratio", required=False),
            ModelKey("engine", "shift_time", ("s",), _ENGINE + ": drivetrain.shift_time", required=False),
            ModelKey(
                "engine",
                "motor_max_torque",
                ("N.m",),
                _ENGINE + ": hybrid.motor_max_torque",
                required=False,
                only_for=_MOTOR,
            ),
            ModelKey(
                "engine",
                "motor_max_power",
                ("W",),
                _ENGINE + ": hybrid.motor_max_power",
                required=False,
                only_for=_MOTOR,
            ),
            ModelKey(
                "engine",
                "motor_energy_max",
                ("J",),
                _ENGINE + ": hybrid.motor_energy_max",
                required=False,
                only_for=_MOTOR,
            ),
            ModelKey(
                "engine",
                "motor_speed_min",
                ("m/s",),
                _ENGINE + ": hybrid.motor_speed_min",
                required=False,
                only_for=_MOTOR,
            ),
            ModelKey(
                "engine",
                "motor_speed_max",
                ("m/s",),
                _ENGINE + ": hybrid.motor_speed_max",
                required=False,
                only_for=_MOTOR,
            ),
            ModelKey(
                "engine", "wheel_speed", ("rad/s",), _ENGINE + ": traction envelope", required=False, kind="curve"
            ),
            ModelKey(
                "engine",
                "closed_throttle_wheel_torque",
                ("N.m",),
                _ENGINE + ": engine map at throttle 0 (a hybrid's)",
                required=False,
                kind="curve",
            ),
            ModelKey(
                "acceleration",
                "shift_loss_time",
                ("s",),
                "[experiments.acceleration] (acceleration stage: equivalent traction loss per upshift)",
                required=False,
            ),
            ModelKey(
                "acceleration",
                "standing_start_load_transfer",
                ("kg",),
                "[experiments.acceleration] with [options.acceleration] standing_start and the driven axle's "
                "load among its signals (acceleration stage: driven-axle load per longitudinal acceleration)",
                required=False,
            ),
            ModelKey(
                "acceleration",
                "standing_start_lockup_speed",
                ("m/s",),
                "[experiments.acceleration] with [options.acceleration] standing_start (acceleration stage: "
                "vehicle speed at the launch clutch's lock-up)",
                required=False,
            ),
        ]
        + [
            ModelKey(
                "acceleration",
                key,
                (unit,),
                "[experiments.acceleration] with [options.acceleration] standing_start (acceleration stage: "
                f"{what} at the end of the measured launch)",
                required=False,
            )
            for key, unit, what in (
                ("launch_time", "s", "time"),
                ("launch_speed", "m/s", "speed"),
                ("launch_distance", "m", "distance"),
            )
        ]
        + [
            ModelKey(
                "acceleration",
                key,
                (unit,),
                "[experiments.acceleration] with [options.acceleration] standing_start (acceleration stage: "
                f"{what} of each upshift of the standing start)",
                required=False,
                kind="curve",
            )
            for key, unit, what in (
                ("standing_start_shift_speed", "m/s", "vehicle speed at the request"),
                ("standing_start_shift_profile_time", "s", "time since the request (drive profile grid)"),
                ("standing_start_shift_drive_fraction", "1", "drive kept over the drive before the request"),
                ("standing_start_slip_speed", "m/s", "speed grid of the driven-wheel slip"),
                ("standing_start_slip", "1", "driven-wheel slip the traction control holds"),
            )
        ]
    )


def _suspension() -> list[ModelKey]:
    out = []
    for axle in ("front", "rear"):
        exp = _SUSP.format(axle=axle)
        for el, unit in (("corner_damper", "1"), ("torsion_bar", "m/rad"), ("heave_spring", "1"), ("arb", "m/rad")):
            out.append(
                ModelKey("suspension", f"{el}_{axle}", (unit,), exp, aliases=(f"{axle}_{el}",), kind="polynomial")
            )
        xml = _SUSP_XML.format(axle=axle)
        out.append(
            ModelKey(
                "suspension",
                f"roll_centre_height_{axle}",
                ("m",),
                exp + ": kinematic roll-centre height at static ride height",
                required=False,
            )
        )
        out.append(
            ModelKey(
                "suspension",
                f"spring_motion_ratio_{axle}",
                ("1",),
                xml + ": corner spring MR dz_w/ds, the spring rate's pairing",
                required=False,
            )
        )
        out += [
            ModelKey("suspension", f"spring_rate_{axle}", ("N/m", "N.m/rad"), xml),
            ModelKey("suspension", f"heave_spring_rate_{axle}", ("N/m",), xml),
            ModelKey("suspension", f"arb_rate_{axle}", ("N.m/rad",), xml),
        ]
    return out


#: every workbook parameter :mod:`carparam.model` reads
MODEL_KEYS: tuple[ModelKey, ...] = tuple(
    _static()
    + _tyre()
    + _braking()
    + _powertrain()
    + _suspension()
    + [ModelKey("aero", "network", ("",), "[experiments.aero_map] (aero_training stage: aero_nn.json)", kind="text")]
)


def model_key(stage: str, key: str) -> ModelKey:
    """The table row of ``stage``/``key`` (KeyError when the model does not read it)."""
    for row in MODEL_KEYS:
        if row.stage == stage and row.key == key:
            return row
    raise KeyError(f"{stage}.{key}")
