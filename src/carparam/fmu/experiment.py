"""Run one experiment FMU through its mapping: the set-up the FMU-experiment stages share.

:func:`run_fmu_experiment` reads the experiment's mapping, checks every mapped variable against the
FMU's model description, resolves the start values (vehicle XML, .tir files, the stage's options
and the results of upstream stages: ``source = "static:total_mass"``), simulates and returns the
semantic signals in SI. The run goes to a guarded worker process (:func:`carparam.fmu.batch.run_batch`):
a hang ends after the mapping's timeout, a crash is reported with the case. (The FMU's own built-in start values that carparam does not set but the
workbook publishes are listed by ``carparam check`` and the flow: :mod:`carparam.fmu.builtin_values`.)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["ExperimentRun", "run_fmu_experiment"]


@dataclass(frozen=True)
class ExperimentRun:
    """The outcome of :func:`run_fmu_experiment`.

    Parameters
    ----------
    fmu : pathlib.Path
        The FMU run.
    mapping : carparam.fmu.mapping.ExperimentMapping
        Its mapping.
    start_values : dict
        FMU variable -> start value set (in the FMU's units).
    signals : dict
        Semantic signal -> SI array, plus ``time`` [s].
    """

    fmu: Path
    mapping: object
    start_values: dict
    signals: dict


def run_fmu_experiment(inputs, experiment: str, signals, options: dict | None = None) -> ExperimentRun:
    """Simulate ``[experiments.<experiment>]`` of the car and read ``signals`` (SI).

    Parameters
    ----------
    inputs : carparam.stage.StageInputs
        The stage's inputs (the car, and the upstream results a ``stage:key`` source reads).
    experiment : str
        Experiment name (its ``<experiment>_fmu`` and ``<experiment>_mapping`` records are used).
    signals : sequence of str
        Semantic signals to record (each must be in the mapping's ``[signals]``).
    options : dict, optional
        The stage options a ``source = "option:<key>"`` may read.

    Raises
    ------
    InputFileError
        The mapping, a source or a start value (file, line, entry, value, expectation).
    FmuError
        A mapped variable the FMU lacks (all of them, with the closest names), or the simulation
        (failed, hung past its timeout or crashed: the FMU, the start values, the simulated time).
    """
    from carparam.fmu.batch import BatchCase, run_batch
    from carparam.fmu.description import check_variables
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.sources import mapping_resolver

    car = inputs.car
    fmu = inputs.file(f"{experiment}_fmu")
    mapping = read_experiment_mapping(inputs.file(f"{experiment}_mapping"))
    outputs = mapping.output_variables(list(signals))
    check_variables(fmu, outputs + mapping.fmu_variables, mapping_file=mapping.path)
    tyre_files = {"front": car.tyre_front.path, "rear": car.tyre_rear.path}
    resolve = mapping_resolver(mapping, car.vehicle, tyre_files, options, stages=inputs.upstream)
    start = mapping.start_values(resolve)
    check_variables(fmu, list(start), mapping_file=mapping.path)  # an open range as long as its list
    # in a guarded worker: a hang is killed after the mapping's timeout, a crash is reported
    (sim,) = run_batch(
        fmu,
        [BatchCase(start_values=start)],
        output=outputs,
        start_time=mapping.start_time,
        stop_time=mapping.stop_time,
        step_size=mapping.step_size,
        **mapping.run_limits(),
    )
    return ExperimentRun(fmu, mapping, start, mapping.to_semantic(sim, list(signals)))
