"""The registry: every stage of carparam, in order, and what car.toml may hold because of them.

``STAGES`` is the one list of the full-car flow's stages (``flows/full_car.py`` runs it, upstream
stages first); ``FLOW_STAGES`` are stages that flows of their own run (``python -m
flows.aero_sensitivity``). Everything else about a stage is declared on the stage
(:class:`carparam.stage.Stage`) and derived from here: the experiments and options tables car.toml
may hold (:func:`experiment_specs`, :func:`option_tables`, read by :func:`carparam.io.car.load_car`),
``carparam check``, the stage table of ``docs/architecture.md`` (:mod:`carparam.doctables`) and the
tests' lists. Importing it imports the stage modules only (no Prefect, no torch: about 0.5 s).
"""

from __future__ import annotations

from carparam.errors import InputFileError, StageError
from carparam.io.car import ExperimentSpec
from carparam.powertrain import traction
from carparam.stage import Stage
from carparam.stage_sources import order_stages, result_source_problems
from carparam.stages import acceleration, aero, aero_balance, braking, engine, reference_lap, static, tyre
from carparam.stages import consistency as consistency_stage
from carparam.stages import reference_manoeuvres as manoeuvres
from carparam.stages import suspension as suspension_stage

__all__ = ["STAGES", "FLOW_STAGES", "all_stages", "by_name", "experiment_specs", "option_tables", "plan_stages"]

#: The stages of the full-car flow, in order (upstream stages first).
STAGES: list[Stage] = [
    static.STAGE,
    braking.STAGE,
    tyre.STAGE,
    engine.STAGE,
    acceleration.STAGE,
    traction.STAGE,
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


def plan_stages(car, stages=STAGES, requested: list[str] | None = None) -> tuple[list, dict]:
    """Which stages run for this car: ``(to run, {skipped stage: reason})``.

    Parameters
    ----------
    car : carparam.inputs.CarInputs
        The car.
    stages : list of Stage
        The registry (default :data:`STAGES`).
    requested : list of str, optional
        Run only these stages (and their upstream stages); a requested stage the car cannot run
        is an error instead of a skip.

    Returns
    -------
    tuple
        The stages to run, each after the stages it reads (its :attr:`~carparam.stage.Stage.upstream`
        and the stages its experiment mappings take results from, :meth:`Stage.upstream_for`), and
        the skipped ones with their reasons.

    Raises
    ------
    InputFileError
        An unknown stage name, a requested stage whose experiment the car lacks, or problems of
        the stage-result sources of the car's mappings (:func:`carparam.stage_sources.result_source_problems`:
        an unknown stage or key, a cycle), all of them in one error (``problems``).
    """
    by_name = {s.name: s for s in stages}
    problems = result_source_problems(stages, car)
    if problems:
        err = InputFileError(
            problems[0] if len(problems) == 1 else f"{len(problems)} problems:\n  - " + "\n  - ".join(problems)
        )
        err.problems = problems  # carparam check lists them one by one
        raise err
    deps = {s.name: s.upstream_for(car) if s.skip_reason(car) is None else tuple(s.upstream) for s in stages}
    wanted = set(by_name)
    if requested is not None:
        unknown = sorted(set(requested) - set(by_name))
        if unknown:
            raise InputFileError(f"unknown stage(s) {', '.join(unknown)}; expected some of {', '.join(by_name)}")
        wanted, todo = set(), list(requested)
        while todo:
            name = todo.pop()
            if name not in wanted:
                wanted.add(name)
                todo += list(deps[name])
    run, skipped = [], {}
    for s in stages:
        if s.name not in wanted:
            continue
        reason = s.skip_reason(car)
        if reason is None:
            up = [u for u in deps[s.name] if u in skipped]
            reason = f"its upstream stage {', '.join(up)} is skipped" if up else None
        if reason is not None:
            if requested is not None and s.name in requested:
                raise InputFileError(f"stage {s.name} requested but {reason}", car.car_toml)
            skipped[s.name] = reason
        else:
            run.append(s)
    return order_stages(run, deps), skipped
