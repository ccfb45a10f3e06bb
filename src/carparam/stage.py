"""The stage contract: what every stage of carparam is, takes and returns (pure, no Prefect).

A stage is a small object (a subclass of :class:`Stage`) with

* ``name`` (also its ``[options.<name>]`` table in car.toml and its artefact folder),
* ``files``: the :class:`~carparam.inputs.CarInputs` records it reads (``"vehicle_xml"``,
  ``"static_fmu"``, ...; a trailing ``?`` marks an optional one),
* ``experiments``: the ``[experiments.<name>]`` it needs (a car without one skips the stage, with
  the reason logged),
* ``upstream``: the stages whose :class:`~carparam.results.StageResult` it reads (besides those
  its experiment mappings name as sources, ``source = "static:total_mass"``: see below),
* ``publishes``: the parameter names its result holds, where they are fixed (checked against the
  stage-result sources of other stages' mappings before anything runs),
* ``Options``: a :class:`~carparam.stage_options.StageOptions` model built from its car.toml table
  (:meth:`~carparam.stage_options.StageOptions.from_table`: unknown key, wrong type, out-of-range value ->
  :class:`~carparam.errors.InputFileError` naming car.toml, the table, the key, the value and what
  was expected),
* ``run(inputs, options) -> StageResult`` and ``figures(result, folder) -> [PNG paths]``.

The generic Prefect task (``tasks.stage_task.run_stage``) runs any stage: it builds the cache key
from :func:`~carparam.stage_key.stage_fingerprint` (input file sha256s, the options table, the vehicle values the stage
reads (:func:`~carparam.stage_key.vehicle_reads`), the values of :meth:`Stage.key_values`, the upstream results' sha256
and the hash of the carparam modules the stage's module imports, :func:`~carparam.code_key.module_closure`), runs the
stage on a view of the vehicle that refuses any other read (:func:`~carparam.stage_key.stage_car`), stores tables,
files, figures and the result JSON as artefacts with sidecars, and publishes the UI artifacts.
Adding a stage is one module here, one line in ``flows/full_car.py`` and one test
(``docs/architecture.md``).

The other parts of the contract have their own modules: :mod:`carparam.stage_options` (the options
model), :mod:`carparam.stage_sources` (stage results as mapping sources, the DAG checks and the run
order), :mod:`carparam.code_key` (the import closure: the code part of the key) and
:mod:`carparam.stage_key` (the vehicle values in the key, the car view, the fingerprint).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Generic, TypeVar, cast

from carparam.code_key import files_hash, stage_closure
from carparam.errors import InputFileError, StageError
from carparam.inputs import CarInputs
from carparam.io.car import ExperimentSpec
from carparam.results import StageResult
from carparam.stage_options import NoOptions, OptionExamples, StageOptions
from carparam.stage_sources import ResultSource, _fmu_mapping_path

__all__ = [
    "ExperimentSpec",
    "Stage",
    "StageInputs",
    "RunSettings",
    "UpstreamResult",
    "VEHICLE_RECORDS",
]

#: input records keyed by the vehicle values a stage reads (:func:`~carparam.stage_key.vehicle_key_values`), not by sha256
VEHICLE_RECORDS = ("vehicle_xml", "vehicle_mapping")


# ----------------------------------------------------------------------------- inputs of a run


@contextmanager
def _no_progress(total: int, what: str = "runs"):
    yield lambda done, total_: None


@dataclass(frozen=True)
class RunSettings:
    """Where and how fast a stage runs; never part of a cache key.

    Parameters
    ----------
    n_jobs : int
        Local worker processes of FMU sweeps.
    dask_address : str or None
        Dask scheduler of FMU sweeps.
    work_dir : pathlib.Path or None
        The car's output folder (finished sweep chunks are kept in ``<work_dir>/.chunks``).
    progress : callable
        ``progress(total, what)`` -> context manager yielding ``update(done, total)``.
    """

    n_jobs: int = 1
    dask_address: str | None = None
    work_dir: Path | None = None
    progress: Callable = _no_progress

    @property
    def chunk_cache(self) -> str | None:
        return None if self.work_dir is None else str(Path(self.work_dir) / ".chunks")


@dataclass(frozen=True)
class UpstreamResult:
    """The result of an upstream stage, with its artefacts (verified on read).

    Parameters
    ----------
    result : StageResult
        The upstream result (rebuilt from its JSON: no tables or files in memory).
    artefacts : dict
        ``what -> {"path", "sha256"}`` (paths relative to ``out_dir``).
    out_dir : pathlib.Path
        The car's output folder.
    """

    result: StageResult
    artefacts: dict
    out_dir: Path

    @property
    def published_name(self) -> str:
        """The upstream stage's name in parameters.json and the workbook (``aero_validation`` -> ``aero``)."""
        from carparam.registry import by_name

        return by_name(self.result.stage).published_name

    def path(self, what: str) -> Path:
        """The verified path of artefact ``what``.

        Raises
        ------
        StageError
            No such artefact, or it is missing or changed since it was written.
        """
        rec = self.artefacts.get(what)
        if rec is None:
            raise StageError(f"stage {self.result.stage} has no artefact {what!r}; it has {', '.join(self.artefacts)}")
        p = Path(self.out_dir) / rec["path"]
        if not (p.is_file() and hashlib.sha256(p.read_bytes()).hexdigest() == rec["sha256"]):
            raise StageError(
                f"{self.result.stage} artefact {rec['path']} is missing or changed since it was written; "
                "delete the output folder's .cache to regenerate it"
            )
        return p

    def read_table(self, what: str):
        """Artefact ``what`` (a CSV table) as a pandas DataFrame."""
        import pandas as pd

        return pd.read_csv(self.path(what))


