"""Experiment mapping files: semantic names <-> FMU variables, with units.

A mapping file (TOML) lets a user's Dymola FMU, with its own variable names and units, plug into a
stage by editing the mapping only::

    [experiment]
    stop_time = 3.0          # optional: override the FMU's default experiment [s]
    step_size = 0.001

    [signals]                # what the stage reads: semantic name -> FMU variable (+ its unit)
    total_mass = { variable = "vehicle.m_total", unit = "kg" }
    wheel_centre_fl_z = { variable = "wheelFL.r_0[3]", unit = "mm" }

    [parameters]             # FMU start values the stage sets: FMU variable -> source
    m_sprung = { source = "vehicle:chassis.sprung_mass" }          # a vehicle parameter (SI)
    tyre_front_r0 = { source = "tir.front:UNLOADED_RADIUS" }       # a .tir coefficient (SI)
    brake_pressure = { source = "option:max_pressure", unit = "bar" }  # a stage option
    gear_ratio_1 = { source = "vehicle:drivetrain.gear_ratios[1]" }   # one element of a list (1-based)
    "gear_ratio[1..6]" = { source = "vehicle:drivetrain.gear_ratios" }  # a whole list onto an FMU array

A list element ``key[i]`` counts from 1 (first gear = ``[1]``); an index outside the list is an
error naming the mapping file, the entry, the index and the list's length. A whole list goes onto
the FMU variables ``name[a]`` .. ``name[b]`` of a range key ``"name[a..b]"``, which must hold as many
values as the list has (the entries of :attr:`ExperimentMapping.parameters` are the single FMU
variables ``name[a]``, ``name[a+1]``, ...).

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
from carparam.tomlfile import read_toml
from carparam.units import UnitError, from_si, to_si

__all__ = ["SignalMap", "ParameterSource", "ExperimentMapping", "read_experiment_mapping", "MAPPING_SCHEMA"]

#: Tables of an experiment mapping file and the keys each entry (or ``[experiment]``) may hold;
#: anything else is an error naming the closest valid name. ``inputs`` is the sweep mappings' table.
MAPPING_SCHEMA: dict[str, tuple[str, ...]] = {
    "experiment": ("start_time", "stop_time", "step_size"),
    "signals": ("variable", "unit"),
    "parameters": ("source", "unit"),
    "inputs": ("variable", "unit"),
}


def _check_schema(doc: dict, path) -> None:
    """Refuse unknown tables, entry keys and ``[experiment]`` keys (a typo would be silently ignored)."""
    import difflib

    def near(word, choices):
        m = difflib.get_close_matches(str(word), list(choices), n=3, cutoff=0.6)
        return f"; closest: {', '.join(m)}" if m else ""

    for table, value in doc.items():
        if table not in MAPPING_SCHEMA:
            raise InputFileError(
                f"unknown table [{table}]{near(table, MAPPING_SCHEMA)}; expected some of {', '.join(MAPPING_SCHEMA)}",
                path,
            )
        if not isinstance(value, dict):
            raise InputFileError(f"{table} = {value!r}; expected a table [{table}]", path)
        keys = MAPPING_SCHEMA[table]
        if table == "experiment":
            for key, v in value.items():
                if key not in keys:
                    raise InputFileError(
                        f"[experiment] unknown key {key!r}{near(key, keys)}; expected some of {', '.join(keys)}", path
                    )
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise InputFileError(f"[experiment] {key} = {v!r}; expected a number [s]", path)
            continue
        for name, entry in value.items():
            if isinstance(entry, dict):
                for key in entry:
                    if key not in keys:
                        raise InputFileError(
                            f"[{table}] {name}: unknown key {key!r}{near(key, keys)}; expected "
                            f"some of {', '.join(keys)}",
                            path,
                        )


@dataclass(frozen=True)
class SignalMap:
    """One semantic signal: FMU variable name and the unit the FMU gives it in."""

    name: str
    variable: str
    unit: str = "1"


@dataclass(frozen=True)
class ParameterSource:
    """One FMU start value: where it comes from (``kind:key``) and the FMU's unit.

    ``index`` (1-based) picks one element of a list source; ``array`` is the range key the entry
    came from (``"gear_ratio[1..6]"``) and ``array_length`` the number of FMU variables it spans,
    which the whole list must match.
    """

    variable: str
    kind: str  # "vehicle", "tir.front", "tir.rear", "option", "value"
    key: str
    unit: str | None = None
    index: int | None = None
    array: str | None = None
    array_length: int | None = None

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
                f"[parameters] {entry} = {self.source}: value {value!r} is not a number", mapping_path
            ) from None
        if self.index is None:
            if arr.size != 1:
                raise InputFileError(
                    f"[parameters] {entry} = {self.source} is a list of {arr.size} values; expected one number: "
                    f"map one element ({self.kind}:{self.key}[1]) or the whole list onto an FMU array "
                    f'("{self.variable}[1..{arr.size}]")',
                    mapping_path,
                )
            return float(arr.reshape(-1)[0])
        if arr.ndim != 1:
            what = "a single number" if arr.ndim == 0 else f"a {arr.ndim}-D table"
            raise InputFileError(
                f"[parameters] {entry} = {self.source}: {self.kind}:{self.key} is {what}; "
                "expected a list (an index or a range needs one)",
                mapping_path,
            )
        n = arr.size
        if self.array is not None and n != self.array_length:
            raise InputFileError(
                f"[parameters] {entry} = {self.source}: the list has {n} elements; the FMU range "
                f"takes {self.array_length}; expected equal lengths",
                mapping_path,
            )
        if not 1 <= self.index <= n:
            raise InputFileError(
                f"[parameters] {entry} = {self.source}: index {self.index} out of range; "
                f"the list {self.key} has {n} elements (indices 1..{n})",
                mapping_path,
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

    def output_variables(self, signals=None) -> list[str]:
        """FMU variable names to record for these semantic signals (default: all)."""
        names = self.signals if signals is None else signals
        return [self.variable(s) for s in names]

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
        of which an entry with an index takes one element (:meth:`ParameterSource.pick`).
        """
        values = {}
        for var, p in self.parameters.items():
            if p.kind == "value":
                v = float(p.key)
            else:
                v = p.pick(resolve(p.kind, p.key), self.path)
            if p.unit is not None:
                v = from_si(v, p.unit)
            values[var] = float(v)
        return values


