"""The signals each experiment's stage reads: name, meaning, SI unit, required or not.

One table per experiment of ``car.toml`` (``[experiments.<name>]``). The names are the keys of
the experiment mapping's ``[signals]`` (and, for the suspension sweeps, ``[inputs]``) sections;
the unit is the SI unit the stage works in (a mapping may give any unit of the same dimension,
converted when read). ``docs/fmu-mapping.md`` lists these tables (a test checks that it does), and
``carparam new-car`` (:mod:`carparam.carfolder.scaffold`) uses them to suggest FMU variables.
"""

from __future__ import annotations

from dataclasses import dataclass

from carparam.aero.defaults import INPUT_NAMES as AERO_INPUT_NAMES
from carparam.aero.defaults import INPUT_UNITS as AERO_INPUT_UNITS
from carparam.aero.defaults import OUTPUT_NAMES as AERO_OUTPUT_NAMES
from carparam.aero.defaults import OUTPUT_UNITS as AERO_OUTPUT_UNITS

__all__ = [
    "Signal",
    "EXPERIMENT_SIGNALS",
    "STATIC",
    "ACCELERATION",
    "SUSPENSION_INPUTS",
    "SUSPENSION",
    "AERO_MAP",
    "VEHICLE_DYNAMICS",
    "signal_names",
]

_CORNERS = {"fl": "front left", "fr": "front right", "rl": "rear left", "rr": "rear right"}
_AXES = {"x": "x (rearward)", "y": "y (to the right)", "z": "z (up; = loaded radius)"}


@dataclass(frozen=True)
class Signal:
    """One semantic signal of an experiment.

    Parameters
    ----------
    name : str
        Key in the mapping's ``[signals]`` (or ``[inputs]``) section.
    unit : str
        SI unit the stage works in (``"m or rad"`` where either dimension is accepted).
    description : str
        What the signal is, in words.
    required : bool
        ``True``: the stage stops with an error naming the mapping key when it is absent.
    section : str
        ``"signals"`` (read from the FMU) or ``"inputs"`` (driven by the stage).
    note : str
        When the signal is needed, if not always (e.g. "front axle", "for that fit").
    fmu_causality : str
        What the FMU variable is: ``"output"`` (the stage reads it), ``"input"`` (the stage
        sets it as a time series) or ``"parameter"`` (the stage sets its start value).
    """

    name: str
    unit: str
    description: str
    required: bool = True
    section: str = "signals"
    note: str = ""
    fmu_causality: str = "output"


STATIC: tuple[Signal, ...] = (
    Signal("total_mass", "kg", "total vehicle mass incl. driver and ballast"),
    Signal("sprung_mass", "kg", "sprung mass incl. driver and ballast (total = sprung + 2 x (front + rear unsprung))"),
    Signal("unsprung_mass_front", "kg", "unsprung mass per front corner"),
    Signal("unsprung_mass_rear", "kg", "unsprung mass per rear corner"),
    Signal("roll_inertia", "kg.m2", "sprung-mass roll inertia about the sprung CoG"),
    Signal("pitch_inertia", "kg.m2", "sprung-mass pitch inertia about the sprung CoG"),
    Signal("yaw_inertia", "kg.m2", "whole-vehicle yaw inertia about the vehicle CoG"),
    Signal("cog_x", "m", "vehicle CoG x in the ground frame (x rearward; the stage subtracts the front axle x)"),
    Signal("cog_y", "m", "vehicle CoG y (to the right)"),
    Signal("cog_z", "m", "vehicle CoG height above ground"),
    Signal("ride_height_front", "m", "front ride height at the reference point"),
    Signal("ride_height_rear", "m", "rear ride height at the reference point"),
    Signal(
        "settle_residual",
        "m/s",
        "largest speed of any degree of freedom at the end of the run (rotational DOFs in rad/s); the "
        "stage refuses a run above [options.static] settle_tolerance_m_per_s as not settled",
    ),
    *[
        Signal(f"wheel_centre_{c}_{a}", "m", f"{_CORNERS[c]} wheel-centre {_AXES[a]} at equilibrium")
        for c in _CORNERS
        for a in "xyz"
    ],
    *[Signal(f"wheel_load_{c}", "N", f"{_CORNERS[c]} tyre vertical load at equilibrium") for c in _CORNERS],
    *[
        Signal(f"rolling_radius_{c}", "m", f"{_CORNERS[c]} effective rolling radius at the static load")
        for c in _CORNERS
    ],
)

