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

    ignore = ["meta"]             # optional: elements carparam reads nothing from (their subtrees)

``path`` is an ElementTree path from the root, with ``@attr`` for an attribute. The unit of a value
is the one the XML writes (for an attribute ``attr`` the element's ``attr_unit`` attribute, else its
``unit`` attribute; for element text the ``unit`` attribute), else the mapping's ``unit``, else the
parameter's SI unit. An entry with ``unit_override = true`` makes the mapping's ``unit`` win over
the XML's (for an XML whose unit attributes are wrong, or written in a way no unit library reads). Any unit :mod:`carparam.units` reads is accepted.

The XML is read strictly: an element that no mapped parameter, group or ``ignore`` entry covers
(e.g. a misspelt ``<heave_sprng>``), a parameter element that appears more than once, and a value
that is present but empty (``<mass> </mass>``, ``rate=""``) are errors naming the line. An
optional parameter that is absent (not mapped, no element, no attribute) takes its documented
default and is listed in ``VehicleParameters.defaulted``. Every problem of a file (missing,
malformed, wrong unit, out of range, unknown, duplicated, empty) is collected and raised once,
each naming file, line, field, value seen and what was expected. See ``docs/vehicle-xml.md``.
"""

from __future__ import annotations

import difflib
import math
import os
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from carparam.errors import VehicleParameterError
from carparam.io.tomlfile import read_toml
from carparam.io.xmlsafe import XmlDocument, parse_xml
from carparam.units import UnitError, dimension, to_si

__all__ = [
    "Parameter",
    "PARAMETERS",
    "VehicleParameters",
    "VehicleView",
    "read_vehicle",
    "read_vehicle_mapping",
    "group_text",
]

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
    """The canonical parameters of one axle (``front`` / ``rear``): geometry, springs and dampers, tyre and brakes."""
    return [*_axle_geometry_params(axle), *_axle_spring_params(axle), *_axle_brake_params(axle)]


def _axle_geometry_params(a: str) -> list[Parameter]:
    """Wheel position, unsprung mass and spin inertia of axle ``a``."""
    return [
        Parameter(
            f"{a}.wheel_centre_x",
            "m",
            low=-1.0,
            high=6.0,
            description=f"{a} wheel centre x at design position (rearward from front axle) [m]",
        ),
        Parameter(
            f"{a}.wheel_centre_y",
            "m",
            low=0.3,
            high=1.5,
            description=f"{a} right wheel centre y = half track at design position [m]",
        ),
        Parameter(f"{a}.unsprung_mass", "kg", low=1.0, high=200.0, description=f"{a} unsprung mass per corner [kg]"),
        Parameter(
            f"{a}.wheel_spin_inertia",
            "kg.m2",
            low=0.0,
            high=20.0,
            required=False,
            default=0.0,
            description=f"{a} wheel+tyre spin inertia per corner [kg m^2]",
        ),
    ]


def _axle_spring_params(a: str) -> list[Parameter]:
    """Springs, anti-roll bar, dampers (rates and nominal motion ratios) and static camber of axle ``a``."""
    return [
        Parameter(
            f"{a}.spring_rate", "N/m", low=0.0, high=1e7, description=f"{a} corner spring rate at the element [N/m]"
        ),
        Parameter(
            f"{a}.spring_motion_ratio",
            "1",
            low=0.1,
            high=5.0,
            description=f"{a} corner spring motion ratio dz_wheel/ds_spring (nominal) [-]",
        ),
        Parameter(
            f"{a}.heave_spring_rate",
            "N/m",
            low=0.0,
            high=1e7,
            required=False,
            default=0.0,
            description=f"{a} heave spring rate [N/m]",
        ),
        Parameter(
            f"{a}.heave_motion_ratio",
            "1",
            low=0.1,
            high=5.0,
            required=False,
            default=1.0,
            description=f"{a} heave motion ratio 2 dz_avg/ds_heave (nominal) [-]",
        ),
        Parameter(
            f"{a}.arb_rate",
            "N.m/rad",
            low=0.0,
            high=1e7,
            required=False,
            default=0.0,
            description=f"{a} anti-roll bar torsional rate [N m/rad]",
        ),
        Parameter(
            f"{a}.arb_motion_ratio",
            "m",
            low=0.01,
            high=10.0,
            required=False,
            default=1.0,
            description=f"{a} ARB motion ratio t dtheta_car/dtheta_arb (nominal) [m]",
        ),
        Parameter(f"{a}.damper_rate", "N.s/m", low=0.0, high=1e6, description=f"{a} corner damper rate [N s/m]"),
        Parameter(
            f"{a}.heave_damper_rate",
            "N.s/m",
            low=0.0,
            high=1e6,
            required=False,
            default=0.0,
            description=f"{a} heave damper rate [N s/m]",
        ),
        Parameter(
            f"{a}.static_camber",
            "rad",
            low=-0.2,
            high=0.2,
            required=False,
            default=0.0,
            description=f"{a} static camber (negative = top inward) [rad]",
        ),
    ]


def _axle_brake_params(a: str) -> list[Parameter]:
    """Tyre property file and brake caliper / disc / pad of axle ``a``."""
    return [
        Parameter(
            f"{a}.tyre_file", "1", kind="text", description=f"{a} tyre property file (.tir), relative to the XML"
        ),
        Parameter(
            f"{a}.brake_piston_area",
            "m2",
            low=1e-5,
            high=0.1,
            description=f"{a} total piston area of one caliper (all pistons, both sides) [m^2]",
        ),
        Parameter(
            f"{a}.brake_effective_radius", "m", low=0.02, high=0.5, description=f"{a} brake effective radius [m]"
        ),
        Parameter(f"{a}.brake_pad_friction", "1", low=0.05, high=1.5, description=f"{a} pad friction coefficient [-]"),
    ]


PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in [
        Parameter(
            "chassis.mass",
            "kg",
            low=1.0,
            high=5000.0,
            description="chassis (sprung, without driver and ballast) mass [kg]",
        ),
        Parameter("chassis.cog_x", "m", low=-2.0, high=8.0, description="chassis CoG x at design position [m]"),
        Parameter("chassis.cog_y", "m", low=-1.0, high=1.0, description="chassis CoG y [m]"),
        Parameter("chassis.cog_z", "m", low=0.0, high=2.0, description="chassis CoG z at design position [m]"),
        Parameter("chassis.ixx", "kg.m2", low=0.0, high=1e5, description="chassis roll inertia about its CoG [kg m^2]"),
        Parameter(
            "chassis.iyy", "kg.m2", low=0.0, high=1e5, description="chassis pitch inertia about its CoG [kg m^2]"
        ),
        Parameter("chassis.izz", "kg.m2", low=0.0, high=1e5, description="chassis yaw inertia about its CoG [kg m^2]"),
        Parameter("driver.mass", "kg", low=0.0, high=200.0, description="driver mass incl. equipment [kg]"),
        Parameter("driver.cog_x", "m", low=-2.0, high=8.0, description="driver CoG x [m]"),
        Parameter("driver.cog_y", "m", low=-1.0, high=1.0, required=False, default=0.0, description="driver CoG y [m]"),
        Parameter("driver.cog_z", "m", low=0.0, high=2.0, description="driver CoG z at design position [m]"),
        Parameter(
            "ballast.mass", "kg", low=0.0, high=500.0, required=False, default=0.0, description="ballast mass [kg]"
        ),
        Parameter(
            "ballast.cog_x", "m", low=-2.0, high=8.0, required=False, default=0.0, description="ballast CoG x [m]"
        ),
        Parameter(
            "ballast.cog_y", "m", low=-1.0, high=1.0, required=False, default=0.0, description="ballast CoG y [m]"
        ),
        Parameter(
            "ballast.cog_z", "m", low=0.0, high=2.0, required=False, default=0.0, description="ballast CoG z [m]"
        ),
        Parameter(
            "chassis.ride_height_front_x",
            "m",
            low=-2.0,
            high=8.0,
            description="front ride-height reference point x [m]",
        ),
        Parameter(
            "chassis.ride_height_front_z",
            "m",
            low=-0.1,
            high=0.5,
            description="front ride-height reference point z at design [m]",
        ),
        Parameter(
            "chassis.ride_height_rear_x", "m", low=-2.0, high=8.0, description="rear ride-height reference point x [m]"
        ),
        Parameter(
            "chassis.ride_height_rear_z",
            "m",
            low=-0.1,
            high=0.5,
            description="rear ride-height reference point z at design [m]",
        ),
        *_axle_params("front"),
        *_axle_params("rear"),
        Parameter(
            "engine.speed", "rad/s", kind="list", low=0.0, high=3000.0, description="engine map speed axis [rad/s]"
        ),
        Parameter("engine.throttle", "1", kind="list", low=0.0, high=1.0, description="engine map throttle axis [-]"),
        Parameter(
            "engine.torque",
            "N.m",
            kind="table",
            low=-2000.0,
            high=5000.0,
            description="engine torque map, rows = speed, columns = throttle [N m]",
        ),
        Parameter(
            "engine.inertia",
            "kg.m2",
            low=0.0,
            high=10.0,
            required=False,
            default=0.0,
            description="engine rotating inertia [kg m^2]",
        ),
        Parameter(
            "drivetrain.gear_ratios", "1", kind="list", low=0.1, high=20.0, description="gear ratios, 1st first [-]"
        ),
        Parameter("drivetrain.final_drive", "1", low=0.1, high=20.0, description="final drive ratio [-]"),
        Parameter(
            "drivetrain.primary_ratio",
            "1",
            low=0.1,
            high=20.0,
            required=False,
            default=1.0,
            description="primary ratio [-]",
        ),
        Parameter(
            "drivetrain.efficiency",
            "1",
            low=0.1,
            high=1.0,
            required=False,
            default=1.0,
            description="driveline efficiency on torque [-]",
        ),
        Parameter(
            "drivetrain.shift_time",
            "s",
            low=0.0,
            high=2.0,
            required=False,
            default=0.06,
            description="torque interruption per upshift [s]",
        ),
        Parameter(
            "hybrid.motor_max_torque",
            "N.m",
            low=0.0,
            high=5000.0,
            required=False,
            default=0.0,
            description="electric motor max torque at the driven wheels [N m]",
        ),
        Parameter(
            "hybrid.motor_max_power",
            "W",
            low=0.0,
            high=1e6,
            required=False,
            default=0.0,
            description="electric motor deployment power limit [W]",
        ),
        Parameter(
            "hybrid.motor_energy_max",
            "J",
            low=0.0,
            high=1e9,
            required=False,
            description="electric motor energy budget per lap, counted at the wheels [J] (required with a motor)",
        ),
        Parameter(
            "hybrid.motor_speed_min",
            "m/s",
            low=0.0,
            high=200.0,
            required=False,
            description="lowest vehicle speed the motor deploys at [m/s] (required with a motor)",
        ),
        Parameter(
            "hybrid.motor_speed_max",
            "m/s",
            low=0.0,
            high=200.0,
            required=False,
            description="highest vehicle speed the motor deploys at [m/s] (required with a motor)",
        ),
        Parameter(
            "powertrain.method",
            "1",
            kind="text",
            required=False,
            description="traction curve used by the workbook: 'engine' (engine map) or 'experiment'",
        ),
    ]
}


@dataclass(frozen=True)
class MappingEntry:
    name: str
    path: str
    unit: str | None
    unit_override: bool = False


@dataclass(frozen=True)
class VehicleMapping:
    """Parsed vehicle mapping file (``ignore``: element paths whose subtrees carparam does not read)."""

    path: str
    entries: dict[str, MappingEntry]
    groups: dict[str, str]
    ignore: tuple[str, ...] = ()


#: Top-level keys of a vehicle mapping file, and the keys of one ``[parameters]`` entry.
MAPPING_TABLES = ("parameters", "groups", "ignore")
MAPPING_ENTRY_KEYS = ("path", "unit", "unit_override")


def _closest(word, choices) -> str:
    near = difflib.get_close_matches(str(word), sorted(map(str, choices)), n=3, cutoff=0.6)
    return f"; closest: {', '.join(near)}" if near else ""


def _path_error(element_path: str) -> str | None:
    """Why ``element_path`` is not an ElementTree path (``chassis/[mass``), or None for a valid one."""
    try:
        ET.Element("root").findall(element_path)
    except (SyntaxError, TypeError, KeyError) as exc:  # ElementTree's path parser raises all three
        return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return None


def read_vehicle_mapping(path: str | os.PathLike) -> VehicleMapping:
    """Read a vehicle mapping file (TOML); unknown parameter names are an error."""
    path = Path(path)
    doc = read_toml(path, "vehicle mapping file")
    entries = {}
    problems = []
    for key in doc:
        if key not in MAPPING_TABLES:
            problems.append(
                f"unknown table or key {key!r}{_closest(key, MAPPING_TABLES)}; expected some of "
                f"{', '.join(MAPPING_TABLES)}"
            )
    for name, entry in doc.get("parameters", {}).items():
        if name not in PARAMETERS:
            problems.append(
                f"[parameters] {name!r} is not a carparam parameter{_closest(name, PARAMETERS)} "
                "(known: see docs/vehicle-xml.md)"
            )
            continue
        if isinstance(entry, str):
            entry = {"path": entry}
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            problems.append(f'[parameters] {name} = {entry!r}; expected {{ path = "...", unit = "..." }}')
            continue
        bad = [k for k in entry if k not in MAPPING_ENTRY_KEYS]
        if bad:
            problems.append(
                f"[parameters] {name}: unknown key {bad[0]!r}{_closest(bad[0], MAPPING_ENTRY_KEYS)}; "
                f"expected some of {', '.join(MAPPING_ENTRY_KEYS)}"
            )
            continue
        if entry.get("unit") is not None and not isinstance(entry["unit"], str):
            problems.append(f"[parameters] {name}: unit = {entry['unit']!r}; expected a unit string")
            continue
        unit = entry.get("unit")
        override = entry.get("unit_override", False)
        if not isinstance(override, bool) or override and unit is None:
            problems.append(
                f"[parameters] {name}: unit_override = {override!r}"
                + ("" if isinstance(override, bool) else "; expected true or false")
                + ('; expected a unit = "..." to override the XML\'s with' if unit is None else "")
            )
            continue
        if unit is not None:
            try:
                to_si(1.0, unit, expect=PARAMETERS[name].unit)
            except UnitError as exc:
                problems.append(f"[parameters] {name}: unit {unit!r}: {exc}")
                continue
        bad_path = _path_error(_split_attr(entry["path"])[0] or ".")
        if bad_path is not None:
            problems.append(f"[parameters] {name}: path {entry['path']!r} is not a valid element path ({bad_path})")
            continue
        entries[name] = MappingEntry(name, entry["path"], unit, override)
    for name, p in PARAMETERS.items():
        if p.required and name not in entries and not any(q.startswith(f"[parameters] {name}") for q in problems):
            problems.append(f"[parameters] {name!r} not mapped; it is required ({p.description})")
    groups = doc.get("groups", {})
    if not isinstance(groups, dict) or not all(isinstance(v, str) for v in groups.values()):
        problems.append(f'[groups] = {groups!r}; expected name = "element path" entries')
        groups = {}
    for name, gpath in groups.items():
        if (bad_path := _path_error(gpath)) is not None:
            problems.append(f"[groups] {name}: path {gpath!r} is not a valid element path ({bad_path})")
    ignore = doc.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(v, str) and v.strip() for v in ignore):
        problems.append(f"ignore = {ignore!r}; expected a list of element paths")
        ignore = []
    for entry in ignore:
        if (bad_path := _path_error(entry)) is not None:
            problems.append(f"ignore entry {entry!r} is not a valid element path ({bad_path})")
    if problems:
        raise VehicleParameterError(problems, path)
    return VehicleMapping(str(path), entries, dict(groups), tuple(ignore))


@dataclass(frozen=True)
class VehicleParameters:
    """The vehicle's parameters in SI, by canonical name, plus raw access to mapped groups."""

    path: str
    sha256: str
    values: dict
    document: XmlDocument = field(repr=False)
    mapping: VehicleMapping = field(repr=False)
    #: optional parameters absent from the mapping or the XML that took their documented default
    defaulted: tuple[str, ...] = ()
    #: resolved folders files named in the XML may lie in (empty: the XML's folder)
    allowed_roots: tuple = ()

    def __getitem__(self, name: str):
        try:
            return self.values[name]
        except KeyError:
            raise VehicleParameterError(
                f"parameter {name!r} is not available (not mapped, no default)", self.path
            ) from None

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

    def resolve_path(self, relative: str, what: str = "file named in the XML") -> Path:
        """A file named in the XML, relative to the XML's folder, checked to stay inside the allowed roots.

        Raises
        ------
        VehicleParameterError
            The path resolves outside the car folder and its allowed roots (or the XML's folder
            when none were given), or cannot be resolved (symlink loop).
        """
        from carparam.errors import InputFileError
        from carparam.io.car import resolve_inside

        roots = self.allowed_roots or (Path(self.path).resolve().parent,)
        try:
            return resolve_inside(relative, Path(self.path).parent, roots, what=what, file=self.path)
        except InputFileError as exc:
            raise VehicleParameterError(exc.detail, self.path) from None

    def view(self, names, groups=(), *, reader: str, declare: str = "") -> VehicleView:
        """The same vehicle with only ``names`` and ``groups`` readable (see :class:`VehicleView`).

        Parameters
        ----------
        names, groups : iterable of str
            Canonical parameters and ``[groups]`` names that may be read.
        reader : str
            Who reads (``"stage braking"``), named in the error of an undeclared read.
        declare : str
            Where to declare a further read (the error says so).
        """
        names, groups = frozenset(names), frozenset(groups)
        return VehicleView(
            self.path,
            self.sha256,
            {k: v for k, v in self.values.items() if k in names},
            self.document,
            self.mapping,
            tuple(d for d in self.defaulted if d in names),
            self.allowed_roots,
            readable=names,
            readable_groups=groups,
            reader=reader,
            declare=declare,
        )


@dataclass(frozen=True)
class VehicleView(VehicleParameters):
    """A vehicle of which only some parameters and groups may be read (what a cache key covers).

    A stage's cache key holds the values of the parameters and groups it reads, not the whole XML
    (:func:`carparam.stage_key.vehicle_reads`); the stage runs on this view of the vehicle, so reading
    anything else (``view[name]``, ``view.get(name)``, ``view.group(name)``) raises
    :class:`~carparam.errors.StageError` instead of computing a result its key does not cover
    (which would be published stale after an edit of that field).
    """

    readable: frozenset = frozenset()
    readable_groups: frozenset = frozenset()
    reader: str = ""
    declare: str = ""

    def _refuse(self, what: str, name: str):
        from carparam.errors import StageError

        return StageError(
            f"{self.reader} reads vehicle {what} {name!r}, which is not among the values its cache key "
            f"covers; declare it{' in ' + self.declare if self.declare else ''} "
            "(or map it in an experiment mapping the stage reads)"
        )

    def __getitem__(self, name: str):
        if name not in self.readable:
            raise self._refuse("parameter", name)
        return super().__getitem__(name)

    def get(self, name: str, default=None):
        if name not in self.readable:
            raise self._refuse("parameter", name)
        return super().get(name, default)

    def group(self, name: str):
        if name not in self.readable_groups:
            raise self._refuse("group", name)
        return super().group(name)


def group_text(vehicle: VehicleParameters, name: str) -> str | None:
    """Group ``name`` as canonical XML (the part of a cache key it is); None when unmapped or absent.

    C14N 2.0 without comments, each element's text with its runs of whitespace made one space and
    stripped: comments, indentation, line breaks and attribute order do not change it; any value
    does (``0.93`` and ``0.930`` count as different). Group readers split text on whitespace
    (``carparam.aero.maps``), so this never hides an edit they would see.
    """

    path = vehicle.mapping.groups.get(name)
    if path is None:
        return None
    el = vehicle.document.root.find(path)
    if el is None:
        return None
    key = (vehicle.document.sha256, path)
    with _GROUP_LOCK:
        if key[0] and key in _GROUP_TEXT:
            return _GROUP_TEXT[key]
    copy = ET.fromstring(ET.tostring(el, encoding="unicode"))  # the shared document stays untouched
    copy.tail = None
    for e in copy.iter():
        e.text = " ".join(e.text.split()) if e.text else None
        e.tail = None
    text = ET.canonicalize(ET.tostring(copy, encoding="unicode"), with_comments=False)
    with _GROUP_LOCK:
        if key[0]:
            _GROUP_TEXT[key] = text
        while len(_GROUP_TEXT) > 16:
            _GROUP_TEXT.pop(next(iter(_GROUP_TEXT)))
    return text


_GROUP_TEXT: dict = {}  # (document sha256, group path) -> group_text (documents are memoised on content)
_GROUP_LOCK = threading.Lock()


def _split_attr(path: str) -> tuple[str, str]:
    """Split ``a/b[@name='x']@attr`` into ``("a/b[@name='x']", "attr")`` (attr may be empty)."""
    cut = path.rfind("@")
    if cut < 0 or cut < path.rfind("]"):
        return path, ""
    return path[:cut], path[cut + 1 :]


def _numbers(text: str) -> list[float]:
    return [float(t) for t in text.replace(",", " ").split()]


def _covered_elements(doc: XmlDocument, mapping: VehicleMapping) -> tuple[set[int], dict]:
    """ids of the elements the mapping covers (mapped, their ancestors, group/ignore subtrees)."""
    parent = {id(c): p for p in doc.root.iter() for c in p}
    covered: set[int] = {id(doc.root)}

    def mark_up(el):
        key = id(el)
        while key not in covered:
            covered.add(key)
            up = parent.get(key)
            if up is None:
                break
            key = id(up)

    def mark_subtree(el):
        up = parent.get(id(el))
        if up is not None:
            mark_up(up)  # a group or ignored element's ancestors: known, as the element's own subtree
        for sub in el.iter():
            covered.add(id(sub))

    for entry in mapping.entries.values():
        elpath, _attr = _split_attr(entry.path)
        try:
            found = [doc.root] if elpath in ("", ".") else doc.root.findall(elpath)
        except SyntaxError:
            continue
        for el in found:
            mark_up(el)
    for path in (*mapping.groups.values(), *mapping.ignore):
        try:
            for el in doc.root.findall(path):
                mark_subtree(el)
        except SyntaxError:
            continue
    return covered, parent


def _element_path(el, parent: dict) -> str:
    """The ElementTree path of ``el`` from the root (``Car/Occupants/Driver``), root itself ``.``."""
    steps = []
    while id(el) in parent:
        steps.append(el.tag)
        el = parent[id(el)]
    return "/".join(reversed(steps)) or "."


def _unknown_subtrees(doc: XmlDocument, mapping: VehicleMapping, covered: set, parent: dict, fname: str) -> list[str]:
    """One problem per topmost element no mapping entry covers, with its path and element count."""
    known = sorted({_element_path(e, parent) for e in doc.root.iter() if id(e) in covered and e is not doc.root})
    known_tags = sorted({e.tag for e in doc.root.iter() if id(e) in covered})
    out = []
    for el in doc.root.iter():
        if id(el) in covered or id(parent.get(id(el))) not in covered:
            continue  # covered, or inside an unknown subtree already reported at its top
        path = _element_path(el, parent)
        n = sum(1 for _ in el.iter())
        size = "" if n == 1 else f", a subtree of {n} elements, none read"
        near = difflib.get_close_matches(path, known, n=1, cutoff=0.8)
        same_tag = [p for p in known if p.rsplit("/", 1)[-1] == el.tag]
        if near:
            hint = f"; closest: {near[0].rsplit('/', 1)[-1]} (mapped path {near[0]})"
        elif same_tag:
            hint = f"; a <{el.tag}> is mapped at {same_tag[0]}, not here"
        else:
            hint = _closest(el.tag, [t for t in known_tags if t != el.tag])
        out.append(
            f"{fname}:{doc.line_of(el)} <{el.tag}>: element not known to the mapping "
            f"{Path(mapping.path).name} (path '{path}'{size}: no parameter, group or ignore entry covers it)"
            f"{hint}; expected a mapped element "
            f'(or list it in ignore: ignore = ["{path}"])'
        )
    return out


def _unmatched_ignores(doc: XmlDocument, mapping: VehicleMapping) -> list[str]:
    """One problem per ``ignore`` entry that matches no element (a bare nested name matches nothing)."""
    parent = {id(c): p for p in doc.root.iter() for c in p}
    paths = sorted({_element_path(e, parent) for e in doc.root.iter() if e is not doc.root})
    out = []
    for entry in mapping.ignore:
        try:
            if doc.root.findall(entry):
                continue
        except SyntaxError as exc:
            out.append(f"{Path(mapping.path).name}: ignore entry {entry!r} is not a valid element path: {exc}")
            continue
        tail = [p for p in paths if p.rsplit("/", 1)[-1] == entry.rsplit("/", 1)[-1]]
        near = tail or difflib.get_close_matches(entry, paths, n=3, cutoff=0.5)
        out.append(
            f"{Path(mapping.path).name}: ignore entry {entry!r} matches no element of the XML (paths start at "
            f"the root's children)"
            + (f"; closest: {', '.join(near[:3])}" if near else "")
            + "; expected an element path"
        )
    return out


#: the deployment rule of a driven-axle motor: required where the car has one
HYBRID_DEPLOYMENT = ("hybrid.motor_energy_max", "hybrid.motor_speed_min", "hybrid.motor_speed_max")


def _hybrid_problems(values: dict) -> list[str]:
    """A motor (``hybrid.motor_max_torque`` and ``motor_max_power`` > 0) needs its energy budget and speed window."""
    if not (values.get("hybrid.motor_max_torque", 0.0) > 0 and values.get("hybrid.motor_max_power", 0.0) > 0):
        return []
    out = [
        f"{name} missing: the car has a motor (hybrid.motor_max_torque = {values['hybrid.motor_max_torque']:g} N.m, "
        f"hybrid.motor_max_power = {values['hybrid.motor_max_power']:g} W); expected {PARAMETERS[name].description}"
        for name in HYBRID_DEPLOYMENT
        if name not in values
    ]
    lo, hi = values.get("hybrid.motor_speed_min"), values.get("hybrid.motor_speed_max")
    if lo is not None and hi is not None and not lo < hi:
        out.append(
            f"hybrid.motor_speed_min = {lo:g} m/s, hybrid.motor_speed_max = {hi:g} m/s; expected min < max "
            "(the motor's deployment window)"
        )
    return out


#: the outcome of a parameter that takes its documented default (``Parameter.default``)
_DEFAULT = object()


def read_vehicle(
    xml_path: str | os.PathLike, mapping_path: str | os.PathLike, overrides: dict | None = None, *, allowed_roots=None
) -> VehicleParameters:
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
    allowed_roots : sequence of path, optional
        Folders the files named in the XML (tyre files) may lie in; default: the XML's folder.

    Returns
    -------
    VehicleParameters

    Raises
    ------
    InputFileError
        Malformed XML (line and column).
    VehicleParameterError
        Every missing, malformed, wrong-unit, out-of-range, empty or duplicated parameter and every
        element the mapping does not cover, all at once.
    """
    xml_path = Path(xml_path)
    mapping = read_vehicle_mapping(mapping_path)
    doc = parse_xml(xml_path)
    fname = xml_path.name
    values, defaulted, problems = _read_parameters(doc, mapping, fname)
    problems += _group_problems(doc, mapping, fname)
    covered, parent = _covered_elements(doc, mapping)
    problems += _unknown_subtrees(doc, mapping, covered, parent, fname)
    problems += _unmatched_ignores(doc, mapping)
    problems += _apply_overrides(values, defaulted, overrides or {})
    problems += _hybrid_problems(values)
    if problems:
        raise VehicleParameterError(problems, xml_path)
    roots = tuple(Path(r).resolve() for r in allowed_roots) if allowed_roots else ()
    return VehicleParameters(str(xml_path), doc.sha256, values, doc, mapping, tuple(defaulted), roots)


def _read_parameters(doc: XmlDocument, mapping: VehicleMapping, fname: str) -> tuple[dict, list[str], list[str]]:
    """Every canonical parameter from the XML: ``(values [SI], defaulted names, problems)``, in ``PARAMETERS`` order."""
    values: dict = {}
    defaulted: list[str] = []
    problems: list[str] = []
    for name, p in PARAMETERS.items():
        entry = mapping.entries.get(name)
        value, problem = (_DEFAULT, None) if entry is None else _read_parameter(doc, fname, name, p, entry)
        if problem is not None:
            problems.append(problem)
        elif value is _DEFAULT:
            if p.default is not None:
                values[name] = p.default
                defaulted.append(name)
        else:
            values[name] = value
    return values, defaulted, problems


def _read_parameter(doc: XmlDocument, fname: str, name: str, p: Parameter, entry) -> tuple[object, str | None]:
    """One mapped parameter: ``(SI value, None)``, ``(_DEFAULT, None)`` when absent and optional, or ``(None, problem)``."""
    elpath, attr = _split_attr(entry.path)
    el, problem = _find_parameter_element(doc, fname, name, entry.path)
    if problem is not None:
        return None, problem
    if el is None:
        if p.required:
            return None, f"{fname}: required parameter {name} missing: no element '{elpath}' (expected {p.description})"
        return _DEFAULT, None
    where = f"{fname}:{doc.line_of(el)} <{el.tag}>" + (f" @{attr}" if attr else "")
    raw = el.get(attr) if attr else (el.text or "")
    if raw is None:  # only an attribute can be absent (an element's text is "" at least)
        return (None, f"{where}: {name} has no value; expected {p.description}") if p.required else (_DEFAULT, None)
    if not raw.strip():
        default = "" if p.required else f" (or leave the element out for the default {_default_text(p)})"
        return None, f"{where}: {name} is present but empty; expected {p.description}{default}"
    if p.kind == "text":
        return raw.strip(), None
    xml_unit = (el.get(f"{attr}_unit") if attr else None) or el.get("unit")
    unit: str = (entry.unit or p.unit) if entry.unit_override else (xml_unit or entry.unit or p.unit)
    problem = _unit_problem(where, name, unit, p)
    if problem is not None:
        return None, problem
    try:
        value, arr = _parse_value(raw, p.kind, unit)
    except ValueError as exc:
        return None, (
            f"{where}: {name} = {raw.strip()[:60]!r} is not numeric ({exc}); expected "
            f"{'a number' if p.kind == 'scalar' else 'whitespace-separated numbers'} in {unit}"
        )
    problem = _range_problem(where, name, arr, p)
    return (None, problem) if problem is not None else (value, None)


def _default_text(p: Parameter) -> str:
    """How a problem names an optional parameter's default (``none`` without one)."""
    return str(p.default) if p.default is not None else "none"


def _find_parameter_element(doc: XmlDocument, fname: str, name: str, path: str) -> tuple[ET.Element | None, str | None]:
    """The one element a mapping ``path`` names (None when absent), or a problem (bad path, given twice)."""
    elpath, _attr = _split_attr(path)
    try:
        found = doc.root.findall(elpath) if elpath not in ("", ".") else [doc.root]
    except SyntaxError as exc:
        return None, f"mapping path {path!r} for {name} is not a valid path: {exc}"
    if len(found) > 1:
        lines = ", ".join(str(doc.line_of(e)) for e in found)
        return None, (
            f"{fname}:{doc.line_of(found[1])} <{found[1].tag}>: {name} (path '{elpath}') is given "
            f"{len(found)} times, at lines {lines}; expected one element"
        )
    return (found[0] if found else None), None


def _unit_problem(where: str, name: str, unit: str, p: Parameter) -> str | None:
    """A problem when ``unit`` is unreadable or not of the parameter's dimension; None when it fits."""
    try:
        if dimension(unit) != dimension(p.unit):
            return f"{where}: {name} given in {unit!r}, a {dimension(unit)}; expected a {dimension(p.unit)} (e.g. {p.unit!r})"
    except UnitError as exc:
        return f"{where}: {name}: {exc}"
    return None


def _parse_value(raw: str, kind: str, unit: str) -> tuple[object, np.ndarray]:
    """``raw`` text of a ``scalar``, ``list`` or ``table`` in ``unit`` as ``(SI value, its values as an array)``.

    Raises ValueError for text that is not numbers of that shape.
    """
    if kind == "scalar":
        nums = _numbers(raw)
        if len(nums) != 1:
            raise ValueError(f"{len(nums)} numbers")
        value = to_si(nums[0], unit)
        return value, np.array([value])
    if kind == "list":
        arr = to_si(np.array(_numbers(raw)), unit)
        return arr, arr
    rows = [r for r in raw.strip().splitlines() if r.strip()]
    table = [_numbers(r) for r in rows]
    if len({len(r) for r in table}) != 1:
        raise ValueError(f"rows of unequal length {sorted({len(r) for r in table})}")
    arr = to_si(np.array(table), unit)
    return arr, arr


def _range_problem(where: str, name: str, arr: np.ndarray, p: Parameter) -> str | None:
    """A problem when a value [SI] is not finite or outside the parameter's physical range; None when inside."""
    if not np.all(np.isfinite(arr)):
        return f"{where}: {name} contains NaN or infinity; expected finite values"
    if np.any(arr < p.low) or np.any(arr > p.high):
        bad = arr[(arr < p.low) | (arr > p.high)].ravel()[0]
        return (
            f"{where}: {name} = {bad:g} {p.unit} (SI) out of physical range; expected {p.low:g} .. {p.high:g} {p.unit}"
        )
    return None


def _group_problems(doc: XmlDocument, mapping: VehicleMapping, fname: str) -> list[str]:
    """One problem per ``[groups]`` entry whose path is invalid or names more than one element."""
    problems = []
    for gname, gpath in mapping.groups.items():
        try:
            found = doc.root.findall(gpath)
        except SyntaxError as exc:
            problems.append(f"[groups] {gname} = {gpath!r} is not a valid path: {exc}")
            continue
        if len(found) > 1:
            problems.append(
                f"{fname}:{doc.line_of(found[1])} <{found[1].tag}>: group {gname} (path '{gpath}') is "
                f"given {len(found)} times, at lines {', '.join(str(doc.line_of(e)) for e in found)}; "
                "expected one element"
            )
    return problems


def _apply_overrides(values: dict, defaulted: list[str], overrides: dict) -> list[str]:
    """Put each override [SI] into ``values`` (no longer defaulted); the problems of unknown or out-of-range ones."""
    problems = []
    for name, value in overrides.items():
        param = PARAMETERS.get(name)
        if param is None:
            problems.append(f"override {name!r} is not a carparam parameter{_closest(name, PARAMETERS)}")
            continue
        if param.kind == "text":
            values[name] = str(value)
            continue
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if not np.all(np.isfinite(arr)) or np.any(arr < param.low) or np.any(arr > param.high):
            problems.append(
                f"override {name} = {value!r} {param.unit}; expected {param.low:g} .. {param.high:g} {param.unit}"
            )
            continue
        values[name] = float(arr[0]) if param.kind == "scalar" else arr
        if name in defaulted:
            defaulted.remove(name)
    return problems
