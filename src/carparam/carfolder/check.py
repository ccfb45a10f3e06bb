"""``carparam check``: validate a car folder without running anything heavy.

Reads ``car.toml``, the vehicle XML through its mapping, every experiment mapping (checked
against its FMU's model description: no simulation), the ``.tir`` files, the CSVs and every
stage's ``[options.<stage>]`` table, and collects **every** problem instead of stopping at the
first. Each problem is the message of the reader's own error (file, line where known, field,
value seen, expectation, closest names). It also says which stages will run and which are
skipped and why (with the planner the flow uses, passed in: carparam does not import the flow).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from carparam.errors import CarparamError, InputFileError, VehicleParameterError

__all__ = ["CarCheck", "check_car", "mapping_signal_problems"]


@dataclass(frozen=True)
class CarCheck:
    """The outcome of :func:`check_car`.

    Parameters
    ----------
    folder : pathlib.Path
        The car folder checked.
    problems : list of str
        Every problem found, each a full message naming the file.
    run : list of str
        Stages that will run (empty when car.toml itself could not be read).
    skipped : dict of str -> str
        Stage name -> why it is skipped (e.g. the car.toml experiment that would enable it).
    notes : list of str
        What could not be checked and why (e.g. the ``.tir`` files, when the XML naming them
        has problems).
    warnings : dict of str -> list of str
        Experiment -> what the user should look at but that does not stop a run: the FMU's own
        built-in start values that the mapping does not set and the workbook also publishes
        (:func:`carparam.fmu.builtin_values.builtin_published_values`); a reference FMU built from
        older files than the car's (which to rebuild and how: :func:`carparam.runs.stale.stale_fmu_warnings`).
    """

    folder: Path
    problems: list = field(default_factory=list)
    run: list = field(default_factory=list)
    skipped: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    warnings: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems

    def raise_if_problems(self) -> None:
        """Raise one :class:`InputFileError` holding every problem (one problem: its message as is).

        Raises
        ------
        InputFileError
            :attr:`problems` is not empty.
        """
        if len(self.problems) == 1:
            raise InputFileError(self.problems[0])
        if self.problems:
            raise InputFileError(
                f"{len(self.problems)} problems in car {self.folder}:\n  - "
                + "\n  - ".join(p.replace("\n", "\n    ") for p in self.problems)
            )

    def summary(self) -> str:
        """The text ``carparam check`` prints."""
        lines = [f"car {self.folder}:"]
        if self.problems:
            lines.append(f"{len(self.problems)} problem(s):")
            lines += [f"  - {p}".replace("\n", "\n    ") for p in self.problems]
        else:
            lines.append("no problems found")
        lines += [f"note: {n}" for n in self.notes]
        lines += [f"warning: {w}" for ws in self.warnings.values() for w in ws]
        if self.run or self.skipped:
            lines.append("stages that will run: " + (", ".join(self.run) or "none"))
            lines += [f"stage {n} skipped: {r}" for n, r in self.skipped.items()]
        return "\n".join(lines)


def _messages(exc: CarparamError) -> list[str]:
    if isinstance(exc, VehicleParameterError) and len(exc.problems) > 1:
        where = f"{exc.path}: " if exc.path else ""
        return [where + p for p in exc.problems]
    problems = getattr(exc, "problems", None)  # e.g. the planner's stage-result source problems
    if isinstance(problems, list) and len(problems) > 1:
        return [str(p) for p in problems]
    return [str(exc)]


def _signal_dimensions(si: str) -> set[str]:
    from carparam.units import dimension

    return {dimension(u) for u in si.split(" or ")}


def mapping_signal_problems(experiment: str, mapping) -> list[str]:
    """What an experiment mapping lacks or gets wrong for its stage, before any FMU runs.

    Every required signal and input of :data:`carparam.signals.EXPERIMENT_SIGNALS` that the
    mapping does not map (all of them in one message, with their meanings), the steer of a
    steered axle, every mapped signal whose unit is of another dimension than the stage's, and
    every FMU variable that two signals (or two inputs) read.

    Parameters
    ----------
    experiment : str
        The experiment's name in car.toml (``static``, ``acceleration``, ...).
    mapping : carparam.fmu.mapping.ExperimentMapping
        Its parsed mapping.

    Returns
    -------
    list of str
        One full message per problem, each naming the mapping file.
    """
    from carparam.signals import EXPERIMENT_SIGNALS
    from carparam.units import UnitError, article, dimension

    signals = EXPERIMENT_SIGNALS.get(experiment)
    if signals is None:
        return []
    where = f"{mapping.path}: "
    inputs = mapping.extra.get("inputs") or {}
    mapped = {"signals": mapping.signals, "inputs": inputs}
    problems = []
    for section in ("inputs", "signals"):
        needed = [
            s
            for s in signals
            if s.section == section and (s.required or (s.name == "steer" and experiment == "suspension_front"))
        ]
        missing = [s for s in needed if s.name not in mapped[section]]
        if missing:
            problems.append(
                where
                + f"[{section}] lacks {len(missing)} required {section[:-1]}(s) of experiment {experiment}: "
                + ", ".join(f"{s.name} [{s.unit}]" for s in missing)
                + "; expected each mapped to an FMU variable (docs/fmu-mapping.md: their meanings)"
            )
    for s in signals:
        entry = mapped[s.section].get(s.name)
        if entry is None:
            continue
        stated = entry.unit_stated if hasattr(entry, "unit_stated") else "unit" in (entry or {})
        if not stated:
            continue  # no unit: the stage's SI unit as it is
        unit = entry.unit if hasattr(entry, "unit") else str(entry["unit"])
        try:
            dim = dimension(unit)
        except UnitError:
            continue  # the mapping reader reports an unknown unit itself
        if dim not in _signal_dimensions(s.unit):
            problems.append(
                where
                + f"[{s.section}] {s.name}: unit {unit!r} is {article(dim)}; expected "
                + " or ".join(article(d) for d in sorted(_signal_dimensions(s.unit)))
                + f" (e.g. {s.unit.split(' or ')[0]!r}) for {s.description}"
            )
    for section, table in mapped.items():
        by_variable: dict[str, list[str]] = {}
        for name, entry in table.items():
            var = entry.variable if hasattr(entry, "variable") else (entry or {}).get("variable")
            if isinstance(var, str):
                by_variable.setdefault(var, []).append(name)
        for var, names in by_variable.items():
            if len(names) > 1:
                problems.append(
                    where + f"[{section}] {', '.join(names)} all read FMU variable {var!r}; expected one "
                    "variable per signal (a copied line not yet edited?)"
                )
    return problems


def _group_problems(car, stages) -> list[str]:
    """The ``[groups]`` XML elements the stages that run read (``aero``: the aero map), unmapped or absent.

    Read from the mapping and the XML alone, so that they are listed beside the XML's other problems.
    """
    from carparam.io.vehicle import read_vehicle_mapping
    from carparam.io.xmlsafe import parse_xml

    readers: dict[str, list[str]] = {}
    for s in stages:
        for group in getattr(s, "vehicle_groups", ()):
            readers.setdefault(group, []).append(s.name)
    if not readers:
        return []
    try:
        groups = read_vehicle_mapping(car.vehicle_mapping).groups
        root = parse_xml(car.vehicle_xml).root
    except CarparamError:
        return []  # an unreadable mapping or XML is reported by its own reader
    out = []
    for group, names in readers.items():
        path = groups.get(group)
        if path is None:
            seen = f"[groups] has no {group!r}"
        elif root.find(path) is None:
            seen = f"[groups] {group} = {path!r}: no such element in {Path(car.vehicle_xml).name}"
        else:
            continue
        out.append(
            f"{car.vehicle_mapping}: {seen}; stage(s) {', '.join(names)} read it: expected "
            f"[groups] {group} = the path of the XML element that holds it (docs/vehicle-xml.md)"
        )
    return out


def check_car(folder: str | os.PathLike, stages=(), plan=None) -> CarCheck:
    """Check a car folder and report every problem at once.

    Parameters
    ----------
    folder : path
        The car folder (with ``car.toml``).
    stages : sequence of carparam.stage.Stage
        The flow's registry; the options tables of those that will run are validated.
    plan : callable, optional
        ``plan(car, stages) -> (to_run, {skipped: reason})`` (``flows.full_car.plan_stages``);
        ``car`` offers ``experiments`` and ``car_toml``. Without it no stage plan is given.

    Returns
    -------
    CarCheck
    """
    from carparam.io.car import load_car

    folder = Path(folder)
    found = _Problems()
    # the experiments run by stages that may set start values from stage results (the others, e.g.
    # the vehicle-dynamics truth model, keep their own numbers on purpose)
    mappable = {e for s in stages if getattr(s, "reads_stage_results", False) for e in s.experiments}
    car = found.attempt(load_car, folder)
    if car is None:
        return CarCheck(folder, found.problems)
    car_toml = car.folder / "car.toml"
    notes: list[str] = []
    warnings: dict[str, list[str]] = {}
    if not _check_vehicle(car, found):
        notes.append("the .tir files were not checked: the vehicle XML that names them has problems")
    for name, entry in car.experiments.items():
        builtin = _check_experiment(name, entry, car_toml, name in mappable, found)
        if builtin:
            warnings[name] = builtin
    from carparam.runs.stale import stale_fmu_warnings

    for name, message in (found.attempt(stale_fmu_warnings, car.folder, car.id, car.experiments) or {}).items():
        warnings.setdefault(name, []).append(message)  # a reference FMU built from older files
    run, skipped = _check_plan_and_options(car, car_toml, stages, plan, found)
    problems = found.problems + _group_problems(car, [s for s in stages if s.name in run])
    problems = list(dict.fromkeys(problems))  # a mapping read by the check and the planner: once
    return CarCheck(folder, problems, run, skipped, notes, warnings)


class _Problems:
    """The problems a check collects: each reader is attempted and its errors' messages kept."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def attempt(self, fn, *args, **kwargs):
        """``fn(*args, **kwargs)``, or None with its CarparamError's messages added to the problems."""
        try:
            return fn(*args, **kwargs)
        except CarparamError as exc:
            self.problems.extend(_messages(exc))
        return None

    def add(self, exc: CarparamError) -> None:
        """Add the messages of an error found without a reader."""
        self.problems.extend(_messages(exc))