ACCELERATION: tuple[Signal, ...] = (
    Signal("wheel_speed", "rad/s", "driven-axle wheel rotational speed"),
    Signal("wheel_torque", "N.m", "powertrain torque at the driven axle (both wheels together)"),
    Signal(
        "clutch",
        "1",
        "clutch engagement 0 (open) .. 1 (closed); the shift detection removes the windows where it is below 1",
    ),
    Signal("gear", "1", "engaged gear (1-based); shown in the figures", required=False),
    Signal(
        "vehicle_speed",
        "m/s",
        "vehicle speed; the standing-start run's launch end and figure",
        required=False,
        note="standing_start",
    ),
    Signal("engine_speed", "rad/s", "engine speed; not read by the stage (may stay in the mapping)", required=False),
    Signal(
        "slip_ratio",
        "1",
        "longitudinal slip ratio of the driven tyres; the standing-start run's launch end",
        required=False,
        note="standing_start",
    ),
    Signal(
        "clutch_locked",
        "1",
        "1 when the clutch sticks, 0 when it slips; the standing-start run's launch end",
        required=False,
        note="standing_start",
    ),
    Signal(
        "distance",
        "m",
        "distance travelled; the standing-start run's launch distance",
        required=False,
        note="standing_start",
    ),
    Signal(
        "driven_axle_load",
        "N",
        "vertical load on the driven axle (both tyres); the standing-start run's load transfer",
        required=False,
        note="standing_start",
    ),
    Signal(
        "longitudinal_acceleration",
        "m/s2",
        "vehicle longitudinal acceleration; the standing-start run's load transfer",
        required=False,
        note="standing_start",
    ),
)

SUSPENSION_INPUTS: tuple[Signal, ...] = (
    Signal(
        "z_left",
        "m",
        "left wheel-centre travel the sweep drives, positive in bump",
        section="inputs",
        fmu_causality="input",
    ),
    Signal(
        "z_right",
        "m",
        "right wheel-centre travel the sweep drives, positive in bump",
        section="inputs",
        fmu_causality="input",
    ),
    Signal(
        "steer",
        "m or rad",
        "rack travel (a length unit) or steering angle (an angle unit) the sweep drives",
        required=False,
        section="inputs",
        note="a steered axle",
        fmu_causality="input",
    ),
)

SUSPENSION: tuple[Signal, ...] = (
    Signal("z_left", "m", "left wheel-centre travel of the solved pose, positive in bump (may name the input)"),
    Signal("z_right", "m", "right wheel-centre travel of the solved pose"),
    Signal(
        "steer",
        "m or rad",
        "rack travel or steering angle of the solved pose; when absent, the held input value is used",
        required=False,
        note="a steered axle",
    ),
    Signal(
        "mr_corner_damper",
        "1",
        "left corner damper motion ratio dz_w/ds",
        required=False,
        note="its fit (absent: fit skipped)",
    ),
    Signal(
        "mr_torsion_bar",
        "m/rad",
        "left torsion bar motion ratio dz_w/dtheta_rocker",
        required=False,
        note="its fit (absent: fit skipped)",
    ),
    Signal(
        "mr_heave_spring",
        "1",
        "heave spring motion ratio 2 dz_avg/ds",
        required=False,
        note="its fit (absent: fit skipped)",
    ),
    Signal(
        "mr_heave_damper",
        "1",
        "heave damper motion ratio 2 dz_avg/ds",
        required=False,
        note="its fit (absent: fit skipped)",
    ),
    Signal(
        "mr_arb",
        "m/rad",
        "anti-roll bar motion ratio t dtheta_car/dtheta_arb",
        required=False,
        note="its fit (absent: fit skipped)",
    ),
)

