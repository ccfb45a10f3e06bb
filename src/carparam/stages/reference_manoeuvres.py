"""Reference manoeuvres: the truth curves the simplified double-track model must reproduce.

Each manoeuvre is a set of start values of a full-vehicle FMU (the reference car's
``refcar/fmus/vehicle``, or a user's own vehicle model with the same semantic inputs, mapped in
the experiment's mapping file ``[inputs]``/``[signals]``), run through :mod:`carparam.fmu` and
analysed and plotted by :mod:`carparam.manoeuvres` (docs/vehicle-model.md); this module is the
stage: its options, the car's inputs and the published values:

acceleration
    Standstill launch with the clutch (launch control, traction control on the driven wheels),
    full speed demand, upshifts, until the acceleration falls below
    ``top_speed_tolerance_m_per_s2`` (top speed).
braking
    Straight line from ``min(braking_start_speed, top speed)`` with the driveline open, one constant
    line pressure with the car's brake bias. The pressure is the highest that locks no wheel
    (``|slip ratio| <= lock_slip_ratio`` on every wheel down to the end speed): a fan-out over
    ``braking_pressure_steps`` pressures, then bisection between the last clean and the first
    locking pressure.
cornering
    Steady-state cornering by a slow steering-wheel ramp at constant speed (PI speed control with
    an ideal torque at the differential, so that the engine's power does not limit the speed that
    can be held; the driven tyres still carry the drive force). Steer at constant speed rather than
    speed on a constant radius: the only closed loop is the speed, so the lateral response near
    the limit is the car's own and not a path controller's. A point counts as steady when the yaw
    acceleration and the speed error are below their options. The limit is the largest steady
    lateral acceleration, and it must be a maximum (ay falling again, or the car leaving steady
    state after it), not the end of the run.

Errors: a manoeuvre that does not reach its limit within its stop time, or a controller that
cannot hold its target before the limit, raises :class:`~carparam.errors.StageError` naming the
manoeuvre, the speed and what was reached; nothing is published for it. A cornering speed without
a steady limit is the exception: that speed is skipped, published with its reason
(``cornering_skipped_speed`` / ``cornering_skipped_reason``), and the other speeds stand; only a
run in which no speed reaches a steady limit is an error.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydantic import Field, model_validator

from carparam.errors import InputFileError
from carparam.fmu.mapping import ExperimentMapping
from carparam.manoeuvres.analysis import CURVE_AY_STEP_M_S2, ReferenceManoeuvres
from carparam.manoeuvres.cases import mapping_parameters
from carparam.manoeuvres.run import run_reference_manoeuvres
from carparam.results import Curve, ParameterValue, StageResult, Table
from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions

__all__ = [
    "ManoeuvreOptions",
    "publish_reference_manoeuvres",
    "ManoeuvreInputs",
    "manoeuvre_inputs",
    "ReferenceManoeuvresStage",
    "STAGE",
]


class ManoeuvreOptions(StageOptions):
    """Settings of the reference manoeuvres (car.toml ``[options.reference_manoeuvres]``), SI.

    Fields are described in ``docs/vehicle-model.md``; ``kinematics_*`` are read when the reference
    vehicle FMU is built (``refcar.vehicle``), not by the manoeuvres.
    """

    rack_ratio_m_per_rad: float = Field(gt=0, description="rack travel per steering-wheel angle [m/rad]")
    acceleration_stop_time_s: float = Field(gt=0, description="stop time of the standing-start run [s]")
    top_speed_tolerance_m_per_s2: float = Field(
        gt=0, description="top speed when the acceleration falls below this [m/s2]"
    )
    braking_start_speed_kmh: float = Field(
        gt=0, description="braking from this speed (or the top speed if lower) [km/h]"
    )
    braking_end_speed_kmh: float = Field(gt=0, description="braking down to this speed [km/h]")
    braking_pressure_max_bar: float = Field(gt=0, description="highest line pressure tried [bar]")
    braking_pressure_steps: int = Field(
        ge=2,
        description="pressures tried from BRAKING_PRESSURE_FIRST (carparam.manoeuvres.cases) to 100 % of the maximum",
    )
    lock_slip_ratio: float = Field(gt=0, description="a wheel locks when its |slip ratio| exceeds this [1]")
    cornering_speeds_kmh: tuple[float, ...] = Field(min_length=1, description="steady-cornering speeds [km/h]")
    cornering_steer_rate_rad_per_s: float = Field(gt=0, description="steering-wheel ramp rate [rad/s]")
    cornering_stop_time_s: float = Field(gt=0, description="stop time of each cornering run [s]")
    steady_body_slip_rate_max_rad_per_s: float = Field(
        gt=0, description="largest |ay - vx r| / vx of a steady point [rad/s]"
    )
    steady_speed_error_max_m_per_s: float = Field(gt=0, description="largest |v - target| of a steady point [m/s]")
    gg_speeds_kmh: tuple[float, ...] = Field((), description="speeds of the g-g sweep [km/h] (empty: none)")
    gg_lateral_fractions: tuple[float, ...] = Field(
        (), description="lateral targets of the g-g sweep, fractions of the limit [1]"
    )
    gg_ramp_time_s: float = Field(1.0, gt=0, description="brake-pressure ramp time of a g-g run [s]")
    traction_control_slip_target: float = Field(
        0.08,
        gt=0,
        lt=1,
        description="traction control of the engine-driveline runs (standing start, g-g drive): largest "
        "driven-wheel slip ratio [1]",
    )
    kinematics_travel_range_mm: tuple[float, float] | None = Field(
        None, description="wheel-travel range of the FMU's kinematics tables [mm] (build)"
    )
    kinematics_travel_step_mm: float | None = Field(
        None, gt=0, description="wheel-travel step of the kinematics tables [mm] (build)"
    )
    kinematics_rack_step_mm: float | None = Field(
        None, gt=0, description="rack-travel step of the kinematics tables [mm] (build)"
    )

    @model_validator(mode="after")
    def _consistent(self):
        stage = "[options.reference_manoeuvres]"
        if self.braking_end_speed_kmh >= self.braking_start_speed_kmh:
            raise ValueError(
                f"{stage} braking_end_speed_kmh = {self.braking_end_speed_kmh:g} km/h; expected below "
                f"braking_start_speed_kmh = {self.braking_start_speed_kmh:g} km/h"
            )
        if any(v <= 0 for v in self.cornering_speeds_kmh):
            raise ValueError(f"{stage} cornering_speeds_kmh = {list(self.cornering_speeds_kmh)}; expected speeds > 0")
        if any(not 0 <= f < 1 for f in self.gg_lateral_fractions):
            raise ValueError(
                f"{stage} gg_lateral_fractions = {list(self.gg_lateral_fractions)}; expected fractions in [0, 1)"
            )
        if self.gg_speeds_kmh and not self.gg_lateral_fractions:
            raise ValueError(f"{stage} gg_lateral_fractions missing; the g-g sweep (gg_speeds_kmh) needs it")
        lo, hi = min(self.cornering_speeds_kmh), max(self.cornering_speeds_kmh)
        for sp in self.gg_speeds_kmh:
            if not lo <= sp <= hi:
                raise ValueError(
                    f"{stage} gg_speeds_kmh {sp:g} km/h; expected inside the cornering speeds "
                    f"[{lo:g}, {hi:g}] km/h (the g-g targets come from their limits)"
                )
        return self

    @classmethod
    def from_dict(cls, options: dict, path=None) -> ManoeuvreOptions:
        """:meth:`from_table` for ``[options.reference_manoeuvres]``."""
        return cls.from_table(options, stage="reference_manoeuvres", path=path)


@dataclass(frozen=True)
class ManoeuvreInputs:
    """What :func:`~carparam.manoeuvres.run.run_reference_manoeuvres` needs from a car folder (see :func:`manoeuvre_inputs`)."""

    fmu_path: str
    mapping: ExperimentMapping
    options: ManoeuvreOptions
    brake_bias_front: float
    wheelbase_m: float
    #: FMU start values of every run: the car's own values through the mapping (:func:`mapping_parameters`)
    parameters: dict = field(default_factory=dict)


def manoeuvre_inputs(car) -> ManoeuvreInputs:
    """The vehicle experiment, its mapping, the options and the car figures the stage uses.

    Parameters
    ----------
    car : carparam.io.car.CarConfig
        The car (``[experiments.vehicle_dynamics]``, ``[options.reference_manoeuvres]``,
        ``[options.braking] brake_bias_front`` and the XML's axle positions).

    Raises
    ------
    InputFileError
        No ``[experiments.vehicle_dynamics]``, a bad option, or no brake bias.
    """
    from carparam.fmu.mapping import read_experiment_mapping

    path = getattr(car, "folder", None)
    exp = car.experiments.get("vehicle_dynamics")
    if not exp or "fmu" not in exp or "mapping" not in exp:
        raise InputFileError(
            "[experiments.vehicle_dynamics] missing or without fmu/mapping; the reference manoeuvres need "
            "a vehicle-dynamics FMU (docs/vehicle-model.md)",
            path,
        )
    options = ManoeuvreOptions.from_dict(car.stage_options("reference_manoeuvres"), path)
    bias = car.stage_options("braking").get("brake_bias_front")
    if not isinstance(bias, (int, float)):
        raise InputFileError(
            f"[options.braking] brake_bias_front = {bias!r}; expected the front share 0 < BB < 1 "
            "(the reference braking run uses the car's bias)",
            path,
        )
    v = car.read_vehicle()
    mapping = read_experiment_mapping(exp["mapping"])
    return ManoeuvreInputs(
        str(exp["fmu"]),
        mapping,
        options,
        float(bias),
        float(v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]),
        mapping_parameters(mapping, v),
    )


_SOURCE = "vehicle-dynamics FMU"


def _tyre_files(car) -> dict:
    """The stage's records of the two ``.tir`` files (a ``tir.`` source of the mapping reads them)."""
    return {"front": car.tyre_front.path, "rear": car.tyre_rear.path}


def publish_reference_manoeuvres(res: ReferenceManoeuvres, options: ManoeuvreOptions) -> StageResult:
    """The stage's result of :func:`~carparam.manoeuvres.run.run_reference_manoeuvres`'s runs and analyses:
    parameters, curves, the cornering table and the run's metrics (keys in docs/vehicle-model.md)."""
    metrics = {
        "time_to_100kmh_s": res.acceleration.time_to_100kmh_s,
        "braking_pressures_tried_pa": list(res.braking_pressures_tried_pa),
        **res.wall_time_s,
    }
    tables = {"cornering_curves": _cornering_table(res)}
    params = _parameters(res, options) | _gg_parameters(res)
    return StageResult("reference_manoeuvres", params, _curves(res), tables=tables, metrics=metrics, detail=res)


def _parameters(res: ReferenceManoeuvres, options: ManoeuvreOptions) -> dict[str, ParameterValue]:
    """Braking, top speed, the traction control's slip target, the cornering limits and skipped speeds."""
    P, src = ParameterValue, _SOURCE
    a, b = res.acceleration, res.braking
    params = {
        "braking_start_speed": P(b.start_speed_m_s, "m/s", "braking: start speed", src),
        "braking_end_speed": P(b.end_speed_m_s, "m/s", "braking: end speed", src),
        "braking_pressure": P(
            b.pressure_pa,
            "Pa",
            "braking: highest line pressure that locks no wheel",
            src,
            {"largest_slip_ratio": b.largest_slip, "lock_slip_ratio": options.lock_slip_ratio},
        ),
        "top_speed": P(a.top_speed_m_s, "m/s", "standing start: top speed", src),
        "acceleration_tc_slip_target": P(
            options.traction_control_slip_target,
            "1",
            "standing start: the traction control's largest driven-wheel slip ratio",
            src,
        ),
        "cornering_limit": P(
            [c.limit for c in res.cornering],
            "",
            "steady cornering: how the limit showed per speed (maximum or unsteady)",
            src,
        ),
    }
    if res.cornering_skipped:
        params["cornering_skipped_speed"] = P(
            [v for v, _ in res.cornering_skipped], "m/s", "steady cornering: speeds that reached no steady limit", src
        )
        params["cornering_skipped_reason"] = P(
            [r for _, r in res.cornering_skipped], "", "steady cornering: why each of those speeds has no limit", src
        )
    return params


def _gg_parameters(res: ReferenceManoeuvres) -> dict[str, ParameterValue]:
    """The g-g points (empty without a g-g sweep)."""
    P, src = ParameterValue, _SOURCE
    if not res.gg:
        return {}
    return {
        "gg_target_speed": P([g.target_speed_m_s for g in res.gg], "m/s", "g-g sweep: speed of the run", src),
        "gg_speed": P([g.speed_m_s for g in res.gg], "m/s", "g-g sweep: speed at the point", src),
        "gg_ax": P(
            [g.ax_m_s2 for g in res.gg],
            "m/s2",
            "g-g sweep: tangential acceleration (negative: braking) at the point",
            src,
        ),
        "gg_ay": P([g.ay_m_s2 for g in res.gg], "m/s2", "g-g sweep: path-normal acceleration at the point", src),
    }


def _curves(res: ReferenceManoeuvres) -> dict[str, Curve]:
    """Speed and distance over time of the standing start and the braking run; ay_max and the
    understeer gradient over the cornering speeds."""
    a, b = res.acceleration, res.braking

    def C(x_name, x, x_unit, y, unit, what, x_what):
        return Curve(x_name, [float(v) for v in x], x_unit, [float(v) for v in y], unit, what, _SOURCE, x_what)

    ta, tb = "standing start: time", "braking: time from brake onset"
    speeds = [c.speed_m_s for c in res.cornering]
    return {
        "acceleration_speed": C("acceleration_time", a.time_s, "s", a.speed_m_s, "m/s", "standing start: speed", ta),
        "acceleration_distance": C(
            "acceleration_time", a.time_s, "s", a.distance_m, "m", "standing start: distance", ta
        ),
        "braking_speed": C("braking_time", b.time_s, "s", b.speed_m_s, "m/s", "braking: speed", tb),
        "braking_distance": C(
            "braking_time", b.time_s, "s", b.distance_m, "m", "braking: distance from brake onset", tb
        ),
        "cornering_ay_max": C(
            "cornering_speed",
            speeds,
            "m/s",
            [c.ay_max_m_s2 for c in res.cornering],
            "m/s2",
            "steady cornering: largest steady path-normal acceleration",
            "steady cornering: speed",
        ),
        "cornering_understeer_gradient": C(
            "cornering_speed",
            speeds,
            "m/s",
            [c.understeer_gradient_rad_per_m_s2 for c in res.cornering],
            "rad/(m/s2)",
            "steady cornering: d(steer)/d(ay) - L/v^2 over ay <= ay_max/2",
            "steady cornering: speed",
        ),
    }


def _cornering_table(res: ReferenceManoeuvres) -> Table:
    """Steer, steering-wheel angle and body slip vs path-normal acceleration, per cornering speed."""
    import pandas as pd

    rows = [
        (c.speed_m_s, ay, st, sw, be)
        for c in res.cornering
        for ay, st, sw, be in zip(c.ay_m_s2, c.steer_rad, c.steering_wheel_rad, c.body_slip_rad)
    ]
    frame = pd.DataFrame(rows, columns=["speed", "ay", "steer", "steering_wheel_angle", "body_slip"])
    return Table(
        frame,
        {"speed": "m/s", "ay": "m/s2", "steer": "rad", "steering_wheel_angle": "rad", "body_slip": "rad"},
        "steady cornering per speed: mean front road-wheel steer, steering-wheel "
        f"angle and body slip vs path-normal acceleration (bins of {CURVE_AY_STEP_M_S2} m/s2)",
    )


class ReferenceManoeuvresStage(Stage[ManoeuvreOptions]):
    """The reference car driven through the reference manoeuvres (the truth of the consistency check)."""

    name = "reference_manoeuvres"
    option_examples = OptionExamples(("braking_pressure_steps", "many"), ("lock_slip_ratio", 0.0, "greater than 0"))
    check = True  # the truth of the consistency check, not a workbook parameter
    description = "vehicle-dynamics FMU -> standing start, braking, steady cornering, g-g (truth curves)"
    files = (
        "vehicle_dynamics_fmu",
        "vehicle_dynamics_mapping",
        "vehicle_xml",
        "vehicle_mapping",
        "tyre_front",
        "tyre_rear",
    )
    experiments = ("vehicle_dynamics",)
    vehicle_values = ("front.wheel_centre_x", "rear.wheel_centre_x")  # the wheelbase
    Options = ManoeuvreOptions

    @staticmethod
    def brake_bias(car) -> float:
        """The car's brake bias, ``[options.braking] brake_bias_front`` (checked as the braking stage checks it).

        Read from the options, not from the braking stage's result: the manoeuvres need only the
        bias, so an edit of the brake hardware in the XML (which changes braking's torques) does
        not rerun the full-vehicle FMU runs.
        """
        from carparam.stages.braking import BrakingOptions

        table = car.stage_options("braking")
        return float(BrakingOptions.from_table(table, stage="braking", path=car.car_toml).brake_bias_front)

    def key_values(self, car) -> dict:
        """The brake bias (from ``[options.braking]``, not this stage's own table)."""
        return {"brake_bias_front": self.brake_bias(car)}

    def run(self, inputs: StageInputs, options: ManoeuvreOptions) -> StageResult:
        from carparam.fmu.mapping import read_experiment_mapping

        v = inputs.car.vehicle
        bias = self.brake_bias(inputs.car)
        mapping = read_experiment_mapping(inputs.file("vehicle_dynamics_mapping"))
        s = inputs.settings
        with s.progress(1 + len(options.cornering_speeds_kmh), "manoeuvre runs") as update:
            full = run_reference_manoeuvres(
                inputs.file("vehicle_dynamics_fmu"),
                mapping,
                options,
                brake_bias_front=bias,
                wheelbase_m=float(v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]),
                parameters=mapping_parameters(mapping, v, _tyre_files(inputs.car)),
                n_jobs=s.n_jobs,
                chunk_cache=s.chunk_cache,
                progress=update,
            )
        return publish_reference_manoeuvres(full, options)

    def figures(self, result: StageResult, folder) -> list:
        full = result.detail
        if full is None:
            return []
        from carparam.manoeuvres.plots import plot_acceleration, plot_braking, plot_cornering, plot_gg

        figs = {
            "acceleration": plot_acceleration(full),
            "braking": plot_braking(full),
            "cornering": plot_cornering(full),
        }
        if full.gg:
            figs["gg"] = plot_gg(full)
        from pathlib import Path

        from carparam.io.figures import save_figure

        return [save_figure(f, Path(folder) / f"{name}.png") for name, f in figs.items()]


STAGE = ReferenceManoeuvresStage()
