"""The consistency stage: the simplified model, filled from this run's workbook, against the reference manoeuvres.

    consistency(static, braking, tyre, engine, acceleration, suspension, aero_training, aero_validation,
                reference_manoeuvres) -> per metric reference / model / relative error, overlay figures

The model (:mod:`carparam.model`) reads exactly the parameters :data:`carparam.model.keys.MODEL_KEYS`
lists, from the upstream stages' published tables (the same entries ``parameters.json`` holds: the
``traction`` stage's curve among them) and the aero network file of the ``aero_training`` stage. The
comparison is
:func:`carparam.comparison.manoeuvres.compare_with_reference` (``docs/consistency.md``).
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, field_validator

from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions

__all__ = ["ConsistencyOptions", "ConsistencyStage", "STAGE", "MODEL_STAGES", "REFERENCE_STAGE", "model_from_upstream"]

#: the stage that publishes the reference manoeuvres
REFERENCE_STAGE = "reference_manoeuvres"
#: the stages whose published tables fill the model (:func:`model_from_upstream`; the stages that
#: build the model, consistency and reference_lap, declare them as their upstream)
MODEL_STAGES = (
    "static",
    "braking",
    "tyre",
    "engine",
    "acceleration",
    "traction",
    "suspension",
    "aero_training",
    "aero_validation",
)


class ConsistencyOptions(StageOptions):
    """``[options.consistency]``: the ambient values the simplified model needs besides the workbook.

    The targets are fixed (:data:`carparam.comparison.manoeuvres.TARGETS`: 1 %, 1 %, 2 %, 2 %), not options.
    The metric speeds default to the car's own (:func:`carparam.comparison.manoeuvres.metric_speeds`); a speed
    named here that the reference's runs do not reach is an error naming the option.
    """

    air_density_kg_m3: float = Field(1.2, gt=0.0, description="air density [kg/m3]")
    rolling_resistance: float | None = Field(
        None,
        ge=0.0,
        lt=0.2,
        description="flat rolling resistance force / Fz [-]; default: each tyre's .tir law from the workbook "
        "(QSY1/QSY3/QSY4 over the loaded radius), 0.012 where the workbook has none",
    )
    acceleration_speeds_kmh: tuple[float, ...] | None = Field(
        None,
        min_length=1,
        description="speeds of the acceleration-time metrics [km/h]; default 100, 200 and the highest "
        "multiple of 10 km/h up to 95 % of the reference's top speed (those the car reaches)",
    )
    braking_speeds_kmh: tuple[float, float] | None = Field(
        None,
        description="from and to speed of the braking-distance metric [km/h]; default the highest "
        "acceleration speed to 50 km/h",
    )
    trace_speeds_kmh: tuple[float, float] | None = Field(
        None,
        description="speed range of the time-to-speed trace metric [km/h]; default 20 km/h to 95 % of the "
        "reference's top speed",
    )

    @field_validator("acceleration_speeds_kmh")
    @classmethod
    def _positive(cls, v):
        if v is not None and any(not x > 0 for x in v):
            raise ValueError(f"{list(v)}; expected speeds > 0 km/h")
        return v


def model_from_upstream(inputs: StageInputs, options: ConsistencyOptions | None = None):
    """The simplified model filled from the upstream stages' published results.

    Parameters
    ----------
    inputs : StageInputs
        Upstream results of :data:`MODEL_STAGES` (``acceleration`` optional).
    options : ConsistencyOptions, optional

    Returns
    -------
    carparam.model.DoubleTrackModel
    """
    from carparam.aero.network import AeroNetwork
    from carparam.model import DoubleTrackModel, ModelOptions, parse_model_parameters

    stages = {}
    for name in MODEL_STAGES:
        up = inputs.upstream.get(name)
        if up is None:
            continue
        stages[up.published_name] = up.result.parameter_table()
    network = AeroNetwork.load(inputs.upstream["aero_training"].path("aero_nn"))
    params = parse_model_parameters({"stages": stages}, network=network, where="this run's workbook")
    opt = options or ConsistencyOptions()
    return DoubleTrackModel(
        params, ModelOptions(air_density_kg_m3=opt.air_density_kg_m3, rolling_resistance=opt.rolling_resistance)
    )


class ConsistencyStage(Stage[ConsistencyOptions]):
    """Simplified model vs full vehicle on the reference manoeuvres."""

    name = "consistency"
    option_examples = OptionExamples(("air_density_kg_m3", "dense"), ("air_density_kg_m3", 0.0, "greater than 0"))
    check = True
    description = "workbook -> simplified double-track model vs the reference manoeuvres"
    experiments = ("vehicle_dynamics",)
    upstream = MODEL_STAGES + (REFERENCE_STAGE,)
    Options = ConsistencyOptions

    def upstream_for(self, car) -> tuple:
        """The declared upstream stages, and the driven lap where the car names a track."""
        from carparam.comparison.lap import LAP_STAGE, lap_stage_runs

        return super().upstream_for(car) + ((LAP_STAGE,) if lap_stage_runs(car) else ())

    def run(self, inputs: StageInputs, options: ConsistencyOptions):
        from carparam.comparison.lap import add_lap_consistency
        from carparam.comparison.manoeuvres import compare_with_reference

        reference = inputs.upstream[REFERENCE_STAGE].result.parameter_table()
        return add_lap_consistency(
            compare_with_reference(
                model_from_upstream(inputs, options), reference, options=options, where=inputs.car.car_toml
            ),
            inputs,
        )

    def figures(self, result, folder) -> list:
        from carparam.comparison.lap import plot_lap_consistency
        from carparam.comparison.manoeuvres import plot_consistency

        return [Path(p) for p in plot_consistency(result, Path(folder)).values()] + plot_lap_consistency(
            result, Path(folder)
        )


STAGE = ConsistencyStage()