_AERO_INPUT_TEXT = {
    "front_ride_height": "front ride height",
    "rear_ride_height": "rear ride height",
    "yaw_angle": "yaw angle",
    "roll_angle": "roll angle",
    "steer_angle": "road-wheel steer angle",
}
_AERO_OUTPUT_TEXT = {
    "Cx": "drag coefficient times reference area (force = q Cx)",
    "Czf": "front downforce coefficient x area",
    "Czr": "rear downforce coefficient x area",
    "Cyf": "front side-force coefficient x area",
    "Cyr": "rear side-force coefficient x area",
    "Cmx": "rolling moment over dynamic pressure (moment = q Cmx)",
}

AERO_MAP: tuple[Signal, ...] = (
    *[
        Signal(
            n,
            AERO_INPUT_UNITS[n],
            f"{_AERO_INPUT_TEXT[n]}, set by the stage (one grid point per step)",
            fmu_causality="input",
        )
        for n in AERO_INPUT_NAMES
    ],
    *[Signal(n, AERO_OUTPUT_UNITS[n], _AERO_OUTPUT_TEXT[n]) for n in AERO_OUTPUT_NAMES],
    Signal(
        "out_of_range",
        "1",
        "1 when the FMU clamped an input to its map's bounds (such points are refused)",
        required=False,
    ),
)


def _vd(name, unit, text, required=True, causality="output", section="signals"):
    return Signal(name, unit, text, required=required, section=section, fmu_causality=causality)