def _check_vehicle(car, found: _Problems) -> bool:
    """Check the vehicle XML, the engine map and gearbox it holds and the .tir files it names.

    Returns False when the XML has problems (the .tir files are then not checked).
    """
    from carparam.stages.engine import envelope_from_vehicle
    from carparam.tyre.tir import read_tir

    vehicle = found.attempt(car.read_vehicle)
    if vehicle is None:
        return False
    found.attempt(envelope_from_vehicle, vehicle)  # the engine map and gearbox checks of the engine stage
    allow = (car.options.get("tyre") or {}).get("allow_tir_defaults", False)  # validated with the options
    allow = allow if isinstance(allow, bool) or all(isinstance(k, str) for k in allow or ()) else False
    for axle in ("front", "rear"):
        path = found.attempt(vehicle.resolve_path, vehicle[f"{axle}.tyre_file"], f"{axle}.tyre_file")
        if path is not None:
            found.attempt(read_tir, path, allow_defaults=allow)
    return True


def _check_experiment(name: str, entry: dict, car_toml: Path, mappable: bool, found: _Problems) -> list[str] | None:
    """Check one ``[experiments.<name>]`` entry: its CSV or FMU, its mapping and the mapping's variables, its logged lap.

    For an experiment whose mapping can take the workbook's numbers (``mappable``), returns the
    warnings on the FMU's built-in values of published parameters (None or empty: none).
    """
    from carparam.aero.validation import read_logged_lap
    from carparam.fmu.builtin_values import builtin_published_values
    from carparam.fmu.description import check_variables
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.suspension import read_suspension_csv

    if "csv" in entry:  # the CSV route: the mapping names CSV columns (docs/suspension-csv.md)
        required = ("z_left", "z_right") + (("steer",) if name == "suspension_front" else ())
        found.attempt(read_suspension_csv, entry["csv"], entry["mapping"], required=required)
        return None
    mapping = found.attempt(read_experiment_mapping, entry["mapping"])
    fmu_exists = Path(entry["fmu"]).is_file()
    if not fmu_exists:
        found.problems.append(
            str(
                InputFileError(
                    f"[experiments.{name}] fmu = {entry['fmu']}: file does not exist; expected an FMU", car_toml
                )
            )
        )
    if mapping is not None:
        found.problems.extend(mapping_signal_problems(name, mapping))
    builtin = None
    if mapping is not None and fmu_exists:
        inputs = [e["variable"] for e in (mapping.extra.get("inputs") or {}).values() if isinstance(e, dict)]
        names = list(dict.fromkeys([s.variable for s in mapping.signals.values()] + inputs + mapping.fmu_variables))
        checked = found.attempt(check_variables, entry["fmu"], names, mapping_file=str(entry["mapping"])) is None
        if checked and mappable:  # experiments whose mappings can take the workbook's numbers
            kept = entry.get("keep_builtin", [])
            if not (isinstance(kept, list) and all(isinstance(k, str) for k in kept)):
                found.add(
                    InputFileError(
                        f"[experiments.{name}] keep_builtin = {kept!r}; expected a list of FMU parameter names",
                        car_toml,
                    )
                )
                kept = []
            builtin = found.attempt(builtin_published_values, entry["fmu"], mapping, experiment=name, kept=tuple(kept))
    if "logged_lap" in entry:
        found.attempt(read_logged_lap, entry["logged_lap"])
    return builtin


def _check_plan_and_options(car, car_toml: Path, stages, plan, found: _Problems) -> tuple[list, dict]:
    """The stage plan ``(to run, {skipped: reason})`` (empty without ``plan``) and the options tables of the stages not skipped."""
    run: list = []
    skipped: dict = {}
    if plan is not None:
        planned = found.attempt(plan, SimpleNamespace(experiments=car.experiments, car_toml=car_toml), list(stages))
        if planned is not None:
            run, skipped = [s.name for s in planned[0]], dict(planned[1])
    for s in stages:  # the options of a stage that is skipped are not read by the run
        if s.name not in skipped:
            found.attempt(s.Options.from_table, car.stage_options(s.name), stage=s.name, path=car_toml)
    return run, skipped
