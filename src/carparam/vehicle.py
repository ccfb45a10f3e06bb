"""Vehicle parameters: read a vehicle XML through a mapping file into SI values.

The toolchain knows a fixed set of *canonical parameters* (``PARAMETERS``: name, SI unit, kind,
physical range). A mapping file (TOML) says where each one sits in a given XML layout and in which
unit it is written there, so a user's own parameters file plugs in without code changes::

    [parameters]
    "chassis.mass"  = { path = "chassis/mass", unit = "kg" }
    "chassis.cog_x" = { path = "chassis/cog@x", unit = "mm" }
    "front.spring_rate" = { path = "axle[@name='front']/corner_spring@rate", unit = "N/mm" }

    [groups]                      # whole XML elements handed to a module's own reader
    aero = "aero"

``path`` is an ElementTree path from the root, with ``@attr`` for an attribute. Units written in the
XML win over the mapping's ``unit``: for an attribute ``attr`` the element's ``attr_unit`` attribute,
else its ``unit`` attribute; for element text the ``unit`` attribute. Every problem of a file (missing, malformed, wrong unit, out of range) is
collected and raised once, each naming file, line, field, value seen and what was expected.
See ``docs/vehicle-xml.md``.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from carparam.errors import VehicleParameterError
from carparam.units import UnitError, dimension, to_si
from carparam.xmlsafe import XmlDocument, parse_xml
from carparam.tomlfile import read_toml

__all__ = ["Parameter", "PARAMETERS", "VehicleParameters", "read_vehicle", "read_vehicle_mapping"]

INF = math.inf


@dataclass(frozen=True)
class Parameter:
    """A canonical vehicle parameter.

    ``kind`` is ``scalar``, ``list`` (1-D, whitespace-separated), ``table`` (2-D, one row per line)
    or ``text``. ``low``/``high`` bound every value [SI]; ``required=False`` parameters may be absent
    from the mapping (``default`` then applies, or the key is absent).
    """

    name: str
    unit: str
    kind: str = "scalar"
    low: float = -INF
    high: float = INF
    required: bool = True
    default: float | None = None
    description: str = ""


def _axle_params(axle: str) -> list[Parameter]:
    a = axle
    return [
        Parameter(f"{a}.wheel_centre_x", "m", low=-1.0, high=6.0,
                  description=f"{a} wheel centre x at design position (rearward from front axle) [m]"),
        Parameter(f"{a}.wheel_centre_y", "m", low=0.3, high=1.5,
                  description=f"{a} right wheel centre y = half track at design position [m]"),
        Parameter(f"{a}.unsprung_mass", "kg", low=1.0, high=200.0, description=f"{a} unsprung mass per corner [kg]"),
        Parameter(f"{a}.wheel_spin_inertia", "kg.m2", low=0.0, high=20.0, required=False, default=0.0,
                  description=f"{a} wheel+tyre spin inertia per corner [kg m^2]"),
        Parameter(f"{a}.spring_rate", "N/m", low=0.0, high=1e7, description=f"{a} corner spring rate at the element [N/m]"),
        Parameter(f"{a}.spring_motion_ratio", "1", low=0.1, high=5.0,
                  description=f"{a} corner spring motion ratio dz_wheel/ds_spring (nominal) [-]"),
        Parameter(f"{a}.heave_spring_rate", "N/m", low=0.0, high=1e7, required=False, default=0.0,
                  description=f"{a} heave spring rate [N/m]"),
        Parameter(f"{a}.heave_motion_ratio", "1", low=0.1, high=5.0, required=False, default=1.0,
                  description=f"{a} heave motion ratio 2 dz_avg/ds_heave (nominal) [-]"),
        Parameter(f"{a}.arb_rate", "N.m/rad", low=0.0, high=1e7, required=False, default=0.0,
                  description=f"{a} anti-roll bar torsional rate [N m/rad]"),
        Parameter(f"{a}.arb_motion_ratio", "m", low=0.01, high=10.0, required=False, default=1.0,
                  description=f"{a} ARB motion ratio t dtheta_car/dtheta_arb (nominal) [m]"),
        Parameter(f"{a}.damper_rate", "N.s/m", low=0.0, high=1e6, description=f"{a} corner damper rate [N s/m]"),
        Parameter(f"{a}.heave_damper_rate", "N.s/m", low=0.0, high=1e6, required=False, default=0.0,
                  description=f"{a} heave damper rate [N s/m]"),
        Parameter(f"{a}.static_camber", "rad", low=-0.2, high=0.2, required=False, default=0.0,
                  description=f"{a} static camber (negative = top inward) [rad]"),
        Parameter(f"{a}.tyre_file", "1", kind="text", description=f"{a} tyre property file (.tir), relative to the XML"),
        Parameter(f"{a}.brake_piston_area", "m2", low=1e-5, high=0.1,
                  description=f"{a} total piston area of one caliper (all pistons, both sides) [m^2]"),
        Parameter(f"{a}.brake_effective_radius", "m", low=0.02, high=0.5, description=f"{a} brake effective radius [m]"),
        Parameter(f"{a}.brake_pad_friction", "1", low=0.05, high=1.5, description=f"{a} pad friction coefficient [-]"),
    ]


PARAMETERS: dict[str, Parameter] = {p.name: p for p in [
    Parameter("chassis.mass", "kg", low=1.0, high=5000.0, description="chassis (sprung, without driver and ballast) mass [kg]"),
    Parameter("chassis.cog_x", "m", low=-2.0, high=8.0, description="chassis CoG x at design position [m]"),
    Parameter("chassis.cog_y", "m", low=-1.0, high=1.0, description="chassis CoG y [m]"),
    Parameter("chassis.cog_z", "m", low=0.0, high=2.0, description="chassis CoG z at design position [m]"),
    Parameter("chassis.ixx", "kg.m2", low=0.0, high=1e5, description="chassis roll inertia about its CoG [kg m^2]"),
    Parameter("chassis.iyy", "kg.m2", low=0.0, high=1e5, description="chassis pitch inertia about its CoG [kg m^2]"),
    Parameter("chassis.izz", "kg.m2", low=0.0, high=1e5, description="chassis yaw inertia about its CoG [kg m^2]"),
    Parameter("driver.mass", "kg", low=0.0, high=200.0, description="driver mass incl. equipment [kg]"),
    Parameter("driver.cog_x", "m", low=-2.0, high=8.0, description="driver CoG x [m]"),
    Parameter("driver.cog_y", "m", low=-1.0, high=1.0, required=False, default=0.0, description="driver CoG y [m]"),
    Parameter("driver.cog_z", "m", low=0.0, high=2.0, description="driver CoG z at design position [m]"),
    Parameter("ballast.mass", "kg", low=0.0, high=500.0, required=False, default=0.0, description="ballast mass [kg]"),
    Parameter("ballast.cog_x", "m", low=-2.0, high=8.0, required=False, default=0.0, description="ballast CoG x [m]"),
    Parameter("ballast.cog_y", "m", low=-1.0, high=1.0, required=False, default=0.0, description="ballast CoG y [m]"),
    Parameter("ballast.cog_z", "m", low=0.0, high=2.0, required=False, default=0.0, description="ballast CoG z [m]"),
    Parameter("chassis.ride_height_front_x", "m", low=-2.0, high=8.0, description="front ride-height reference point x [m]"),
    Parameter("chassis.ride_height_front_z", "m", low=-0.1, high=0.5, description="front ride-height reference point z at design [m]"),
    Parameter("chassis.ride_height_rear_x", "m", low=-2.0, high=8.0, description="rear ride-height reference point x [m]"),
    Parameter("chassis.ride_height_rear_z", "m", low=-0.1, high=0.5, description="rear ride-height reference point z at design [m]"),
    *_axle_params("front"), *_axle_params("rear"),
    Parameter("engine.speed", "rad/s", kind="list", low=0.0, high=3000.0, description="engine map speed axis [rad/s]"),
    Parameter("engine.throttle", "1", kind="list", low=0.0, high=1.0, description="engine map throttle axis [-]"),
    Parameter("engine.torque", "N.m", kind="table", low=-2000.0, high=5000.0,
              description="engine torque map, rows = speed, columns = throttle [N m]"),
    Parameter("engine.inertia", "kg.m2", low=0.0, high=10.0, required=False, default=0.0,
              description="engine rotating inertia [kg m^2]"),
    Parameter("drivetrain.gear_ratios", "1", kind="list", low=0.1, high=20.0, description="gear ratios, 1st first [-]"),
    Parameter("drivetrain.final_drive", "1", low=0.1, high=20.0, description="final drive ratio [-]"),
    Parameter("drivetrain.primary_ratio", "1", low=0.1, high=20.0, required=False, default=1.0, description="primary ratio [-]"),
    Parameter("drivetrain.efficiency", "1", low=0.1, high=1.0, required=False, default=1.0,
              description="driveline efficiency on torque [-]"),
    Parameter("drivetrain.shift_time", "s", low=0.0, high=2.0, required=False, default=0.06,
              description="torque interruption per upshift [s]"),
    Parameter("hybrid.motor_max_torque", "N.m", low=0.0, high=5000.0, required=False, default=0.0,
              description="electric motor max torque at the driven wheels [N m]"),
    Parameter("hybrid.motor_max_power", "W", low=0.0, high=1e6, required=False, default=0.0,
              description="electric motor deployment power limit [W]"),
    Parameter("powertrain.method", "1", kind="text", required=False,
              description="traction curve used by the workbook: 'engine' (engine map) or 'experiment'"),
]}


@dataclass(frozen=True)
class MappingEntry:
    name: str
    path: str
    unit: str | None


@dataclass(frozen=True)
class VehicleMapping:
    """Parsed vehicle mapping file."""

    path: str
    entries: dict[str, MappingEntry]
    groups: dict[str, str]


def read_vehicle_mapping(path: str | os.PathLike) -> VehicleMapping:
    """Read a vehicle mapping file (TOML); unknown parameter names are an error."""
    path = Path(path)
    doc = read_toml(path, "vehicle mapping file")
    entries = {}
    problems = []
    for name, entry in doc.get("parameters", {}).items():
        if name not in PARAMETERS:
            problems.append(f"[parameters] {name!r} is not a carparam parameter (known: see docs/vehicle-xml.md)")
            continue
        if isinstance(entry, str):
            entry = {"path": entry}
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            problems.append(f"[parameters] {name} = {entry!r}; expected {{ path = \"...\", unit = \"...\" }}")
            continue
        unit = entry.get("unit")
        if unit is not None:
            try:
                to_si(1.0, unit, expect=PARAMETERS[name].unit)
            except UnitError as exc:
                problems.append(f"[parameters] {name}: unit {unit!r}: {exc}")
                continue
        entries[name] = MappingEntry(name, entry["path"], unit)
    for name, p in PARAMETERS.items():
        if p.required and name not in entries and not any(q.startswith(name) for q in problems):
            problems.append(f"[parameters] {name!r} not mapped; it is required ({p.description})")
    if problems:
        raise VehicleParameterError(problems, path)
    groups = {k: str(v) for k, v in doc.get("groups", {}).items()}
    return VehicleMapping(str(path), entries, groups)


@dataclass(frozen=True)
class VehicleParameters:
    """The vehicle's parameters in SI, by canonical name, plus raw access to mapped groups."""

    path: str
    sha256: str
    values: dict
    document: XmlDocument = field(repr=False)
    mapping: VehicleMapping = field(repr=False)

    def __getitem__(self, name: str):
        try:
            return self.values[name]
        except KeyError:
            raise VehicleParameterError(f"parameter {name!r} is not available (not mapped, no default)", self.path) from None

    def get(self, name: str, default=None):
        return self.values.get(name, default)

    def group(self, name: str):
        """The XML element mapped as group ``name`` (e.g. ``aero``), or a clear error."""
        path = self.mapping.groups.get(name)
        if path is None:
            raise VehicleParameterError(f"group {name!r} is not mapped in [groups] of {self.mapping.path}", self.path)
        el = self.document.root.find(path)
        if el is None:
            raise VehicleParameterError(f"group {name!r}: element '{path}' not found", self.path)
        return el

    def resolve_path(self, relative: str) -> Path:
        """A file named in the XML, relative to the XML's folder."""
        return (Path(self.path).parent / relative).resolve()