#: the full-vehicle FMU of the reference manoeuvres (``[experiments.vehicle_dynamics]``,
#: :mod:`carparam.manoeuvres.cases`): what every manoeuvre records and the inputs it sets
VEHICLE_DYNAMICS: tuple[Signal, ...] = (
    *[
        _vd(
            n,
            u,
            t,
            causality=c,
            section="inputs",
        )
        for n, u, t, c in (
            ("initial_speed", "m/s", "vehicle speed at t = 0 (start value)", "parameter"),
            (
                "driveline_mode",
                "1",
                "0 open (clutch disengaged), 1 engine/clutch/gearbox, 2 ideal drive torque",
                "parameter",
            ),
            ("speed_control", "1", "0 throttle/brake inputs, 1 PI speed controller on vx", "parameter"),
            ("speed_target", "m/s", "speed the PI speed controller holds", "parameter"),
            ("speed_control_until", "s", "the speed controller acts until this time, the inputs after it", "parameter"),
            (
                "steer_mode",
                "1",
                "0 steering-wheel input, 1 ramp, 2 PI tracking of the lateral acceleration",
                "parameter",
            ),
            ("steer_ramp_start", "s", "start of the steering ramp", "parameter"),
            ("steer_ramp_rate", "rad/s", "steering-wheel ramp rate", "parameter"),
            ("ay_ramp_rate", "m/s2", "ramp rate of the lateral-acceleration target", "parameter"),
            ("ay_target_max", "m/s2", "largest lateral-acceleration target", "parameter"),
            ("throttle", "1", "throttle pedal 0..1 (time series)", "input"),
            ("brake_pressure", "Pa", "brake line pressure (time series)", "input"),
            ("brake_bias_front", "1", "front share of the brake pressure", "parameter"),
            ("steering_wheel_angle", "rad", "steering-wheel angle (time series)", "input"),
            ("rack_ratio", "m/rad", "rack travel per steering-wheel angle", "parameter"),
            ("tc_slip_target", "1", "traction control: largest driven-wheel slip ratio", "parameter"),
        )
    ],
    Signal(
        "downshift_enabled",
        "1",
        "1: the FMU downshifts on its own (the reference lap)",
        required=False,
        section="inputs",
        note="the reference lap",
        fmu_causality="parameter",
    ),
    _vd("vx", "m/s", "longitudinal speed in the body frame"),
    _vd("vy", "m/s", "lateral speed in the body frame"),
    _vd("speed", "m/s", "speed over ground"),
    _vd("ax", "m/s2", "longitudinal acceleration (body frame)"),
    _vd("ay", "m/s2", "lateral acceleration (body frame)"),
    _vd("yaw_rate", "rad/s", "yaw rate"),
    _vd("yaw_acceleration", "rad/s2", "yaw acceleration"),
    _vd("body_slip", "rad", "body slip angle"),
    _vd("distance", "m", "distance travelled"),
    _vd("steer_fl", "rad", "fl road-wheel steer angle"),
    _vd("steer_fr", "rad", "fr road-wheel steer angle"),
    _vd("steering_wheel_angle", "rad", "steering-wheel angle applied (after the controller)"),
    *[_vd(f"kappa_{c}", "1", f"{_CORNERS[c]} longitudinal slip ratio") for c in _CORNERS],
    _vd("speed_command_saturated", "1", "1 while the speed controller's command is saturated"),
    _vd("steer_saturated", "1", "1 while the steering is at its stop"),
    _vd("gear", "1", "engaged gear"),
    _vd("brake_pressure", "Pa", "brake line pressure applied"),
    _vd("roll_angle", "rad", "body roll angle", required=False),
    _vd("pitch_angle", "rad", "body pitch angle", required=False),
    _vd("engine_speed", "rad/s", "engine speed", required=False),
    _vd("max_travel_front", "m", "largest front wheel travel reached", required=False),
    _vd("max_travel_rear", "m", "largest rear wheel travel reached", required=False),
    *[
        Signal(n, u, t, required=False, note="the reference lap")
        for n, u, t in (
            ("x_position", "m", "vehicle position x on the ground"),
            ("y_position", "m", "vehicle position y on the ground"),
            ("yaw_angle", "rad", "heading (yaw angle)"),
            ("wheel_x_front", "m", "front axle position along the body x"),
            ("wheel_x_rear", "m", "rear axle position along the body x"),
            ("alpha_fl", "rad", "fl tyre slip angle"),
            ("alpha_fr", "rad", "fr tyre slip angle"),
        )
    ],
    Signal(
        "motor_energy_used",
        "N.m",
        "a hybrid motor's energy used since t = 0 (its budget's counter; N m = J)",
        required=False,
        note="a hybrid's reference lap",
    ),
)

#: experiment name in car.toml -> its signals (``[inputs]`` entries first for the suspension sweeps)
EXPERIMENT_SIGNALS: dict[str, tuple[Signal, ...]] = {
    "static": STATIC,
    "acceleration": ACCELERATION,
    "suspension_front": SUSPENSION_INPUTS + SUSPENSION,
    "suspension_rear": SUSPENSION_INPUTS + SUSPENSION,
    "aero_map": AERO_MAP,
    "vehicle_dynamics": VEHICLE_DYNAMICS,
}


def signal_names(experiment: str, *, section: str = "signals", required_only: bool = False) -> tuple[str, ...]:
    """Names of one experiment's signals, in table order.

    Parameters
    ----------
    experiment : str
        A key of :data:`EXPERIMENT_SIGNALS` (``static``, ``acceleration``, ...).
    section : str
        ``"signals"`` or ``"inputs"``.
    required_only : bool
        Only the signals the stage cannot run without.

    Raises
    ------
    KeyError
        ``experiment`` is not one of :data:`EXPERIMENT_SIGNALS`.
    """
    return tuple(
        s.name for s in EXPERIMENT_SIGNALS[experiment] if s.section == section and (s.required or not required_only)
    )
