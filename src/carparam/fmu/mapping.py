"""Experiment mapping files: semantic names <-> FMU variables, with units.

A mapping file (TOML) lets a user's Dymola FMU, with its own variable names and units, plug into a
stage by editing the mapping only::

    [experiment]
    stop_time = 3.0          # optional: override the FMU's default experiment [s]
    step_size = 0.001
    wall_s_per_simulated_s = 0.5   # optional: the FMU's stated cost, sets its default timeout
    timeout_s = 120.0        # optional: wall-clock limit of one run [s], instead of the default

    [signals]                # what the stage reads: semantic name -> FMU variable (+ its unit)
    total_mass = { variable = "vehicle.m_total", unit = "kg" }
    wheel_centre_fl_z = { variable = "wheelFL.r_0[3]", unit = "mm" }

    [parameters]             # FMU start values the stage sets: FMU variable -> source
    m_sprung = { source = "vehicle:chassis.sprung_mass" }          # a vehicle parameter (SI)
    tyre_front_r0 = { source = "tir.front:UNLOADED_RADIUS" }       # a .tir coefficient (SI)
    brake_pressure = { source = "option:max_pressure", unit = "bar" }  # a stage option
    gear_ratio_1 = { source = "vehicle:drivetrain.gear_ratios[1]" }   # one element of a list (1-based)
    "gear_ratio[1..6]" = { source = "vehicle:drivetrain.gear_ratios" }  # a whole list onto an FMU array
    "upshift_rpm[1..]" = { source = "engine:shift_engine_speed", unit = "rpm" }  # as long as the list
    mass = { source = "static:total_mass" }                        # a result of an earlier stage

A source kind that is not one of :data:`SOURCE_KINDS` names a **stage** of the flow
(``static:total_mass``, ``engine:shift_engine_speed[2]``): the value is that stage's published
parameter, converted from its published unit to SI. The named stage becomes an upstream stage of
the stage that runs this experiment (:meth:`carparam.stage.Stage.result_sources`), and the values
read are part of that stage's cache key. The stage names are checked against the flow's registry
when the run is planned (:func:`carparam.stage_sources.result_source_problems`), not here.

A list element ``key[i]`` counts from 1 (first gear = ``[1]``); an index outside the list is an
error naming the mapping file, the entry, the index and the list's length. A whole list goes onto
the FMU variables ``name[a]`` .. ``name[b]`` of a range key ``"name[a..b]"``, which must hold as many
values as the list has (the entries of :attr:`ExperimentMapping.parameters` are the single FMU
variables ``name[a]``, ``name[a+1]``, ...). An open range ``"name[a..]"`` (or ``"name[a..n]"``) takes
its length from the list when the values are resolved: the list goes onto ``name[a]`` ..
``name[a+len-1]`` (one :class:`ParameterSource` with ``array_length`` None stands for it in
:attr:`ExperimentMapping.parameters`, under its range key; :attr:`ExperimentMapping.fmu_variables`
lists its first FMU variable for the model-description check).

Signals are converted from the FMU's unit to SI when read; parameter values are converted from SI
to the FMU's unit (``unit`` of the entry, default SI) when set.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from carparam.errors import InputFileError
from carparam.io.tomlfile import read_toml
from carparam.units import UnitError, from_si, to_si

__all__ = [
    "SignalMap",
    "ParameterSource",
    "ExperimentMapping",
    "read_experiment_mapping",
    "MAPPING_SCHEMA",
    "SOURCE_KINDS",
]

#: The source kinds that are not stage names (``static:total_mass`` names the static stage).
SOURCE_KINDS = ("vehicle", "tir.front", "tir.rear", "option", "value")
_STAGE_KIND = re.compile(r"^[a-z][a-z0-9_]*$")

#: Tables of an experiment mapping file and the keys each entry (or ``[experiment]``) may hold;
#: anything else is an error naming the closest valid name. ``inputs`` is the sweep mappings' table.
MAPPING_SCHEMA: dict[str, tuple[str, ...]] = {
    "experiment": ("start_time", "stop_time", "step_size", "timeout_s", "wall_s_per_simulated_s"),
    "signals": ("variable", "unit"),
    "parameters": ("source", "unit"),
    "inputs": ("variable", "unit"),
}


def _table(doc: dict, name: str) -> dict:
    """Table ``name`` of a mapping document, empty when absent or not a table (reported by the schema)."""
    value = doc.get(name, {})
    return value if isinstance(value, dict) else {}


def _schema_problems(doc: dict, path) -> list[InputFileError]:
    """Unknown tables, entry keys and ``[experiment]`` keys (a typo would be silently ignored)."""
    import difflib

    def near(word, choices):
        m = difflib.get_close_matches(str(word), list(choices), n=3, cutoff=0.6)
        return f"; closest: {', '.join(m)}" if m else ""

    out = []
    for table, value in doc.items():
        if table not in MAPPING_SCHEMA:
            out.append(
                InputFileError(
                    f"unknown table [{table}]{near(table, MAPPING_SCHEMA)}; expected some of {', '.join(MAPPING_SCHEMA)}",
                    path,
                )
            )
            continue
        if not isinstance(value, dict):
            out.append(InputFileError(f"{table} = {value!r}; expected a table [{table}]", path))
            continue
        keys = MAPPING_SCHEMA[table]
        if table == "experiment":
            for key, v in value.items():
                if key not in keys:
                    out.append(
                        InputFileError(
                            f"[experiment] unknown key {key!r}{near(key, keys)}; expected some of {', '.join(keys)}",
                            path,
                        )
                    )
                elif isinstance(v, bool) or not isinstance(v, (int, float)):
                    out.append(InputFileError(f"[experiment] {key} = {v!r}; expected a number [s]", path))
                elif key in ("timeout_s", "wall_s_per_simulated_s") and not v > 0:
                    out.append(InputFileError(f"[experiment] {key} = {v!r}; expected a number > 0", path))
            continue
        for name, entry in value.items():
            for key in entry if isinstance(entry, dict) else ():
                if key not in keys:
                    out.append(
                        InputFileError(
                            f"[{table}] {name}: unknown key {key!r}{near(key, keys)}; expected some of {', '.join(keys)}",
                            path,
                        )
                    )
    return out


@dataclass(frozen=True)
class SignalMap:
    """One semantic signal: FMU variable name and the unit the FMU gives it in.

    ``unit_stated`` is False where the mapping gives no unit (the value is then taken as the
    stage's SI unit as it is).
    """

    name: str
    variable: str
    unit: str = "1"
    unit_stated: bool = True


@dataclass(frozen=True)
class ParameterSource:
    """One FMU start value: where it comes from (``kind:key``) and the FMU's unit.

    ``index`` (1-based) picks one element of a list source; ``array`` is the range key the entry
    came from (``"gear_ratio[1..6]"``) and ``array_length`` the number of FMU variables it spans,
    which the whole list must match (None: an open range ``"name[a..]"``, as long as the list, whose
    first FMU variable is ``name[array_first]``). ``line`` is the entry's line in the mapping file.
    """

    variable: str
    kind: str  # one of SOURCE_KINDS, or a stage name (a stage result)
    key: str
    unit: str | None = None
    index: int | None = None
    array: str | None = None
    array_length: int | None = None
    array_first: int | None = None
    line: int | None = None

    @property
    def is_stage_result(self) -> bool:
        """True for a stage-result source (``static:total_mass``): its kind names a stage."""
        return self.kind not in SOURCE_KINDS

    @property
    def is_open_range(self) -> bool:
        """True for an open range key (``"gear_ratio[1..]"``): as many FMU variables as the list has."""
        return self.array is not None and self.array_length is None

    def open_range_values(self, value, mapping_path=None) -> dict[str, float]:
        """``{FMU variable: value [SI]}`` of an open range: the whole list from ``name[array_first]`` on.

        Raises
        ------
        InputFileError
            The source is not a list (a number or a table).
        """
        assert self.array is not None and self.array_first is not None
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InputFileError(
                f"[parameters] {self.array} = {self.source}: value {value!r} is not a number", mapping_path, self.line
            ) from None
        if arr.ndim != 1 or arr.size == 0:
            what = "a single number" if arr.ndim == 0 else ("an empty list" if arr.ndim == 1 else "a table")
            raise InputFileError(
                f"[parameters] {self.array} = {self.source}: {self.kind}:{self.key} is {what}; "
                "expected a list (an open range takes a whole list)",
                mapping_path,
                self.line,
            )
        base = self.array[: self.array.index("[")]
        return {f"{base}[{self.array_first + i}]": float(v) for i, v in enumerate(arr)}

    @property
    def source(self) -> str:
        """The source as written in the mapping (``vehicle:drivetrain.gear_ratios[1]``)."""
        if self.array is not None:
            return f"{self.kind}:{self.key}"
        return f"{self.kind}:{self.key}" + ("" if self.index is None else f"[{self.index}]")

    def pick(self, value, mapping_path=None) -> float:
        """The start value [SI] this entry takes from a resolved source (a number or a list).

        Raises
        ------
        InputFileError
            A list where one number is expected, an index outside the list, or a list whose length
            differs from the FMU range's; each names the mapping entry, the index and the length.
        """
        entry = self.array if self.array is not None else self.variable
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InputFileError(
                f"[parameters] {entry} = {self.source}: value {value!r} is not a number", mapping_path, self.line
            ) from None
        if self.index is None:
            if arr.size != 1:
                raise InputFileError(
                    f"[parameters] {entry} = {self.source} is a list of {arr.size} values; expected one number: "
                    f"map one element ({self.kind}:{self.key}[1]) or the whole list onto an FMU array "
                    f'("{self.variable}[1..{arr.size}]")',
                    mapping_path,
                    self.line,
                )
            return float(arr.reshape(-1)[0])
        if arr.ndim != 1:
            what = "a single number" if arr.ndim == 0 else f"a {arr.ndim}-D table"
            raise InputFileError(
                f"[parameters] {entry} = {self.source}: {self.kind}:{self.key} is {what}; "
                "expected a list (an index or a range needs one)",
                mapping_path,
                self.line,
            )
        n = arr.size
        if self.array is not None and n != self.array_length:
            raise InputFileError(
                f"[parameters] {entry} = {self.source}: the list has {n} elements; the FMU range "
                f"takes {self.array_length}; expected equal lengths (or an open range "
                f'"{self.array.split("[")[0]}[{self.array_first or 1}..]", as long as the list)',
                mapping_path,
                self.line,
            )
        if not 1 <= self.index <= n:
            raise InputFileError(
                f"[parameters] {entry} = {self.source}: index {self.index} out of range; "
                f"the list {self.key} has {n} elements (indices 1..{n})",
                mapping_path,
                self.line,
            )
        return float(arr[self.index - 1])


@dataclass(frozen=True)
class ExperimentMapping:
    """A parsed experiment mapping file."""

    path: str
    signals: dict[str, SignalMap]
    parameters: dict[str, ParameterSource]
    stop_time: float | None = None
    step_size: float | None = None
    start_time: float | None = None
    extra: dict = field(default_factory=dict)
    timeout_s: float | None = None
    wall_s_per_simulated_s: float | None = None

    def run_limits(self) -> dict:
        """The per-run timeout options of :func:`carparam.fmu.batch.run_batch` this mapping states.

        ``timeout_s`` [s] (a fixed limit) or ``wall_s_per_simulated_s`` [s/s] (the FMU's cost, from
        which the default limit follows), and where a user changes them (named in a hang's message).
        """
        return {
            "timeout_s": self.timeout_s,
            "wall_s_per_simulated_s": self.wall_s_per_simulated_s,
            "timeout_option": f"timeout_s (or wall_s_per_simulated_s) in [experiment] of {self.path}",
        }

    def variable(self, signal: str) -> str:
        """FMU variable of a semantic signal, or a clear error naming the mapping key."""
        try:
            return self.signals[signal].variable
        except KeyError:
            raise InputFileError(
                f"mapping key '{signal}' missing in [signals]; "
                f"the stage needs it (have: {', '.join(sorted(self.signals)) or 'none'})",
                self.path,
            ) from None

    @property
    def fmu_variables(self) -> list[str]:
        """The FMU variables the ``[parameters]`` set, as far as known before resolving: every single
        variable, and of an open range (``"gear_ratio[1..]"``) its first one (``gear_ratio[1]``)."""
        out = []
        for var, p in self.parameters.items():
            if p.is_open_range:
                assert p.array is not None
                out.append(f"{p.array.split('[')[0]}[{p.array_first}]")
            else:
                out.append(var)
        return out

    def stage_sources(self) -> list[ParameterSource]:
        """The ``[parameters]`` entries whose source is a stage result (``static:total_mass``)."""
        return [p for p in self.parameters.values() if p.is_stage_result]

    def output_variables(self, signals=None) -> list[str]:
        """FMU variable names to record for these semantic signals (default: all)."""
        names = self.signals if signals is None else signals
        return list(dict.fromkeys(self.variable(s) for s in names))  # a variable two signals read: recorded once

    def to_semantic(self, result: np.ndarray, signals=None) -> dict[str, np.ndarray]:
        """Turn an FMU result (structured array) into ``{semantic name: SI array}``."""
        out = {"time": np.asarray(result["time"], dtype=float)}
        for s in self.signals if signals is None else signals:
            m = self.signals.get(s)
            if m is None:
                self.variable(s)  # raises InputFileError naming the mapping key
            assert m is not None
            out[s] = to_si(np.asarray(result[m.variable], dtype=float), m.unit)
        return out

    def start_values(self, resolve) -> dict[str, float]:
        """FMU start values, resolving each source with ``resolve(kind, key) -> SI value``.

        ``resolve`` returns a number, or a sequence for a list source (``vehicle:drivetrain.gear_ratios``),
        of which an entry with an index takes one element (:meth:`ParameterSource.pick`); an open
        range takes the whole list (:meth:`ParameterSource.open_range_values`).

        Raises
        ------
        InputFileError
            From ``resolve`` or :meth:`ParameterSource.pick`; an error of ``resolve`` about one
            entry is given with the entry's line and name (``mapping.toml:12: [parameters] mass =
            static:total_mass: ...``).
        """
        values: dict[str, float] = {}
        for var, p in self.parameters.items():
            if p.kind == "value":
                picked = {var: float(p.key)}
            else:
                try:
                    raw = resolve(p.kind, p.key)
                except InputFileError as exc:
                    if exc.path not in (None, str(self.path)) or p.line is None:
                        raise
                    raise InputFileError(
                        f"[parameters] {p.array or var} = {p.source}: {exc.detail}", self.path, p.line
                    ) from None
                picked = p.open_range_values(raw, self.path) if p.is_open_range else {var: p.pick(raw, self.path)}
            for name, v in picked.items():
                values[name] = float(v if p.unit is None else from_si(v, p.unit))
        return values


_INDEX = re.compile(r"^(?P<base>.+?)\[(?P<index>[^\]]*)\]$")
_RANGE = re.compile(r"^(?P<first>\d+)\.\.(?P<last>\d+|n)?$")


def _parameter_entries(
    var: str, kind: str, key: str, unit: str | None, path, line: int | None = None
) -> dict[str, ParameterSource]:
    """The ParameterSource(s) of one ``[parameters]`` entry: a range key spans several FMU variables."""
    index = None
    m = _INDEX.match(key)
    if m and kind != "value":
        if not m["index"].isdigit() or int(m["index"]) < 1:
            raise InputFileError(
                f"[parameters] {var}: source {kind}:{key}: index [{m['index']}]; expected a whole "
                "number >= 1 (the first element is [1])",
                path,
                line,
            )
        key, index = m["base"], int(m["index"])
    vm = _INDEX.match(var)
    rm = _RANGE.match(vm["index"]) if vm else None
    if vm is None or rm is None:
        if vm is not None and ".." in vm["index"]:
            raise InputFileError(
                f"[parameters] {var}: range [{vm['index']}]; expected [first..last] with whole "
                'numbers, e.g. "gear_ratio[1..6]", or an open range [first..] (as long as the list)',
                path,
                line,
            )
        return {var: ParameterSource(var, kind, key, unit, index, line=line)}
    first = int(rm["first"])
    if first < 1:
        raise InputFileError(f"[parameters] {var}: range starts at {first}; expected a first index >= 1", path, line)
    last = None if rm["last"] in (None, "n") else int(rm["last"])
    if last is not None and last < first:
        raise InputFileError(f"[parameters] {var}: range {first}..{last}; expected first <= last", path, line)
    if kind == "value" or index is not None:
        raise InputFileError(
            f"[parameters] {var} = {kind}:{key}"
            + ("" if index is None else f"[{index}]")
            + "; a range key takes a whole list, expected a source without an index "
            "(e.g. vehicle:drivetrain.gear_ratios)",
            path,
            line,
        )
    if last is None:  # open range: its length comes from the list
        return {var: ParameterSource(var, kind, key, unit, None, var, None, first, line)}
    n = last - first + 1
    return {
        f"{vm['base']}[{i}]": ParameterSource(f"{vm['base']}[{i}]", kind, key, unit, i - first + 1, var, n, first, line)
        for i in range(first, last + 1)
    }


def _entry_lines(path: Path, table: str) -> dict[str, int]:
    """1-based line of each ``key = ...`` entry of ``[table]`` in a TOML file (bare or quoted keys)."""
    lines: dict[str, int] = {}
    current = None
    entry = re.compile(r"""^\s*(?:"(?P<q>[^"]+)"|'(?P<s>[^']+)'|(?P<b>[A-Za-z0-9_.\-\[\]]+))\s*=""")
    for no, text in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        head = re.match(r"^\s*\[(?P<t>[^\[\]]+)\]\s*(#.*)?$", text)
        if head:
            current = head["t"].strip()
            continue
        if current == table:
            m = entry.match(text)
            if m:
                lines.setdefault(m["q"] or m["s"] or m["b"], no)
    return lines


