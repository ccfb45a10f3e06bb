"""The registry: every stage of carparam, in order, and what car.toml may hold because of them.

``STAGES`` is the one list of the full-car flow's stages (``flows/full_car.py`` runs it, upstream
stages first); ``FLOW_STAGES`` are stages that flows of their own run (``python -m
flows.aero_sensitivity``). Everything else about a stage is declared on the stage
(:class:`carparam.stage.Stage`) and derived from here: the experiments and options tables car.toml
may hold (:func:`experiment_specs`, :func:`option_tables`, read by :func:`carparam.car.load_car`),
``carparam check``, the stage table of ``docs/architecture.md`` (:mod:`carparam.doctables`) and the
tests' lists. Importing it imports the stage modules only (no Prefect, no torch: about 0.5 s).
"""

from __future__ import annotations

from carparam import (
    acceleration,
    aero_balance,
    braking,
    consistency_stage,
    engine,
    manoeuvres,
    reference_lap,
    static,
)
from carparam.aero import stage as aero
from carparam.car import ExperimentSpec
from carparam.errors import StageError
from carparam.stage import Stage
from carparam.suspension import stage as suspension_stage
from carparam.tyre import stage as tyre

__all__ = ["STAGES", "FLOW_STAGES", "all_stages", "by_name", "experiment_specs", "option_tables"]

#: The stages of the full-car flow, in order (upstream stages first).
STAGES: list[Stage] = [
    static.STAGE,
    braking.STAGE,
    tyre.STAGE,
    engine.STAGE,
    acceleration.STAGE,
    suspension_stage.STAGE,
    aero.TRAINING_DATA,
    aero.TRAINING,
    aero.VALIDATION,
    manoeuvres.STAGE,
    reference_lap.STAGE,
    consistency_stage.STAGE,
    aero_balance.STAGE,
]

#: Stages run by a flow of their own (their options tables and experiments are car.toml's too).
FLOW_STAGES: list[Stage] = [aero.SENSITIVITY]


def all_stages() -> list[Stage]:
    """:data:`STAGES` and :data:`FLOW_STAGES`."""
    return [*STAGES, *FLOW_STAGES]


def by_name(name: str) -> Stage:
    """The stage called ``name`` (of :func:`all_stages`)."""
    for s in all_stages():
        if s.name == name:
            return s
    raise StageError(f"no stage {name!r}; expected one of {', '.join(s.name for s in all_stages())}")


def experiment_specs() -> dict[str, ExperimentSpec]:
    """Every experiment some stage runs -> the keys of its car.toml table.

    A stage that runs an experiment whose table is not the default ``fmu`` + ``mapping`` declares
    its keys (:attr:`~carparam.stage.Stage.experiment_specs`); the stages that only need the
    experiment to be there take them as declared.

    Raises
    ------
    StageError
        Two stages declaring different keys for one experiment (a programming error).
    """
    declared: dict[str, ExperimentSpec] = {}
    for s in all_stages():
        for spec in s.experiment_specs:
            if declared.setdefault(spec.name, spec) != spec:
                raise StageError(f"stage {s.name} declares [experiments.{spec.name}] unlike another stage: {spec}")
    names = dict.fromkeys(e for s in all_stages() for e in s.experiments)
    return {e: declared.get(e, ExperimentSpec(e)) for e in names}


def option_tables() -> tuple[str, ...]:
    """The ``[options.<name>]`` tables some stage reads: one per stage."""
    return tuple(s.name for s in all_stages())