def _split_attr(path: str) -> tuple[str, str]:
    """Split ``a/b[@name='x']@attr`` into ``("a/b[@name='x']", "attr")`` (attr may be empty)."""
    cut = path.rfind("@")
    if cut < 0 or cut < path.rfind("]"):
        return path, ""
    return path[:cut], path[cut + 1:]


def _numbers(text: str) -> list[float]:
    return [float(t) for t in text.replace(",", " ").split()]


def read_vehicle(xml_path: str | os.PathLike, mapping_path: str | os.PathLike,
                 overrides: dict | None = None) -> VehicleParameters:
    """Read a vehicle parameters XML through its mapping into SI values.

    Parameters
    ----------
    xml_path : path
        The vehicle parameters XML.
    mapping_path : path
        The vehicle mapping TOML (see module docstring).
    overrides : dict, optional
        Canonical parameter -> SI value replacing the XML's (a car variant, e.g. ``car.toml``'s
        ``[vehicle_overrides]``); range-checked like XML values.

    Returns
    -------
    VehicleParameters

    Raises
    ------
    InputFileError
        Malformed XML (line and column).
    VehicleParameterError
        Every missing, malformed, wrong-unit or out-of-range parameter, all at once.
    """
    xml_path = Path(xml_path)
    mapping = read_vehicle_mapping(mapping_path)
    doc = parse_xml(xml_path)
    sha = hashlib.sha256(xml_path.read_bytes()).hexdigest()
    values: dict = {}
    problems: list[str] = []
    fname = xml_path.name
    for name, p in PARAMETERS.items():
        entry = mapping.entries.get(name)
        if entry is None:
            if p.default is not None:
                values[name] = p.default
            continue
        elpath, attr = _split_attr(entry.path)
        try:
            el = doc.root.find(elpath) if elpath not in ("", ".") else doc.root
        except SyntaxError as exc:
            problems.append(f"mapping path {entry.path!r} for {name} is not a valid path: {exc}")
            continue
        if el is None:
            if p.required:
                problems.append(f"{fname}: required parameter {name} missing: no element '{elpath}' "
                                f"(expected {p.description})")
            elif p.default is not None:
                values[name] = p.default
            continue
        line = doc.line_of(el)
        where = f"{fname}:{line} <{el.tag}>" + (f" @{attr}" if attr else "")
        raw = el.get(attr) if attr else (el.text or "")
        if raw is None or not raw.strip():
            if p.required:
                problems.append(f"{where}: {name} has no value; expected {p.description}")
            elif p.default is not None:
                values[name] = p.default
            continue
        if p.kind == "text":
            values[name] = raw.strip()
            continue
        unit = (el.get(f"{attr}_unit") if attr else None) or el.get("unit") or entry.unit or p.unit
        try:
            if dimension(unit) != dimension(p.unit):
                problems.append(f"{where}: {name} given in {unit!r}, a {dimension(unit)}; expected a "
                                f"{dimension(p.unit)} (e.g. {p.unit!r})")
                continue
        except UnitError as exc:
            problems.append(f"{where}: {name}: {exc}")
            continue
        try:
            if p.kind == "scalar":
                nums = _numbers(raw)
                if len(nums) != 1:
                    raise ValueError(f"{len(nums)} numbers")
                value = to_si(nums[0], unit)
                arr = np.array([value])
            elif p.kind == "list":
                arr = to_si(np.array(_numbers(raw)), unit)
                value = arr
            else:
                rows = [r for r in raw.strip().splitlines() if r.strip()]
                table = [_numbers(r) for r in rows]
                if len({len(r) for r in table}) != 1:
                    raise ValueError(f"rows of unequal length {sorted({len(r) for r in table})}")
                arr = to_si(np.array(table), unit)
                value = arr
        except ValueError as exc:
            problems.append(f"{where}: {name} = {raw.strip()[:60]!r} is not numeric ({exc}); expected "
                            f"{'a number' if p.kind == 'scalar' else 'whitespace-separated numbers'} in {unit}")
            continue
        if not np.all(np.isfinite(arr)):
            problems.append(f"{where}: {name} contains NaN or infinity; expected finite values")
            continue
        if np.any(arr < p.low) or np.any(arr > p.high):
            bad = arr[(arr < p.low) | (arr > p.high)].ravel()[0]
            problems.append(f"{where}: {name} = {bad:g} {p.unit} (SI) out of physical range; expected "
                            f"{p.low:g} .. {p.high:g} {p.unit}")
            continue
        values[name] = value
    for name, value in (overrides or {}).items():
        p = PARAMETERS.get(name)
        if p is None:
            problems.append(f"override {name!r} is not a carparam parameter")
            continue
        if p.kind == "text":
            values[name] = str(value)
            continue
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if not np.all(np.isfinite(arr)) or np.any(arr < p.low) or np.any(arr > p.high):
            problems.append(f"override {name} = {value!r} {p.unit}; expected {p.low:g} .. {p.high:g} {p.unit}")
            continue
        values[name] = float(arr[0]) if p.kind == "scalar" else arr
    if problems:
        raise VehicleParameterError(problems, xml_path)
    return VehicleParameters(str(xml_path), sha, values, doc, mapping)