def _signal_entry(name: str, entry, path) -> SignalMap:
    """One ``[signals]`` entry, checked (InputFileError naming it otherwise)."""
    if isinstance(entry, str):
        entry = {"variable": entry}
    if not isinstance(entry, dict) or not isinstance(entry.get("variable"), str):
        raise InputFileError(f'[signals] {name} = {entry!r}; expected {{ variable = "...", unit = "..." }}', path)
    unit = str(entry.get("unit", "1"))
    try:
        to_si(1.0, unit)
    except UnitError as exc:
        raise InputFileError(f"[signals] {name}: {exc}", path) from None
    return SignalMap(name, entry["variable"], unit, "unit" in entry)


def _parameter_entry(var: str, entry, path, line: int | None) -> dict[str, ParameterSource]:
    """One ``[parameters]`` entry as the FMU variables it sets, checked."""
    if isinstance(entry, (int, float)):
        if ".." in var:
            raise InputFileError(
                f"[parameters] {var} = {entry!r}; a range key takes a whole list, expected "
                '{ source = "kind:key" } naming one (e.g. vehicle:drivetrain.gear_ratios)',
                path,
                line,
            )
        return {var: ParameterSource(var, "value", repr(float(entry)))}
    source = entry.get("source") if isinstance(entry, dict) else None
    if not isinstance(source, str) or ":" not in source:
        raise InputFileError(
            f'[parameters] {var} = {entry!r}; expected {{ source = "kind:key" }} with kind '
            "vehicle, tir.front, tir.rear, option, value or a stage name (static:total_mass)",
            path,
            line,
        )
    kind, key = source.split(":", 1)
    if kind not in SOURCE_KINDS and not _STAGE_KIND.match(kind):
        raise InputFileError(
            f"[parameters] {var}: source kind {kind!r}; expected vehicle, tir.front, tir.rear, option, "
            "value or a stage name (e.g. static:total_mass)",
            path,
            line,
        )
    unit = entry.get("unit")
    if unit is not None:
        try:
            to_si(1.0, unit)
        except UnitError as exc:
            raise InputFileError(f"[parameters] {var}: {exc}", path, line) from None
    return _parameter_entries(var, kind, key, unit, path, line)