@dataclass(frozen=True)
class StageInputs:
    """What :meth:`Stage.run` gets besides its options.

    Parameters
    ----------
    car : CarInputs
        The car (files, parsed vehicle, options tables).
    upstream : dict of str -> UpstreamResult
        The results of :attr:`Stage.upstream`.
    settings : RunSettings
        Fan-out and progress (not part of the result).
    """

    car: CarInputs
    upstream: dict = field(default_factory=dict)
    settings: RunSettings = RunSettings()

    def file(self, name: str) -> Path:
        """Path of the car's input record ``name`` (``vehicle_xml``, ``static_fmu`` ...).

        Raises
        ------
        StageError
            Through :func:`~carparam.stage_key.stage_car` (as ``run_stage`` builds the inputs): a record the stage does
            not declare in its ``files``.
        """
        return self.car.record(name).path


# ----------------------------------------------------------------------------- the stage


#: the options model a stage's :meth:`Stage.run` takes
OptionsT = TypeVar("OptionsT", bound=StageOptions)


class Stage(Generic[OptionsT]):
    """Base class of every stage (see the module docstring); ``Stage[MyOptions]`` types ``run``."""

    #: stage name (car.toml options table, artefact folder, Prefect task-run name)
    name: ClassVar[str] = ""
    #: one line for people (the flow's log, the docs)
    description: ClassVar[str] = ""
    #: CarInputs record names read (trailing ``?``: optional)
    files: ClassVar[tuple] = ()
    #: experiments the car must have (else the stage is skipped)
    experiments: ClassVar[tuple] = ()
    #: the keys of those of its experiments whose car.toml table is not ``fmu`` + ``mapping``
    experiment_specs: ClassVar[tuple[ExperimentSpec, ...]] = ()
    #: upstream stages whose results are read (the stages named by mapping sources come on top:
    #: :meth:`upstream_for`)
    upstream: ClassVar[tuple] = ()
    #: the names of the parameters its result publishes, where fixed (empty: known once it ran)
    publishes: ClassVar[tuple] = ()
    #: whether its experiment mappings may take start values from stage results (``static:total_mass``):
    #: the stages that run their FMU through :func:`carparam.fmu.experiment.run_fmu_experiment`
    reads_stage_results: ClassVar[bool] = False
    #: canonical vehicle parameters the stage's own code reads (keyed by value; see :func:`~carparam.stage_key.vehicle_reads`)
    vehicle_values: ClassVar[tuple] = ()
    #: ``[groups]`` of the vehicle mapping the stage reads (keyed by their canonical XML)
    vehicle_groups: ClassVar[tuple] = ()
    #: name of the stage in parameters.json / the workbook (default: ``name``)
    publish_as: ClassVar[str | None] = None
    #: a check of the workbook (validation, consistency), not a source of its parameters: when it
    #: fails, cannot run, or its result says ``metrics["check_failed"]``, the flow still publishes
    #: every parameter stage's result and exits "published, checks failed" (docs/architecture.md)
    check: ClassVar[bool] = False
    #: the options model
    Options: ClassVar[type[StageOptions]] = NoOptions
    #: bad options tables it refuses (``tests/tasks/test_stage_registry.py``); None: no options
    option_examples: ClassVar[OptionExamples | None] = None
    #: its workbook sheet is one column per published entry (``name [unit]``, a scalar in the first
    #: row: :func:`carparam.io.workbook.column_sheet`) instead of parameter rows, for a curve a spreadsheet
    #: model reads as it is (the traction curve)
    workbook_columns: ClassVar[bool] = False

    @property
    def published_name(self) -> str:
        return self.publish_as or self.name

    def options(self, car: CarInputs) -> OptionsT:
        """The stage's validated ``[options.<name>]`` (see :meth:`~carparam.stage_options.StageOptions.from_table`)."""
        # Options is the class OptionsT names (a ClassVar cannot be typed by the class's parameter)
        return cast(OptionsT, self.Options.from_table(car.stage_options(self.name), stage=self.name, path=car.car_toml))

    def skip_reason(self, car: CarInputs) -> str | None:
        """Why the stage cannot run for this car (a missing experiment), or None."""
        missing = [e for e in self.experiments if e not in car.experiments]
        if missing:
            return (
                f"the car has no {', '.join(f'[experiments.{e}]' for e in missing)} in {car.car_toml.name}; "
                f"the {self.name} stage needs {'it' if len(missing) == 1 else 'them'}"
            )
        return None

    def result_sources(self, car) -> list[ResultSource]:
        """The stage-result sources of this stage's experiment mappings (``static:total_mass``).

        Reads the mapping of every experiment of :attr:`experiments` that the car runs through an
        FMU (``car.experiments[name]``: :class:`~carparam.inputs.ExperimentInputs`, or the raw
        car.toml table of :func:`carparam.io.car.load_car`). One entry per source (an FMU range is one).

        Raises
        ------
        InputFileError
            A mapping that cannot be read.
        """
        from carparam.fmu.mapping import read_experiment_mapping

        out: dict[tuple, ResultSource] = {}
        for exp in self.experiments:
            path = _fmu_mapping_path(car.experiments.get(exp))
            if path is None:
                continue
            for p in read_experiment_mapping(path).stage_sources():
                entry = p.array or p.variable
                index = None if p.array is not None else p.index
                out.setdefault(
                    (entry, p.kind, p.key), ResultSource(self.name, p.kind, p.key, index, str(path), entry, p.line)
                )
        return list(out.values())

    def upstream_for(self, car) -> tuple:
        """:attr:`upstream` and the stages this car's experiment mappings read results of, in that order."""
        return tuple(dict.fromkeys(tuple(self.upstream) + tuple(s.stage for s in self.result_sources(car))))

    def input_records(self, car: CarInputs) -> dict:
        """``{name: FileRecord}`` of the files this stage reads."""
        have = car.records()
        out = {}
        for name in self.files:
            optional = name.endswith("?")
            name = name.rstrip("?")
            if name in have:
                out[name] = have[name]
            elif not optional:
                raise InputFileError(
                    f"the {self.name} stage needs input {name}; the car has {', '.join(have)}", car.car_toml
                )
        return out

    def key_values(self, car: CarInputs) -> dict:
        """JSON-able values besides files, options and vehicle values that change the result (part of the key).

        Default: none. The vehicle values the stage reads are keyed apart (:func:`~carparam.stage_key.vehicle_key_values`).
        """
        return {}

    @property
    def reads_vehicle(self) -> bool:
        """Whether the stage reads the vehicle XML (a vehicle record in :attr:`files`, or declared values)."""
        return bool(self.vehicle_values or self.vehicle_groups) or any(
            f.rstrip("?") in VEHICLE_RECORDS for f in self.files
        )

    def code_version(self) -> str:
        """Hash (16 hex) of the carparam modules of the code this stage runs (:func:`~carparam.code_key.stage_closure`)."""
        return files_hash(stage_closure(self))

    def run(self, inputs: StageInputs, options: OptionsT) -> StageResult:  # pragma: no cover - abstract
        raise NotImplementedError(f"stage {self.name} has no run()")

    def figures(self, result: StageResult, folder: Path) -> list:
        """Write the stage's PNG figures into ``folder``; return their paths (default: none)."""
        return []

    def __repr__(self) -> str:
        return f"<stage {self.name}>"