_INDEX = re.compile(r"^(?P<base>.+?)\[(?P<index>[^\]]*)\]$")
_RANGE = re.compile(r"^(?P<first>\d+)\.\.(?P<last>\d+)$")


def _parameter_entries(var: str, kind: str, key: str, unit: str | None, path) -> dict[str, ParameterSource]:
    """The ParameterSource(s) of one ``[parameters]`` entry: a range key spans several FMU variables."""
    index = None
    m = _INDEX.match(key)
    if m and kind != "value":
        if not m["index"].isdigit() or int(m["index"]) < 1:
            raise InputFileError(
                f"[parameters] {var}: source {kind}:{key}: index [{m['index']}]; expected a whole "
                "number >= 1 (the first element is [1])",
                path,
            )
        key, index = m["base"], int(m["index"])
    vm = _INDEX.match(var)
    rm = _RANGE.match(vm["index"]) if vm else None
    if vm is None or rm is None:
        if vm is not None and ".." in vm["index"]:
            raise InputFileError(
                f"[parameters] {var}: range [{vm['index']}]; expected [first..last] with whole "
                'numbers, e.g. "gear_ratio[1..6]"',
                path,
            )
        return {var: ParameterSource(var, kind, key, unit, index)}
    first, last = int(rm["first"]), int(rm["last"])
    if last < first:
        raise InputFileError(f"[parameters] {var}: range {first}..{last}; expected first <= last", path)
    if kind == "value" or index is not None:
        raise InputFileError(
            f"[parameters] {var} = {kind}:{key}"
            + ("" if index is None else f"[{index}]")
            + "; a range key takes a whole list, expected a source without an index "
            "(e.g. vehicle:drivetrain.gear_ratios)",
            path,
        )
    n = last - first + 1
    return {
        f"{vm['base']}[{i}]": ParameterSource(f"{vm['base']}[{i}]", kind, key, unit, i - first + 1, var, n)
        for i in range(first, last + 1)
    }


def read_experiment_mapping(path: str | os.PathLike) -> ExperimentMapping:
    """Read an experiment mapping TOML file.

    Raises
    ------
    InputFileError
        Malformed TOML, an entry without ``variable``/``source``, an unknown unit, or an unknown
        table or key (:data:`MAPPING_SCHEMA`, with the closest valid names).
    """
    path = Path(path)
    doc = read_toml(path, "mapping file")
    _check_schema(doc, path)
    signals = {}
    for name, entry in doc.get("signals", {}).items():
        if isinstance(entry, str):
            entry = {"variable": entry}
        if not isinstance(entry, dict) or not isinstance(entry.get("variable"), str):
            raise InputFileError(f'[signals] {name} = {entry!r}; expected {{ variable = "...", unit = "..." }}', path)
        unit = str(entry.get("unit", "1"))
        try:
            to_si(1.0, unit)
        except UnitError as exc:
            raise InputFileError(f"[signals] {name}: {exc}", path) from None
        signals[name] = SignalMap(name, entry["variable"], unit)
    parameters = {}
    for var, entry in doc.get("parameters", {}).items():
        if isinstance(entry, (int, float)):
            if ".." in var:
                raise InputFileError(
                    f"[parameters] {var} = {entry!r}; a range key takes a whole list, expected "
                    '{ source = "kind:key" } naming one (e.g. vehicle:drivetrain.gear_ratios)',
                    path,
                )
            parameters[var] = ParameterSource(var, "value", repr(float(entry)))
            continue
        source = entry.get("source") if isinstance(entry, dict) else None
        if not isinstance(source, str) or ":" not in source:
            raise InputFileError(
                f'[parameters] {var} = {entry!r}; expected {{ source = "kind:key" }} with kind '
                "vehicle, tir.front, tir.rear, option or value",
                path,
            )
        kind, key = source.split(":", 1)
        if kind not in ("vehicle", "tir.front", "tir.rear", "option", "value"):
            raise InputFileError(
                f"[parameters] {var}: source kind {kind!r}; expected vehicle, tir.front, tir.rear, option or value",
                path,
            )
        unit = entry.get("unit")
        if unit is not None:
            try:
                to_si(1.0, unit)
            except UnitError as exc:
                raise InputFileError(f"[parameters] {var}: {exc}", path) from None
        entries = _parameter_entries(var, kind, key, unit, path)
        twice = sorted(set(entries) & set(parameters))
        if twice:
            raise InputFileError(
                f"[parameters] {var}: FMU variable(s) {', '.join(twice)} set twice; expected each FMU variable once",
                path,
            )
        parameters.update(entries)
    exp = doc.get("experiment", {})
    return ExperimentMapping(
        str(path),
        signals,
        parameters,
        exp.get("stop_time"),
        exp.get("step_size"),
        exp.get("start_time"),
        {k: v for k, v in doc.items() if k not in ("signals", "parameters", "experiment")},
    )
