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
* ``Options``: a :class:`StageOptions` model built from its car.toml table
  (:meth:`StageOptions.from_table`: unknown key, wrong type, out-of-range value ->
  :class:`~carparam.errors.InputFileError` naming car.toml, the table, the key, the value and what
  was expected),
* ``run(inputs, options) -> StageResult`` and ``figures(result, folder) -> [PNG paths]``.

The generic Prefect task (``tasks.stage_task.run_stage``) runs any stage: it builds the cache key
from :func:`stage_fingerprint` (input file sha256s, the options table, the vehicle values the stage
reads (:func:`vehicle_reads`), the values of :meth:`Stage.key_values`, the upstream results' sha256
and the hash of the carparam modules the stage's module imports, :func:`module_closure`), runs the
stage on a view of the vehicle that refuses any other read (:func:`stage_car`), stores tables,
files, figures and the result JSON as artefacts with sidecars, and publishes the UI artifacts.
Adding a stage is one module here, one line in ``flows/full_car.py`` and one test
(``docs/architecture.md``).

Vehicle values in the key
-------------------------
The vehicle XML and its mapping are not keyed by their sha256: a stage's key holds the SI values
(after the mapping, its units and the car's ``[vehicle_overrides]``) of exactly the canonical
parameters it reads, :func:`vehicle_reads`: those it declares in :attr:`Stage.vehicle_values`, the
``vehicle:`` sources of the ``[parameters]`` (FMU start values) of every experiment mapping it
reads, and the canonical XML of the ``[groups]`` elements it declares in :attr:`Stage.vehicle_groups`.
So an edit of ``front.brake_pad_friction`` reruns ``braking`` (and what reads its result), an
edit of a field no stage reads reruns nothing, and a value-identical edit (whitespace, a comment,
``0.50`` for ``0.5``, ``500 mm`` for ``0.5 m``) reruns nothing. The stage runs on a
:class:`~carparam.io.vehicle.VehicleView` holding only those values: reading any other one is a
:class:`~carparam.errors.StageError` naming it, never a result published under a key that does not
cover what it was computed from.

Stage results as mapping sources
--------------------------------
An experiment mapping may set an FMU start value from a published parameter of another stage
(``mass = { source = "static:total_mass" }``, ``"upshift_rpm[1..]" = { source =
"engine:shift_engine_speed", unit = "rpm" }``). :meth:`Stage.result_sources` lists them for a car,
:meth:`Stage.upstream_for` adds their stages to the DAG, and :func:`result_source_problems` checks
them against the flow's registry (an unknown stage, a key a stage with a fixed :attr:`Stage.publishes`
does not publish, a cycle with its path) before anything runs. The cache key holds the **values**
read (:func:`result_values`, the fingerprint's ``result_values``), not the whole upstream result:
a change of ``static.total_mass`` reruns the consumer, a static rerun with the same total mass
does not.

Cache keys from the import closure
----------------------------------
The code part of a stage's key is the sha256 of the source bytes of the carparam modules of the
code it runs (:func:`stage_closure`, found with :mod:`ast`, never by importing): its module, what
that imports at module level and what the definitions its class uses import inside their bodies,
transitively. A name taken from a package counts as the submodule its ``__init__`` re-exports it
from; the contract modules (this one, :mod:`carparam.inputs`) are hashed without following what
they import to read the car folder (whose content enters the key by value); a stage that reads the
vehicle XML gets the XML reader's closure. Comment-only and docstring edits of a module in the
closure DO count (the bytes are hashed: simple, and never stale); edits of modules outside the
closure never rerun the stage.
"""

from __future__ import annotations

import ast
import hashlib
import json
import threading
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Generic, Self, TypeVar, cast

from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator
from pydantic_core import ErrorDetails, PydanticCustomError

from carparam.errors import InputFileError, StageError
from carparam.inputs import CarInputs
from carparam.io.car import ExperimentSpec
from carparam.results import StageResult

__all__ = [
    "StageOptions",
    "NoOptions",
    "OptionExamples",
    "ExperimentSpec",
    "Stage",
    "StageInputs",
    "RunSettings",
    "UpstreamResult",
    "module_closure",
    "stage_closure",
    "closure_hash",
    "files_hash",
    "stage_fingerprint",
    "fingerprint_key",
    "ResultSource",
    "result_values",
    "result_source_problems",
    "order_stages",
    "vehicle_reads",
    "vehicle_key_values",
    "stage_car",
    "VEHICLE_RECORDS",
]

#: input records keyed by the vehicle values a stage reads (:func:`vehicle_key_values`), not by sha256
VEHICLE_RECORDS = ("vehicle_xml", "vehicle_mapping")

_SRC = Path(__file__).resolve().parent  # src/carparam


# ----------------------------------------------------------------------------- options


def _describe_expected(err: ErrorDetails) -> str:
    ctx = err.get("ctx") or {}
    if err["type"] == "extra_forbidden":
        return "unknown option"
    if "expected" in ctx:
        return f"expected {ctx['expected']}"
    return err["msg"][0].lower() + err["msg"][1:] if err.get("msg") else err["type"]


def _leaf_types(annotation) -> set:
    """The plain types an annotation admits (``tuple[float, ...] | None`` -> {float, NoneType})."""
    import typing

    args = typing.get_args(annotation)
    if not args:
        return {annotation}
    out: set = set()
    for a in args:
        if a is not Ellipsis:
            out |= _leaf_types(a)
    return out


_NUMBERS = {int, float}


def _strict_problem(value, leaves: set) -> str | None:
    """What a field admitting ``leaves`` expects where ``value`` would need a conversion, or None.

    ``"number"``, ``"integer"``, ``"boolean (true or false)"``, with ``" (write it without quotes)"`` for a string.
    """
    quoted = " (write it without quotes)" if isinstance(value, str) else ""
    if isinstance(value, (str, bool)) and type(value) not in leaves and leaves & _NUMBERS:
        return ("number" if float in leaves else "integer") + quoted
    if isinstance(value, (str, int, float)) and type(value) not in leaves and bool in leaves - _NUMBERS:
        if not leaves & _NUMBERS:
            return "boolean (true or false)" + quoted
    return None


class StageOptions(BaseModel):
    """Base of every stage's options: frozen, unknown keys refused, no value converted by type.

    Subclasses declare fields with types, defaults and bounds (``Field(gt=0)``); cross-field checks
    go in a ``model_validator(mode="after")`` raising ``ValueError``. Build from car.toml with
    :meth:`from_table`. ``model_json_schema()`` gives the schema of the UI's run form. Every field is
    strict without declaring it: a quoted number (``max_pressure_bar = "120"``), a boolean where a
    number is expected or a number where a boolean is, as a value or as an item of a list option
    (``load_factors = [1.0, "1.2"]``), is refused, never converted. An integer for a float field
    stays accepted (TOML writes ``120`` for ``120.0``), and a list for a tuple field.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _strict_values(cls, value, info: ValidationInfo):
        if info.field_name is None:
            return value
        leaves = _leaf_types(cls.model_fields[info.field_name].annotation)
        if isinstance(value, (list, tuple)):
            for i, item in enumerate(value, 1):
                expected = None if isinstance(item, (list, tuple, dict)) else _strict_problem(item, leaves)
                if expected is not None:
                    raise PydanticCustomError(
                        "strict_item",
                        "item {i} = {item} is a {kind}; expected a {want}",
                        {"i": i, "item": repr(item), "kind": type(item).__name__, "want": expected},
                    )
            return value
        expected = None if isinstance(value, dict) else _strict_problem(value, leaves)
        if expected is not None:
            noun, _, quoted = expected.partition(" (write")
            raise PydanticCustomError(
                "strict_value",
                "input should be a valid {noun}, not a {kind}{quoted}",
                {"noun": noun, "kind": type(value).__name__, "quoted": f" (write{quoted}" if quoted else ""},
            )
        return value

    @classmethod
    def from_table(cls, table: dict | None, *, stage: str, path=None) -> Self:
        """Validate ``[options.<stage>]``.

        Parameters
        ----------
        table : dict or None
            The raw table from car.toml.
        stage : str
            Stage name (for the message).
        path : path, optional
            The car.toml, named in the message.

        Raises
        ------
        InputFileError
            One message listing every problem: ``[options.<stage>] <key> = <value>: <what was
            expected>``.
        """
        table = dict(table or {})
        try:
            return cls.model_validate(table)
        except ValidationError as exc:
            problems = []
            for err in exc.errors():
                loc = ".".join(str(p) for p in err["loc"])
                if err["type"] == "extra_forbidden":
                    known = ", ".join(cls.model_fields)
                    problems.append(
                        f"[options.{stage}] {loc} = {err['input']!r}: unknown option; expected one of "
                        f"{known or '(none: this stage takes no options)'}"
                    )
                elif err["type"] == "missing":
                    problems.append(
                        f"[options.{stage}] {loc} missing; expected a value "
                        f"({cls.model_fields[loc].description or 'required'})"
                        if loc in cls.model_fields
                        else f"[options.{stage}] {loc} missing"
                    )
                elif loc:
                    problems.append(f"[options.{stage}] {loc} = {err['input']!r}: {_describe_expected(err)}")
                else:  # a cross-field check (or a nested reader's own message)
                    msg = err["msg"].removeprefix("Value error, ")
                    problems.append(msg if msg.startswith(f"[options.{stage}]") else f"[options.{stage}]: {msg}")
            raise InputFileError("; ".join(problems), path) from None


class NoOptions(StageOptions):
    """A stage without options: any key in its table is an error."""


@dataclass(frozen=True)
class OptionExamples:
    """Two bad entries of a stage's options table, which the registry test expects refused.

    Parameters
    ----------
    wrong_type : tuple
        ``(key, value)``: a value of the wrong type (a list where a number is expected, ...).
    out_of_range : tuple
        ``(key, value, expected)``: a value outside the bounds and pydantic's words for them
        (``"greater than 0"``).
    """

    wrong_type: tuple
    out_of_range: tuple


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
            Through :func:`stage_car` (as ``run_stage`` builds the inputs): a record the stage does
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
    #: canonical vehicle parameters the stage's own code reads (keyed by value; see :func:`vehicle_reads`)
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
        """The stage's validated ``[options.<name>]`` (see :meth:`StageOptions.from_table`)."""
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

        Default: none. The vehicle values the stage reads are keyed apart (:func:`vehicle_key_values`).
        """
        return {}

    @property
    def reads_vehicle(self) -> bool:
        """Whether the stage reads the vehicle XML (a vehicle record in :attr:`files`, or declared values)."""
        return bool(self.vehicle_values or self.vehicle_groups) or any(
            f.rstrip("?") in VEHICLE_RECORDS for f in self.files
        )

    def code_version(self) -> str:
        """Hash (16 hex) of the carparam modules of the code this stage runs (:func:`stage_closure`)."""
        return files_hash(stage_closure(self))

    def run(self, inputs: StageInputs, options: OptionsT) -> StageResult:  # pragma: no cover - abstract
        raise NotImplementedError(f"stage {self.name} has no run()")

    def figures(self, result: StageResult, folder: Path) -> list:
        """Write the stage's PNG figures into ``folder``; return their paths (default: none)."""
        return []

    def __repr__(self) -> str:
        return f"<stage {self.name}>"


# ----------------------------------------------------------------------------- stage results as sources


@dataclass(frozen=True)
class ResultSource:
    """One stage-result source of an experiment mapping (``source = "static:total_mass"``).

    Parameters
    ----------
    consumer : str
        The stage whose experiment mapping holds it.
    stage, key : str
        The stage read and its published parameter.
    index : int or None
        1-based element of a list parameter (``engine:shift_engine_speed[2]``), else None.
    mapping : str
        The mapping file.
    entry : str
        The ``[parameters]`` entry (an FMU variable or a range key).
    line : int or None
        Its line in the mapping file.
    """

    consumer: str
    stage: str
    key: str
    index: int | None
    mapping: str
    entry: str
    line: int | None = None

    @property
    def source(self) -> str:
        return f"{self.stage}:{self.key}" + ("" if self.index is None else f"[{self.index}]")

    @property
    def where(self) -> str:
        """``mapping.toml:12: [parameters] mass = static:total_mass`` (the start of a message)."""
        at = self.mapping if self.line is None else f"{self.mapping}:{self.line}"
        return f"{at}: [parameters] {self.entry} = {self.source}"


def _fmu_mapping_path(entry) -> Path | None:
    """The mapping of an experiment run through an FMU (None: no such experiment, or the CSV route)."""
    if entry is None:
        return None
    if isinstance(entry, dict):  # the raw car.toml table (carparam.io.car.load_car)
        return Path(entry["mapping"]) if entry.get("fmu") is not None and entry.get("mapping") is not None else None
    if getattr(entry, "fmu", None) is None or getattr(entry, "mapping", None) is None:
        return None
    return Path(entry.mapping.path)


def result_values(sources, upstream: dict) -> dict:
    """The values a stage reads from other stages' results: the ``result_values`` of its cache key.

    Parameters
    ----------
    sources : list of ResultSource
        :meth:`Stage.result_sources`.
    upstream : dict
        Stage name -> its ``run_stage`` result (``{"result": {"parameters": {key: {"value",
        "unit"}}}}``) or a :class:`~carparam.results.StageResult`.

    Returns
    -------
    dict
        ``"stage:key[index]"`` -> ``{"value", "unit"}`` as published (the element of a list where an
        index is given and inside the list; otherwise the whole value). A key the result lacks maps
        to None (the stage then fails with the message of :func:`carparam.io.sources.published_value`).
    """
    out: dict = {}
    for src in sources:
        up = upstream.get(src.stage)
        if up is None:
            continue
        if isinstance(up, dict):
            params = (up.get("result") or {}).get("parameters") or {}
            p = params.get(src.key)
            rec = None if p is None else {"value": p.get("value"), "unit": p.get("unit")}
        else:
            e = getattr(up, "result", up).parameter_table().get(src.key)
            rec = None if e is None else {"value": e.get("value"), "unit": e.get("unit")}
        if rec is not None and src.index is not None and isinstance(rec["value"], list):
            if 1 <= src.index <= len(rec["value"]):
                rec = {"value": rec["value"][src.index - 1], "unit": rec["unit"]}
        out[src.source] = rec
    return dict(sorted(out.items()))


def result_source_problems(stages, car) -> list[str]:
    """Every problem of the stage-result sources of a car's mappings, checked against the registry.

    A source naming a stage that does not exist (with the closest names), a key that a stage with
    a fixed :attr:`Stage.publishes` does not publish, and a cycle (a stage's experiment reading its
    own result or that of a stage downstream of it), with the cycle's path. Keys of a stage
    without a fixed list are checked when the value is read (:func:`carparam.io.sources.published_value`).

    Parameters
    ----------
    stages : sequence of Stage
        The flow's registry.
    car : CarInputs or compatible
        Anything with ``experiments`` (see :meth:`Stage.result_sources`).

    Returns
    -------
    list of str
        One full message per problem (mapping file, line, entry, what was expected).
    """
    from carparam.io.car import closest

    by_name = {s.name: s for s in stages}
    problems: list[str] = []
    deps: dict[str, tuple] = {}
    via: dict[tuple, ResultSource] = {}
    for s in stages:
        if s.skip_reason(car) is not None:
            deps[s.name] = tuple(s.upstream)
            continue
        good = []
        for src in s.result_sources(car):
            if not s.reads_stage_results:
                able = ", ".join(x.name for x in stages if x.reads_stage_results) or "none"
                problems.append(
                    f"{src.where}: the {s.name} stage does not read stage results in its mappings; expected "
                    f"a source vehicle, tir.front, tir.rear, option or value (stages that read stage results: {able})"
                )
                continue
            if src.stage not in by_name:
                problems.append(
                    f"{src.where}: no stage {src.stage!r}{closest(src.stage, by_name)}; expected a source kind "
                    f"vehicle, tir.front, tir.rear, option, value or a stage: {', '.join(by_name)}"
                )
                continue
            target = by_name[src.stage]
            if target.publishes and src.key not in target.publishes:
                problems.append(
                    f"{src.where}: the {src.stage} stage publishes no {src.key!r}{closest(src.key, target.publishes)}; "
                    f"it publishes {', '.join(target.publishes)}"
                )
            good.append(src)
            via.setdefault((s.name, src.stage), src)
        deps[s.name] = tuple(dict.fromkeys(tuple(s.upstream) + tuple(x.stage for x in good)))
    reported: set = set()
    for (consumer, target), src in via.items():
        path = _path(deps, target, consumer)
        if path is None:
            continue
        cycle = [consumer, *path]
        key = frozenset(zip(cycle, cycle[1:]))
        if key in reported:
            continue
        reported.add(key)
        what = (
            "its own result"
            if target == consumer
            else f"the result of stage {target}, which is downstream of {consumer}"
        )
        problems.append(
            f"{src.where}: stage {consumer} would read {what}: cycle {' -> '.join(cycle)}; expected a "
            f"source from a stage that runs before {consumer}"
        )
    return problems


def _path(deps: dict, start: str, goal: str) -> list[str] | None:
    """A dependency path ``start -> ... -> goal`` (``deps``: stage -> the stages it reads), or None."""
    todo, seen = [[start]], set()
    while todo:
        path = todo.pop(0)
        if path[-1] == goal:
            return path
        for nxt in deps.get(path[-1], ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append([*path, nxt])
    return None


def order_stages(stages, deps: dict) -> list:
    """``stages`` so that each comes after the stages it reads (``deps``), else in the given order.

    Raises
    ------
    StageError
        A cycle (found by :func:`result_source_problems` before, so a programming error here).
    """
    names = {s.name for s in stages}
    done: list = []
    placed: set = set()
    pending = list(stages)
    while pending:
        for s in pending:
            if all(d in placed or d not in names for d in deps.get(s.name, ())):
                done.append(s)
                placed.add(s.name)
                pending.remove(s)
                break
        else:
            raise StageError(f"stages {', '.join(s.name for s in pending)} depend on each other (a cycle)")
    return done


# ----------------------------------------------------------------------------- import closure

#: modules hashed into every key that holds them, whose imports are not followed: the stage contract
#: (what it imports reads the car folder, whose content enters the key by value: files by sha256, the
#: options table, the vehicle values)
CONTRACT_MODULES = ("carparam.stage", "carparam.inputs")
#: modules never part of a key: the list of stages (which stages exist changes no stage's result)
UNKEYED_MODULES = ("carparam.registry",)
#: the reader whose output a stage that reads the vehicle XML gets (keyed by value, code by closure)
VEHICLE_READER = "carparam.io.vehicle"


def _module_file(module: str, root: Path) -> Path | None:
    parts = module.split(".")
    if parts[0] != "carparam":
        return None
    base = root.joinpath(*parts[1:])
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


_PARSE_LOCK = threading.Lock()  # ast.parse is not thread-safe in CPython 3.11 (concurrent stages)
_TREES: dict = {}  # (path, sha256 of the source) -> ast tree


def _tree(path: Path) -> ast.Module:
    source = path.read_bytes()
    key = (str(path), hashlib.sha256(source).hexdigest())
    with _PARSE_LOCK:
        if key not in _TREES:
            _TREES[key] = ast.parse(source, filename=str(path))
        return _TREES[key]


def _from_base(node: ast.ImportFrom, package: str) -> str:
    if not node.level:
        return node.module or ""
    base_parts = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(base_parts + ([node.module] if node.module else []))


def _reexport(init: Path, name: str, package: str) -> str | None:
    """The module a package ``__init__`` takes ``name`` from (``from .maps import AeroMap``), or None."""
    for node in _tree(init).body:
        if isinstance(node, ast.ImportFrom) and any((a.asname or a.name) == name for a in node.names):
            base = _from_base(node, package)
            return f"{base}.{name}" if _module_file(f"{base}.{name}", init.parents[1]) else base
    return None


def _resolve(base: str, name: str, root: Path) -> str:
    """The module ``from base import name`` runs code of: ``base.name`` if a module, the submodule
    a package re-exports ``name`` from, else ``base`` itself."""
    if _module_file(f"{base}.{name}", root) is not None:
        return f"{base}.{name}"
    path = _module_file(base, root)
    if path is not None and path.name == "__init__.py":
        return _reexport(path, name, base) or base
    return base


def _imports_in(nodes, package: str, root: Path) -> list[str]:
    """Modules imported anywhere inside ``nodes`` (``from a import b``: ``a.b`` where a module)."""
    names = []
    for top in nodes:
        for node in ast.walk(top):
            if isinstance(node, ast.Import):
                names += [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _from_base(node, package)
                names += [_resolve(base, a.name, root) for a in node.names]
    return names


def _package_of(module: str, path: Path) -> str:
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def module_closure(module: str, *, root: str | Path | None = None) -> list[Path]:
    """The carparam source files that ``module`` imports, transitively (sorted).

    Follows ``import carparam.x``, ``from carparam.x import y`` and relative imports anywhere in a
    module (also inside functions), through :mod:`ast`. A name taken from a package (``from
    carparam.aero import AeroMap``) counts as the submodule its ``__init__`` re-exports it from, so
    a package's other modules stay out; a package's ``__init__`` is in only where a name is defined
    there. :data:`CONTRACT_MODULES` are in, their imports not followed; :data:`UNKEYED_MODULES` are
    out.

    Parameters
    ----------
    module : str
        Dotted name, e.g. ``"carparam.stages.static"``.
    root : path, optional
        The ``carparam`` package folder (default: this installation's).
    """
    root = _SRC if root is None else Path(root)
    return _closure([module], root)


def _closure(todo: list[str], root: Path) -> list[Path]:
    seen: set = set()
    files: set = set()
    while todo:
        mod = todo.pop()
        if mod in seen or mod in UNKEYED_MODULES:
            continue
        seen.add(mod)
        path = _module_file(mod, root)
        if path is None:
            continue
        files.add(path)
        if mod not in CONTRACT_MODULES:
            todo += _imports_in([_tree(path)], _package_of(mod, path), root)
    return sorted(files)


def _reachable(tree: ast.Module, start: str) -> list[ast.AST]:
    """The module-level definitions ``start`` uses, transitively (itself included)."""
    defs: dict[str, ast.AST] = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defs[node.name] = node
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        defs[n.id] = node
    todo, seen = [start], set()
    while todo:
        name = todo.pop()
        if name in seen or name not in defs:
            continue
        seen.add(name)
        todo += [n.id for n in ast.walk(defs[name]) if isinstance(n, ast.Name)]
    return [defs[n] for n in seen]


def stage_closure(stage: Stage, *, root: str | Path | None = None) -> list[Path]:
    """The carparam source files of the code that ``stage`` runs (sorted): its code key.

    Its module, what the module imports at module level, what the definitions its class uses
    (methods, helpers, options models, transitively) import inside their bodies, each with its
    :func:`module_closure`; and :data:`VEHICLE_READER`'s closure where the stage reads the vehicle
    XML. Of a module holding several stages (``carparam/stages/aero.py``), each stage's key thus
    covers its own imports only: the training's code is not in the validation's key.
    """
    root = _SRC if root is None else Path(root)
    module = type(stage).__module__
    path = _module_file(module, root)
    if path is None:
        raise StageError(f"stage {stage.name}: module {module} is not a carparam module under {root}")
    tree = _tree(path)
    package = _package_of(module, path)
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    used = _reachable(tree, type(stage).__name__)
    todo = _imports_in(top, package, root) + _imports_in(used, package, root)
    if stage.reads_vehicle:
        todo.append(VEHICLE_READER)
    return sorted({path, *_closure(todo, root)})


def files_hash(files: list[Path], root: str | Path | None = None) -> str:
    """sha256 (16 hex) of source files (relative path + bytes of each)."""
    root_path = _SRC if root is None else Path(root)
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(root_path).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def closure_hash(module: str, *, root: str | Path | None = None) -> str:
    """sha256 (16 hex) of the files of :func:`module_closure` (relative path + bytes of each)."""
    return files_hash(module_closure(module, root=root), root)


# ----------------------------------------------------------------------------- vehicle values


def _mapping_vehicle_sources(path: Path) -> set[str]:
    """Canonical parameters named by ``vehicle:`` sources in an experiment mapping's ``[parameters]``."""
    from carparam.io.tomlfile import read_toml

    if "parameters" not in read_toml(path):  # CSV column mappings, mappings without start values
        return set()
    from carparam.fmu.mapping import read_experiment_mapping

    return {p.key for p in read_experiment_mapping(path).parameters.values() if p.kind == "vehicle"}


def vehicle_reads(stage: Stage, car: CarInputs) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The vehicle parameters and groups ``stage`` reads: ``(parameters, groups)``, each sorted.

    Parameters: the stage's :attr:`Stage.vehicle_values` plus every ``vehicle:`` source of the
    ``[parameters]`` table (FMU start values) of each experiment mapping among its input files.
    Groups: its :attr:`Stage.vehicle_groups`. A stage that reads neither reads nothing of the
    vehicle XML, whatever its ``files`` say.
    """
    names = set(stage.vehicle_values)
    for rec_name, rec in stage.input_records(car).items():
        if rec_name.endswith("_mapping") and rec_name not in VEHICLE_RECORDS:
            names |= _mapping_vehicle_sources(rec.path)
    return tuple(sorted(names)), tuple(sorted(stage.vehicle_groups))


def _key_value(value):
    """A vehicle value as exact JSON data (arrays as nested lists of floats, absent as None)."""
    if value is None or isinstance(value, str):
        return value
    import numpy as np

    arr = np.asarray(value, dtype=float)
    return float(arr) if arr.ndim == 0 else arr.tolist()


def vehicle_key_values(stage: Stage, car: CarInputs) -> dict:
    """The vehicle part of ``stage``'s cache key: the values it reads (:func:`vehicle_reads`).

    Returns
    -------
    dict
        ``{"parameters": {name: SI value (None: absent)}, "groups": {name: canonical XML (None:
        absent)}}``; empty when the stage reads nothing of the vehicle.
    """
    from carparam.io.vehicle import group_text

    names, groups = vehicle_reads(stage, car)
    if not (names or groups):
        return {}
    return {
        "parameters": {n: _key_value(car.vehicle.get(n)) for n in names},
        "groups": {g: group_text(car.vehicle, g) for g in groups},
    }


def stage_car(stage: Stage, car: CarInputs) -> CarInputs:
    """``car`` as ``stage`` may read it: only what its key covers.

    Its vehicle holds only the values and groups of :func:`vehicle_reads`; its :meth:`~carparam.inputs.
    CarInputs.record` (and so :meth:`StageInputs.file`) hands out only the records of the stage's
    ``files``; any other read is a :class:`~carparam.errors.StageError` naming the stage.
    """
    from dataclasses import replace

    names, groups = vehicle_reads(stage, car)
    view = car.vehicle.view(
        names,
        groups,
        reader=f"stage {stage.name}",
        declare=f"{type(stage).__name__}.vehicle_values / vehicle_groups",
    )
    readable = tuple(f.rstrip("?") for f in stage.files)
    return replace(car, vehicle=view, readable=readable, reader=f"stage {stage.name}")


# ----------------------------------------------------------------------------- cache key


def stage_fingerprint(
    stage: Stage,
    car: CarInputs,
    upstream: dict | None = None,
    *,
    options: dict | None = None,
    results: dict | None = None,
) -> dict:
    """Everything that decides a stage's result, as JSON-able data (paths left out).

    Parameters
    ----------
    stage : Stage
        The stage.
    car : CarInputs
        The car.
    upstream : dict, optional
        Upstream stage -> its content key (published table, code version, table and file contents).
    options : dict, optional
        The options table (default: the car's ``[options.<stage>]``).
    results : dict, optional
        The values read from other stages' results through mapping sources (:func:`result_values`).

    Returns
    -------
    dict
        ``stage``, ``code`` (import-closure hash), ``files`` (name -> sha256, the vehicle XML and
        its mapping left out), ``vehicle`` (:func:`vehicle_key_values`: the values read from them),
        ``options``, ``values`` (:meth:`Stage.key_values`), ``upstream`` and, where the stage's
        mappings read stage results, ``result_values``.
    """
    fp = {
        "stage": stage.name,
        "code": stage.code_version(),
        "files": {k: r.sha256 for k, r in stage.input_records(car).items() if k not in VEHICLE_RECORDS},
        "vehicle": vehicle_key_values(stage, car),
        "options": car.stage_options(stage.name) if options is None else dict(options),
        "values": stage.key_values(car),
        "upstream": dict(sorted((upstream or {}).items())),
    }
    if results:  # only for stages whose mappings read stage results: the other keys keep their shape
        fp["result_values"] = dict(sorted(results.items()))
    return fp


def fingerprint_key(fingerprint: dict) -> str:
    """sha256 hex of a :func:`stage_fingerprint` (the cache key)."""
    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True, default=str).encode()).hexdigest()
