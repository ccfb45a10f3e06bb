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

Signals are converted from the FMU's unit to SI when read; parameter values are converted from SI
to the FMU's unit (``unit`` of the entry, default SI) when set.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from carparam.errors import InputFileError
from carparam.units import UnitError, from_si, to_si
from carparam.tomlfile import read_toml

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
            raise InputFileError(f"unknown table [{table}]{near(table, MAPPING_SCHEMA)}; expected some of "
                                 f"{', '.join(MAPPING_SCHEMA)}", path)
        if not isinstance(value, dict):
            raise InputFileError(f"{table} = {value!r}; expected a table [{table}]", path)
        keys = MAPPING_SCHEMA[table]
        if table == "experiment":
            for key, v in value.items():
                if key not in keys:
                    raise InputFileError(f"[experiment] unknown key {key!r}{near(key, keys)}; expected some of "
                                         f"{', '.join(keys)}", path)
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise InputFileError(f"[experiment] {key} = {v!r}; expected a number [s]", path)
            continue
        for name, entry in value.items():
            if isinstance(entry, dict):
                for key in entry:
                    if key not in keys:
                        raise InputFileError(f"[{table}] {name}: unknown key {key!r}{near(key, keys)}; expected "
                                             f"some of {', '.join(keys)}", path)


@dataclass(frozen=True)
class SignalMap:
    """One semantic signal: FMU variable name and the unit the FMU gives it in."""

    name: str
    variable: str
    unit: str = "1"


@dataclass(frozen=True)
class ParameterSource:
    """One FMU start value: where it comes from (``kind:key``) and the FMU's unit."""

    variable: str
    kind: str  # "vehicle", "tir.front", "tir.rear", "option", "value"
    key: str
    unit: str | None = None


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
            raise InputFileError(f"mapping key '{signal}' missing in [signals]; "
                                 f"the stage needs it (have: {', '.join(sorted(self.signals)) or 'none'})",
                                 self.path) from None

    def output_variables(self, signals=None) -> list[str]:
        """FMU variable names to record for these semantic signals (default: all)."""
        names = self.signals if signals is None else signals
        return [self.variable(s) for s in names]

    def to_semantic(self, result: np.ndarray, signals=None) -> dict[str, np.ndarray]:
        """Turn an FMU result (structured array) into ``{semantic name: SI array}``."""
        out = {"time": np.asarray(result["time"], dtype=float)}
        for s in (self.signals if signals is None else signals):
            m = self.signals.get(s)
            if m is None:
                self.variable(s)  # raises InputFileError naming the mapping key
            out[s] = to_si(np.asarray(result[m.variable], dtype=float), m.unit)
        return out

    def start_values(self, resolve) -> dict[str, float]:
        """FMU start values, resolving each source with ``resolve(kind, key) -> SI value``."""
        values = {}
        for var, p in self.parameters.items():
            if p.kind == "value":
                v = float(p.key)
            else:
                v = resolve(p.kind, p.key)
            if p.unit is not None:
                v = from_si(v, p.unit)
            values[var] = float(v)
        return values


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
            raise InputFileError(f"[signals] {name} = {entry!r}; expected {{ variable = \"...\", unit = \"...\" }}", path)
        unit = str(entry.get("unit", "1"))
        try:
            to_si(1.0, unit)
        except UnitError as exc:
            raise InputFileError(f"[signals] {name}: {exc}", path) from None
        signals[name] = SignalMap(name, entry["variable"], unit)
    parameters = {}
    for var, entry in doc.get("parameters", {}).items():
        if isinstance(entry, (int, float)):
            parameters[var] = ParameterSource(var, "value", repr(float(entry)))
            continue
        source = entry.get("source") if isinstance(entry, dict) else None
        if not isinstance(source, str) or ":" not in source:
            raise InputFileError(f"[parameters] {var} = {entry!r}; expected {{ source = \"kind:key\" }} with kind "
                                 "vehicle, tir.front, tir.rear, option or value", path)
        kind, key = source.split(":", 1)
        if kind not in ("vehicle", "tir.front", "tir.rear", "option", "value"):
            raise InputFileError(f"[parameters] {var}: source kind {kind!r}; expected vehicle, tir.front, "
                                 "tir.rear, option or value", path)
        unit = entry.get("unit")
        if unit is not None:
            try:
                to_si(1.0, unit)
            except UnitError as exc:
                raise InputFileError(f"[parameters] {var}: {exc}", path) from None
        parameters[var] = ParameterSource(var, kind, key, unit)
    exp = doc.get("experiment", {})
    return ExperimentMapping(str(path), signals, parameters, exp.get("stop_time"), exp.get("step_size"),
                             exp.get("start_time"), {k: v for k, v in doc.items()
                                                     if k not in ("signals", "parameters", "experiment")})