def _raise_all(problems: list[InputFileError], path) -> None:
    """Raise the one problem as it is, or all of them as one InputFileError (``problems``: their texts)."""
    if len(problems) == 1:
        raise problems[0]
    if problems:
        exc = InputFileError(f"{len(problems)} problems:\n  - " + "\n  - ".join(p.detail for p in problems), path)
        exc.problems = [str(p) for p in problems]
        raise exc


def read_experiment_mapping(path: str | os.PathLike) -> ExperimentMapping:
    """Read an experiment mapping TOML file.

    Raises
    ------
    InputFileError
        Malformed TOML, an entry without ``variable``/``source``, an unknown unit, or an unknown
        table or key (:data:`MAPPING_SCHEMA`, with the closest valid names); every problem of the
        file at once (``problems``) where there are several.
    """
    path = Path(path)
    doc = read_toml(path, "mapping file")
    problems = _schema_problems(doc, path)
    signals = {}
    for name, entry in _table(doc, "signals").items():
        try:
            signals[name] = _signal_entry(name, entry, path)
        except InputFileError as exc:
            problems.append(exc)
    parameters: dict[str, ParameterSource] = {}
    lines = _entry_lines(path, "parameters") if _table(doc, "parameters") else {}
    for var, entry in _table(doc, "parameters").items():
        line = lines.get(var)
        try:
            entries = _parameter_entry(var, entry, path, line)
        except InputFileError as exc:
            problems.append(exc)
            continue
        twice = sorted(set(entries) & set(parameters))
        if twice:
            problems.append(
                InputFileError(
                    f"[parameters] {var}: FMU variable(s) {', '.join(twice)} set twice; expected each FMU variable once",
                    path,
                    line,
                )
            )
            continue
        parameters.update(entries)
    _raise_all(problems, path)
    exp = _table(doc, "experiment")
    return ExperimentMapping(
        str(path),
        signals,
        parameters,
        exp.get("stop_time"),
        exp.get("step_size"),
        exp.get("start_time"),
        {k: v for k, v in doc.items() if k not in ("signals", "parameters", "experiment")},
        exp.get("timeout_s"),
        exp.get("wall_s_per_simulated_s"),
    )
