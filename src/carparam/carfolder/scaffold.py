"""Scaffold a car folder from a user's XML, FMUs and .tir files (``carparam new-car``).

:func:`scaffold_car` copies the files into a new car folder and writes ``car.toml`` and one mapping
skeleton per file: ``mappings/vehicle.toml`` with, for every carparam vehicle parameter, the XML
element or attribute that looks most like it, and one experiment mapping per FMU with, for every
signal of :data:`carparam.signals.EXPERIMENT_SIGNALS`, the closest FMU variables and their units
(and, under ``[parameters]``, vehicle parameters or .tir keys for the FMU's own parameters).

Every confident suggestion is written as a comment starting with :data:`CONFIRM` (``# confirm: ``)
with its reason: it takes effect only once the user has checked it and deleted that prefix, so a
wrong guess never turns into a silently wrong number. A suggestion that is not confident (a close
second candidate, one value the best match of two parameters or signals, an implausible value or
place) is left unset (``"?"``) with its candidates and the doubt. :func:`unconfirmed_lines` lists
the suggestions still waiting. Where no unit can be read from the file the suggestion says
``unit = "?"``, which the readers refuse until it is replaced.

Matching is by words, then by meaning: names and descriptions are split into lower-case tokens
(``wheelFL.r_0[3]`` -> ``wheel fl position z``: Modelica's ``r_0[i]`` / ``r_CM[i]`` are a position's
x, y, z, ``I[i,i]`` an inertia, a capital ``F``/``R`` ending a word a side; a few synonyms such as
``cg`` -> ``cog``), scored by shared tokens and name similarity, and filtered by unit dimension (a
variable in ``mm`` is never suggested for a mass; torque and energy, one dimension, by their units:
an ``N.m`` value is no energy budget), by words that make another quantity (a
``loaded`` radius, a shift's ``open`` time), by the part of the car (nothing under ``Driver`` is
an axle's) and, for XML values, by the parameter's physical range and kind (number, list, table,
text) and place (a driver's or ballast's CoG inside the wheelbase and above the floor).
"""

from __future__ import annotations

import difflib
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from carparam.errors import InputFileError
from carparam.io.atomic import atomic_write_text
from carparam.signals import EXPERIMENT_SIGNALS, Signal
from carparam.units import UNITS, UnitError, dimension, to_si

__all__ = [
    "CONFIRM",
    "XmlValue",
    "FmuVariable",
    "Candidate",
    "ScaffoldResult",
    "xml_values",
    "fmu_variables",
    "suggest_xml_paths",
    "suggest_fmu_variables",
    "scaffold_car",
    "unconfirmed_lines",
]

#: prefix of every suggestion line the user has to check (delete it to accept the suggestion)
CONFIRM = "# confirm: "

_STOP = {
    "a",
    "an",
    "the",
    "of",
    "at",
    "to",
    "in",
    "on",
    "and",
    "or",
    "per",
    "by",
    "for",
    "from",
    "with",
    "incl",
    "about",
    "its",
    "is",
    "own",
    "be",
    "as",
    "any",
    "one",
    "all",
    "this",
    "that",
    "value",
    "values",
}
_SYNONYMS = {
    "f": "front",
    "r": "rear right",
    "l": "left",
    "lh": "left",
    "frt": "front",
    "rr": "rr",
    "cg": "cog",
    "com": "cog",
    "centre": "centre",
    "center": "centre",
    "weight": "mass",
    "m": "mass",
    "stiffness": "rate",
    "k": "rate",
    "damping": "damper",
    "c": "rate",  # Modelica: spring c, damper d (the unit tells them apart where a file says c for damping)
    "d": "damper",
    "antiroll": "arb",
    "sway": "arb",
    "stabilizer": "arb",
    "stabiliser": "arb",
    "mr": "motion ratio",
    "wc": "wheel centre",
    "ixx": "ixx roll inertia",
    "iyy": "iyy pitch inertia",
    "izz": "izz yaw inertia",
    "pos": "position",
    "vel": "speed",
    "velocity": "speed",
    "omega": "speed",
    "trq": "torque",
    "tq": "torque",
    "rpm": "speed",
    "fz": "load",
    "re": "rolling radius",
    "rh": "ride height",
    "ratios": "ratio",
    "gears": "gear",
    "tyre": "tyre",
    "tire": "tyre",
    "tires": "tyre",
    "tyres": "tyre",
    "wheels": "wheel",
    "pads": "pad",
    "rack": "steer",
    "steering": "steer",
    "body": "chassis",
    "pilot": "driver",
    "third": "heave",
    "pedal": "throttle",
    "gearbox": "gear",
    "w": "speed",
    "tau": "torque",
    "j": "inertia",
    "eta": "efficiency",
    "eff": "effective",
    "cm": "cog",
    "transmission": "gear drivetrain",
    "driveline": "drivetrain",
    "whole": "total",
}


_SIDE_LETTER = {"F": "front", "R": "rear", "L": "left"}


def _tokens(text: str) -> set[str]:
    """Lower-case word tokens of a name or description, camelCase split, synonyms expanded."""
    text = re.sub(r"(?i)cog", " cog ", text or "")
    # Modelica/Dymola conventions: r_0[1] / r_CM[2] are the x / y of a position, I[1,1] the roll inertia
    text = re.sub(r"\[\s*([123])\s*,\s*\1\s*\]", lambda m: " i" + "xyz"[int(m[1]) - 1] * 2 + " ", text)
    text = re.sub(r"(?i)(\br|_0|cm|pos\w*)\s*\[\s*([123])\s*\]", lambda m: f"{m[1]} {'xyz'[int(m[2]) - 1]} ", text)
    # Modelica's v_x, a_y, w_z: one quantity along an axis (vx, ay, wz), besides its letter and axis
    text = re.sub(r"(?<![A-Za-z0-9])([avw])_([xyz])(?![A-Za-z0-9])", r" \1_\2 \1\2 ", text)
    # r_0 / r_CM (a position) and rEff (a radius) are no side
    text = re.sub(r"(?<![A-Za-z])r(?=_0\b|_0 |_CM|_cm)", "position ", text)
    text = re.sub(r"(?<![A-Za-z])r(?=[A-Z][a-z]|_eff)", "radius ", text)
    # a capital F / R / L at the end of a word is a side (suspF, tyreR); a lone lower-case r is a radius
    text = re.sub(r"([a-z])([FRL])(?![a-zA-Z])", lambda m: f"{m[1]} {_SIDE_LETTER[m[2]]} ", text)
    text = re.sub(r"([a-z])([A-Z])", r"\1 \2", text)
    text = re.sub(r"([A-Za-z]{2,})(\d)", r"\1 \2", text)  # camber0 (not r0, a symbol)
    out: set[str] = set()
    for t in re.split(r"[^A-Za-z0-9]+", text.lower()):
        if not t or t in _STOP:
            continue
        if len(t) > 4 and t.endswith("s") and not t.endswith(("ss", "us", "is")):
            t = t[:-1]  # plural -> singular (ratios, wheels, tyres)
        out.add(t)
        if t in _SYNONYMS:
            out.update(_SYNONYMS[t].split())
    if {"anti", "roll"} <= out:
        out.add("arb")
    if {"centre", "gravity"} <= out:
        out.add("cog")
    return out


_SIDES = {"front": {"front", "fl", "fr"}, "rear": {"rear", "rl", "rr"}}
#: words that make a quantity another one (a radius "loaded", a time "open"): a candidate with one the
#: target lacks is a different quantity
_QUALIFIERS = {
    "loaded",
    "unloaded",
    "open",
    "opening",
    "closing",
    "close",
    "delay",
    "ramp",
    "gap",
    "locked",
    "motor",
    "total",
    "upshift",
    "target",
    "slip",
}
#: and for an FMU parameter: the sprung body's (or an unsprung mass's) CoG height or pitch inertia is
#: not the whole car's (an XML's Sprung/ element holds the chassis's values, so not for XML entries)
_FMU_QUALIFIERS = _QUALIFIERS | {"sprung", "unsprung"}


def _side_conflict(a: set[str], b: set[str]) -> bool:
    """One names the front and the other the rear (or another corner): never a match."""
    corners = {"fl", "fr", "rl", "rr"}
    ca, cb = a & corners, b & corners
    if ca and cb and not ca & cb:
        return True
    sides = {**_SIDES, "left": {"left"}, "right": {"right"}}
    for side, other in (("front", "rear"), ("rear", "front"), ("left", "right"), ("right", "left")):
        if (a & sides[side]) and not (a & sides[other]) and (b & sides[other]) and not (b & sides[side]):
            return True
    return False


def _score(target_name: str, target_text: str, name: str, text: str) -> float:
    """Similarity in [0, ~2] of a target (signal, parameter) and a candidate (variable, XML path)."""
    tn, tt = _tokens(target_name), _tokens(target_text)
    cn, ct = _tokens(name), _tokens(text)
    sided = {"front", "rear", "left", "right", "fl", "fr", "rl", "rr"}
    if _side_conflict(tn if tn & sided else tn | tt, cn | ct):  # "rear ... (rearward from front axle)": rear
        return 0.0
    axes = {"x", "y", "z"}
    if (tn & axes) and (cn & axes) and not (tn & cn & axes):
        return 0.0
    elements = {"heave", "arb", "torsion"}  # a heave spring is not the corner spring
    te, ce = (tn | tt) & elements, (cn | ct) & elements
    if ce - te and (te or "corner" in tn | tt):
        return 0.0
    if tn & elements and not ce and (cn | ct) & {"spring", "damper", "corner"}:
        return 0.0  # an ARB / heave quantity is not the corner spring's or damper's
    shared_names = len(tn & cn) / max(len(tn), 1) ** 0.5 / max(len(cn), 1) ** 0.5  # cosine of the name words
    named_in_text = len(tn & ct) / max(len(tn), 1)  # a symbolic name (tyreFL.rEff) explained by its description
    shared_all = len((tn | tt) & (cn | ct)) / max(len(tn | tt), 1)
    seq = difflib.SequenceMatcher(None, target_name.lower(), name.lower()).ratio()
    score = 2.0 * shared_names + 0.5 * shared_all + 0.5 * seq + 0.5 * named_in_text
    if cn & _QUALIFIERS - (tn | tt):
        score *= 0.5  # a loaded radius is not the rolling radius, a shift's open time not the shift time
    sides = _SIDES["front"] | _SIDES["rear"]
    if not (tn | tt) & sides and cn & sides:
        score *= 0.7  # a whole-car quantity is seldom found under one axle
    return score


#: the energy units of carparam's "torque or energy" dimension: an energy is no torque, and back
_ENERGY_UNITS = frozenset({"J", "kJ", "MJ"})


def _same_quantity(unit: str, p_unit: str) -> bool:
    """Torque and energy share a dimension (N m = J); a value in one is never a parameter in the other."""
    return (unit in _ENERGY_UNITS) == (p_unit in _ENERGY_UNITS)


def _unit_dimension(unit: str | None) -> str | None:
    try:
        return dimension(unit) if unit else None
    except UnitError:
        return None


# ----------------------------------------------------------------------------------------- the XML


@dataclass(frozen=True)
class XmlValue:
    """One value of the user's XML: an element's text or one attribute.

    ``path`` is the ElementTree path the vehicle mapping takes (``@attr`` for an attribute);
    ``unit`` the unit the XML states for it (``unit`` / ``<attr>_unit`` attribute), if any.
    """

    path: str
    raw: str
    line: int | None
    unit: str | None
    numbers: tuple[float, ...] | None  # None: not numeric
    rows: int = 1


def _numbers(raw: str):
    try:
        return tuple(float(t) for t in raw.replace(",", " ").split())
    except ValueError:
        return None


def xml_values(xml_path: str | os.PathLike) -> list[XmlValue]:
    """Every element text and attribute of an XML file, with the path a vehicle mapping would use.

    Siblings of one tag are told apart by a ``name``/``id``/``side``/``position`` attribute
    (``axle[@name='front']``) or else by position (``axle[2]``, 1-based).

    Raises
    ------
    InputFileError
        The file is not well-formed XML (line and column).
    """
    from carparam.io.xmlsafe import parse_xml

    doc = parse_xml(xml_path)
    out: list[XmlValue] = []
    unit_attrs = {"unit", "units"}

    def walk(el, path):
        a_unit = el.get("unit") or el.get("units")
        for attr, raw in el.attrib.items():
            if attr in unit_attrs or attr.endswith("_unit"):
                continue
            unit = el.get(f"{attr}_unit") or a_unit
            out.append(XmlValue(f"{path}@{attr}", raw, doc.line_of(el), unit, _numbers(raw)))
        text = (el.text or "").strip()
        if text:
            rows = [r for r in text.splitlines() if r.strip()]
            out.append(XmlValue(path or ".", text, doc.line_of(el), a_unit, _numbers(text), len(rows)))
        children = list(el)
        for tag in dict.fromkeys(c.tag for c in children):
            same = [c for c in children if c.tag == tag]
            for k, c in enumerate(same, start=1):
                key = next((a for a in ("name", "id", "side", "position", "axle", "corner") if a in c.attrib), None)
                if len(same) == 1:
                    step = tag
                elif key is not None and sum(1 for s in same if s.get(key) == c.get(key)) == 1:
                    step = f"{tag}[@{key}='{c.get(key)}']"
                else:
                    step = f"{tag}[{k}]"
                walk(c, f"{path}/{step}" if path else step)

    walk(doc.root, "")
    return out


@dataclass(frozen=True)
class Candidate:
    """A suggested match: what (XML path or FMU variable), its unit, score and a note for the user."""

    name: str
    unit: str | None
    score: float
    note: str = ""
    confident: bool = True  #: False: listed as a candidate only, the mapping line is left unset
    reason: str = ""  #: why it is (or is not) confident


def _plausible(p, v: XmlValue) -> tuple[bool, str]:
    """Whether XML value ``v`` can be vehicle parameter ``p`` (kind, unit dimension, physical range).

    Returns ``(plausible, unit)``: ``unit`` is the one unit that puts a value without a stated unit
    in range, when there is exactly one (else ``""``).
    """
    if p.kind == "text":
        if p.name.endswith("tyre_file"):
            return v.raw.lower().endswith(".tir"), ""
        return v.numbers is None, ""
    if v.numbers is None or not v.numbers:
        return False, ""
    n = len(v.numbers)
    if p.kind == "scalar" and n != 1 or p.kind == "list" and (n < 2 or v.rows != 1) or p.kind == "table" and v.rows < 2:
        return False, ""
    if v.unit is not None:
        if _unit_dimension(v.unit) != _unit_dimension(p.unit) or not _same_quantity(v.unit, p.unit):
            return False, ""
        si = [to_si(x, v.unit) for x in v.numbers]
        if any(not (p.low <= x <= p.high) for x in si):
            return False, ""
        return True, ""
    # no unit in the XML: some unit of the parameter's dimension must put it in range; when all such
    # units are one and the same (a gear ratio of 2.92 is no percentage), that one is the suggestion
    dim = _unit_dimension(p.unit)
    units = [u for u in (UNITS[dim][1] if dim in UNITS else (p.unit,)) if _same_quantity(u, p.unit)]
    fits = [u for u in units if all(p.low <= to_si(x, u) <= p.high for x in v.numbers)]
    if fits and len({to_si(1.0, u) for u in fits}) == 1:
        return True, p.unit if p.unit in fits else fits[0]
    return bool(fits), ""


#: words that place an XML value in one part of the car: a value under another part's words is
#: never that part's parameter (an element under Driver is not an unsprung mass)
_CONTEXT = {
    "driver": {"driver"},
    "ballast": {"ballast"},
    "engine": {"engine"},
    "drivetrain": {"drivetrain", "gear", "final", "primary", "shift", "clutch"},
    "hybrid": {"hybrid", "motor", "electric", "battery"},
    "axle": {"axle", "suspension", "susp", "wheel", "corner", "spring", "damper", "arb", "heave", "tyre", "brake"},
}
_GROUP_OF = {"front": "axle", "rear": "axle", "powertrain": "drivetrain"}
#: a confident suggestion leads the next candidate by this much score
_MARGIN = 0.15


def _context_problem(p, path_tokens: set[str]) -> tuple[bool, str]:
    """(refused, why not confident): the XML path's words against the part of the car ``p`` belongs to."""
    group = _GROUP_OF.get(p.name.split(".")[0], p.name.split(".")[0])
    own = _CONTEXT.get(group, set())
    for other, words in _CONTEXT.items():
        if other == group or not path_tokens & words or own & path_tokens:
            continue
        if group == "chassis" and other == "axle" and not path_tokens & {"driver", "ballast"}:
            continue  # the chassis's values may sit beside axle words (ride-height points)
        if {group, other} == {"engine", "drivetrain"} or {group, other} == {"engine", "hybrid"}:
            continue
        return True, f"under {other} words ({', '.join(sorted(path_tokens & words))})"
    if group in ("driver", "ballast") and not own & path_tokens:
        return False, f"no '{group}' in the path"
    return False, ""


def _plausible_place(p, si: float, anchors: dict) -> str:
    """Why an SI value cannot be ``p`` given the car's other values (empty when it can)."""
    front, rear = anchors.get("front.wheel_centre_x"), anchors.get("rear.wheel_centre_x")
    group, what = p.name.split(".")[0], p.name.split(".")[-1]
    if group in ("driver", "ballast") and what == "cog_x" and front is not None and rear is not None:
        if not min(front, rear) <= si <= max(front, rear):
            return f"x = {si:g} m lies outside the wheelbase [{min(front, rear):g}, {max(front, rear):g}] m"
    if group in ("driver", "ballast", "chassis") and what == "cog_z" and not 0.0 < si < 1.0:
        return f"z = {si:g} m is not above the floor and below 1 m"
    return ""


def _xml_candidates(p, values: list[XmlValue], anchors: dict) -> list[Candidate]:
    """The XML values that can be ``p``, scored, with the context's verdict in ``reason``."""
    groups = {"chassis", "driver", "ballast"}
    group = p.name.split(".")[0]
    scored = []
    for v in values:
        ok, only_unit = _plausible(p, v)
        if not ok or (p.kind == "text" and v.path.endswith(("@name", "@id"))):
            continue  # an element's label is not its value
        path_tokens = _tokens(v.path)
        if group in groups and (path_tokens & groups) - {group}:
            continue  # the driver's CoG is not under the ballast
        if not _tokens(p.name.split(".")[-1]) & path_tokens:
            continue  # not one word of the quantity itself (cog_y: cog, y)
        refused, doubt = _context_problem(p, path_tokens)
        if refused:
            continue
        s = _score(p.name, p.description, v.path, "")
        if v.unit is not None and p.unit != "1":
            s += 0.3  # the XML states a unit of the right dimension
        if s <= 0.35:
            continue
        unit = v.unit or only_unit or None
        if p.kind == "scalar" and unit and v.numbers and not doubt:
            doubt = _plausible_place(p, float(to_si(v.numbers[0], unit)), anchors)
        shown = v.raw if len(v.raw) <= 40 else v.raw[:37] + "..."
        if v.unit:
            note = f"line {v.line}: {shown!r} {v.unit}"
        elif only_unit:
            note = f"line {v.line}: {shown!r}, no unit in the XML; {only_unit!r} is the only unit that puts it in range"
        else:
            note = f"line {v.line}: {shown!r}, no unit in the XML"
        scored.append(Candidate(v.path, unit, s, note, not doubt, doubt))
    scored.sort(key=lambda c: -c.score)
    return scored


def _judge(p, cands: list[Candidate]) -> list[Candidate]:
    """The candidates with the best one's confidence decided: a clear, plausible, unit-known lead."""
    if not cands:
        return cands
    best, rest = cands[0], cands[1:]
    doubts = [best.reason] if best.reason else []
    if rest and best.score - rest[0].score < _MARGIN:
        doubts.append(f"{rest[0].name} scores as high ({rest[0].score:.2f} vs {best.score:.2f})")
    if p.kind != "text" and best.unit is None and p.unit != "1":
        doubts.append("no unit in the XML and more than one unit puts it in range")
    reason = "; ".join(doubts) if doubts else f"clear lead (score {best.score:.2f}), context and value plausible"
    return [Candidate(best.name, best.unit, best.score, best.note, not doubts, reason), *rest]


def suggest_xml_paths(xml_path: str | os.PathLike, *, n: int = 3) -> dict[str, list[Candidate]]:
    """For every carparam vehicle parameter, the XML values that look most like it (best first).

    Ranked by words (names of the parameter and the path), by the path's context (a value under
    ``Driver`` is never an axle's), by physical plausibility (the unit's dimension and the
    parameter's range; a driver's or ballast's CoG inside the wheelbase and above the floor) and
    by uniqueness (an XML value that is the best match of two parameters is confident for
    neither). The first candidate carries ``confident`` and its ``reason``.

    Parameters
    ----------
    xml_path : path
        The user's vehicle parameters XML.
    n : int
        Candidates kept per parameter.

    Returns
    -------
    dict
        Parameter name (``carparam.io.vehicle.PARAMETERS``) -> up to ``n`` :class:`Candidate`
        (``name`` the mapping path, ``unit`` the XML's unit or ``None``); empty when nothing fits.
    """
    from carparam.io.vehicle import PARAMETERS

    values = xml_values(xml_path)
    anchors: dict = {}
    out = {}
    for name in ("front.wheel_centre_x", "rear.wheel_centre_x"):  # the wheelbase, for the CoGs
        best = _judge(PARAMETERS[name], _xml_candidates(PARAMETERS[name], values, {}))
        v = next((x for x in values if best and best[0].confident and x.path == best[0].name), None)
        if v is not None and v.numbers and best[0].unit:
            anchors[name] = float(to_si(v.numbers[0], best[0].unit))
    for p in PARAMETERS.values():
        out[p.name] = _judge(p, _xml_candidates(p, values, anchors))[:n]
    claimed: dict[str, list[str]] = {}
    for name, cands in out.items():
        if cands:
            claimed.setdefault(cands[0].name, []).append(name)
    for path, names in claimed.items():
        if len(names) < 2:
            continue
        for name in names:  # one XML value for two parameters: a guess for both
            c = out[name][0]
            why = f"{path} is also the best match of {', '.join(x for x in names if x != name)}"
            out[name][0] = Candidate(
                c.name,
                c.unit,
                c.score,
                c.note,
                False,
                "; ".join(filter(None, [c.reason if not c.confident else "", why])),
            )
    return out


# ------------------------------------------------------------------------------------------ the FMUs


@dataclass(frozen=True)
class FmuVariable:
    """One variable of an FMU's model description."""

    name: str
    causality: str
    unit: str | None
    description: str
    start: str | None = None  #: the start value the FMU declares, as written


def fmu_variables(fmu_path: str | os.PathLike) -> list[FmuVariable]:
    """The model variables of an FMU (name, causality, unit, description), in file order.

    Raises
    ------
    FmuError
        Not an FMI 2.0 co-simulation FMU.
    """
    from carparam.fmu.description import read_fmu_description

    md = read_fmu_description(fmu_path)
    out = []
    for v in md.modelVariables:
        unit = getattr(v, "unit", None) or (v.declaredType.unit if getattr(v, "declaredType", None) else None)
        start = getattr(v, "start", None)
        out.append(
            FmuVariable(
                v.name, v.causality or "local", unit, v.description or "", None if start is None else str(start)
            )
        )
    return out


def _fmu_unit(unit: str | None, si: str) -> tuple[str, str]:
    """(unit to write in the mapping, note): the FMU's unit when carparam knows it and it fits."""
    if unit is None:
        return "?", "the FMU states no unit"
    if _unit_dimension(unit) is None:
        return "?", f"FMU unit {unit!r} is not one carparam knows (docs/fmu-mapping.md lists them)"
    dims = {str(_unit_dimension(u)) for u in si.split(" or ")}  # carparam's own SI units: all known
    if _unit_dimension(unit) not in dims:
        return "?", f"FMU unit {unit!r} is a {_unit_dimension(unit)}; expected a {' or '.join(sorted(dims))}"
    return unit, ""


def _body_dimensions() -> set[str | None]:
    """Dimensions of a body's mass properties (mass, position, inertia), and "none stated"."""
    return {_unit_dimension("kg"), _unit_dimension("m"), _unit_dimension("kg.m2"), None}


def suggest_fmu_variables(
    signals: tuple[Signal, ...], variables: list[FmuVariable], *, n: int = 3
) -> dict[tuple[str, str], list[Candidate]]:
    """For each signal, the FMU variables that look most like it (best first).

    Parameters
    ----------
    signals : tuple of Signal
        An experiment's signals (:data:`carparam.signals.EXPERIMENT_SIGNALS`).
    variables : list of FmuVariable
        The FMU's variables (:func:`fmu_variables`).
    n : int
        Candidates kept per signal.

    Returns
    -------
    dict
        ``(section, signal name)`` -> up to ``n`` :class:`Candidate` whose unit has the signal's
        dimension (or states none); ``[inputs]`` signals take FMU inputs only, ``[signals]`` any
        variable but parameters.
    """
    out = {}
    for s in signals:
        want = {_unit_dimension(u) for u in s.unit.split(" or ")}
        scored = []
        for v in variables:
            if s.fmu_causality in ("input", "parameter") and v.causality != s.fmu_causality:
                continue  # a time series goes to an FMU input, a start value to a parameter
            if s.fmu_causality != "parameter" and v.causality in ("parameter", "independent"):
                continue
            dim = _unit_dimension(v.unit)
            if v.unit and dim is not None and dim not in want:
                continue
            score = _score(s.name, s.description, v.name, v.description)
            parts = {"driver", "ballast"} & (_tokens(v.name) | _tokens(v.description))
            if parts - (_tokens(s.name) | _tokens(s.description)) and dim in _body_dimensions():
                continue  # the driver's CoG is not the vehicle's (a driver model's steer or speed target is)
            if "sprung" in _tokens(v.name) - _tokens(s.name) - _tokens(s.description):
                score *= 0.5  # the sprung body's CoG is not the car's (in an XML, Sprung/ holds the chassis's)
            if s.fmu_causality == "output" and v.causality == "output":
                score += 0.3  # what the stage reads is best an FMU output
            elif s.fmu_causality == "output" and v.causality == "input":
                score -= 0.5  # what the FMU is given is not what it computed (brake_pressure vs ..._applied)
            if score > 0.35:
                scored.append(
                    Candidate(v.name, v.unit, score, f"{v.causality} [{v.unit or 'no unit'}] {v.description[:50]!r}")
                )
        scored.sort(key=lambda c: -c.score)
        out[(s.section, s.name)] = scored
    # a recorded steer must be the quantity the sweep drives: rack travel (length) or angle
    driven = out.get(("inputs", "steer"))
    if driven and ("signals", "steer") in out and _unit_dimension(driven[0].unit):
        dim = _unit_dimension(driven[0].unit)
        out[("signals", "steer")] = [c for c in out[("signals", "steer")] if _unit_dimension(c.unit) in (dim, None)]
    return _judge_variables({k: v[:n] for k, v in out.items()})


def _judge_variables(out: dict) -> dict:
    """Each signal's best variable marked confident or not: a clear lead, and no other signal's best."""
    best_of: dict[tuple[str, str], list[str]] = {}
    for (section, name), cands in out.items():
        if cands:
            best_of.setdefault((section, cands[0].name), []).append(name)
    judged = {}
    for (section, name), cands in out.items():
        if not cands:
            judged[(section, name)] = cands
            continue
        best, doubts = cands[0], []
        if len(cands) > 1 and best.score - cands[1].score < _MARGIN:
            doubts.append(f"{cands[1].name} scores as high ({cands[1].score:.2f} vs {best.score:.2f})")
        others = [x for x in best_of[(section, best.name)] if x != name]
        if others:
            doubts.append(f"{best.name} is also the best match of {', '.join(others)}")
        reason = "; ".join(doubts) or f"clear lead (score {best.score:.2f})"
        judged[(section, name)] = [
            Candidate(best.name, best.unit, best.score, best.note, not doubts, reason),
            *cands[1:],
        ]
    return judged


_ARRAY = re.compile(r"^(?P<base>.+)\[(?P<i>\d+)\]$")


def _fmu_parameters(variables: list[FmuVariable]) -> list[tuple[str, FmuVariable, int]]:
    """FMU parameters as (mapping key, first variable, array length); arrays ``a[1]..a[n]`` as one."""
    out: list[tuple[str, FmuVariable, int]] = []
    arrays: dict[str, list[tuple[int, FmuVariable]]] = {}
    for v in variables:
        if v.causality != "parameter":
            continue
        m = _ARRAY.match(v.name)
        if m:
            arrays.setdefault(m["base"], []).append((int(m["i"]), v))
            continue
        out.append((v.name, v, 1))
    for base, items in arrays.items():
        idx = sorted(i for i, _ in items)
        out.append((f"{base}[{idx[0]}..{idx[-1]}]", items[0][1], len(idx)))
    return out


def _parameter_sources(
    variables, vehicle_lists: dict[str, int], tyres: dict, available: set[str] | None = None
) -> list[tuple[str, str, str]]:
    """(mapping key, suggested source, note) for the FMU's parameters with a plausible source.

    ``available``: the vehicle parameters the user's XML can give (an element suggested for them, or
    a documented default); a ``vehicle:`` source is suggested for those only (None: any).
    """
    from carparam.io.vehicle import PARAMETERS

    lines = []
    for key, v, length in _fmu_parameters(variables):
        toks = _tokens(v.name) | _tokens(v.description)
        best, best_score, note = None, 0.0, ""
        dim = _unit_dimension(v.unit)
        scored = []
        for p in PARAMETERS.values():
            if p.kind in ("text", "table") or (length > 1) != (p.kind == "list"):
                continue
            if available is not None and p.name not in available:
                continue  # the XML has no element for it and it has no default: no value to take
            if dim is not None and v.unit and dim != _unit_dimension(p.unit):
                continue
            ptoks = _tokens(p.name) | _tokens(p.description)
            if toks & {"vehicle", "total", "whole"} and not ptoks & {"vehicle", "total", "whole"}:
                continue  # the FMU wants the whole car's value (vehicle mass), not a part's (driver mass)
            if "both" in toks and "corner" in ptoks:
                continue  # both wheels together is not one corner's value
            if _tokens(v.name) & _FMU_QUALIFIERS - ptoks:
                continue  # the shift's open time is not the whole shift time
            name_tokens = _tokens(p.name) - {"drivetrain"}  # a group FMU names seldom repeat
            coverage = len(name_tokens & toks) / max(len(name_tokens), 1)
            if not name_tokens & _tokens(v.name):
                continue  # words only in the description ("track, for the ARB MR") do not make the track an MR
            if coverage >= 0.75:  # the FMU's words must cover the parameter's name
                scored.append((_score(p.name, p.description, v.name, v.description), p.name))
        scored.sort(reverse=True)
        if scored and scored[0][0] >= 0.7:
            best, best_score = f"vehicle:{scored[0][1]}", scored[0][0]
        for axle, keys in tyres.items():
            if length > 1 or not ({axle} & toks or {"tyre"} & toks):
                continue
            if (axle == "front" and "rear" in toks) or (axle == "rear" and "front" in toks):
                continue
            for k in keys:
                if k.lower() in toks or set(k.lower().split("_")) <= toks:
                    s = 1.5 + 0.1 * len(k.split("_"))
                    if s > best_score:
                        best, best_score = f"tir.{axle}:{k}", s
        if best is None:
            continue
        if length > 1:
            base = key.split("[")[0]
            first = int(key.split("[")[1].split("..")[0])
            n_list = vehicle_lists.get(best.split(":", 1)[1])
            if n_list is not None and n_list > length:
                continue  # the list would not fit the FMU's array
            if n_list is not None:
                if n_list != length:
                    note = f"; the FMU array has {length} elements, your XML list {n_list}"
                key = f"{base}[{first}..{first + n_list - 1}]"
        lines.append((key, best, f"FMU parameter [{v.unit or 'no unit'}] {v.description[:50]!r}{note}", best_score))
    # one vehicle value for several FMU parameters is a guess for all but the closest one
    keep: dict[str, tuple] = {}
    for key, src, note, score in lines:
        if src not in keep or score > keep[src][3]:
            keep[src] = (key, src, note, score)
    return [(k, s, n) for k, s, n, _ in lines if keep[s][0] == k]


# ------------------------------------------------------------------------------------------ writing


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _key(s: str) -> str:
    return s if re.fullmatch(r"[A-Za-z0-9_-]+", s) else _toml_str(s)


def _vehicle_mapping_text(suggestions: dict[str, list[Candidate]], xml_name: str) -> str:
    from carparam.io.vehicle import PARAMETERS

    out = [
        f"# Where each carparam parameter sits in {xml_name} (written by carparam new-car).",
        '# Every line starting with "# confirm: " is a suggestion: check the path and the unit against your XML,',
        '# then delete that prefix. unit = "?": your XML states no unit there; write the one it uses.',
        "# Parameters, meaning and SI units: docs/vehicle-xml.md. Paths: ElementTree paths, @attr for attributes.",
        "",
        "[parameters]",
    ]
    for name, p in PARAMETERS.items():
        cands = suggestions.get(name, [])
        need = "required" if p.required else "optional" + (f", default {p.default:g}" if p.default is not None else "")
        out.append(f"# {name}: {p.description} ({need})")
        if not cands:
            unit = "" if p.kind == "text" else f', unit = "{p.unit}"'
            out.append(f'# not found in your XML: {_key(name)} = {{ path = "?"{unit} }}')
            continue
        best = cands[0]
        unit = "" if p.kind == "text" else f", unit = {_toml_str(best.unit or '?')}"
        also = "; also: " + ", ".join(c.name for c in cands[1:]) if len(cands) > 1 else ""
        if not best.confident:  # left unset: the user picks among the candidates
            out.append(f"# low confidence ({best.reason}); candidates:")
            out += [f"#   {c.name} ({c.note})" for c in cands]
            out.append(f'# write it yourself: {_key(name)} = {{ path = "?"{unit} }}')
            continue
        out.append(
            f"{CONFIRM}{_key(name)} = {{ path = {_toml_str(best.name)}{unit} }}   # {best.note}; "
            f"confidence high: {best.reason}{also}"
        )
    out += [
        "",
        "[groups]",
        '# whole XML elements read by a module\'s own reader, e.g. aero = "aero" '
        '(the reference car\'s aero map), kinematics = "kinematics"',
        "",
    ]
    return "\n".join(out)


def _exact(x: float) -> str:
    """``x`` as TOML, short where that is exact (``30``) and to the last digit otherwise (``0.01666666666666667``)."""
    short = f"{x:g}"
    return short if float(short) == x else repr(float(x))


def _value_disagrees(var: FmuVariable | None, value_si: float | None) -> str:
    """Why a suggested source's value cannot be the FMU parameter's (``""``: no reason to doubt it).

    An FMU exported for the car carries the car's numbers as its start values: a source whose value
    (SI) is off the FMU's own non-zero start value by more than 10 % (or of the other sign) is
    another quantity that shares its words (the sprung mass is neither the ballast's nor the chassis's).
    """
    if var is None or var.start is None or value_si is None:
        return ""
    try:
        start = float(to_si(float(var.start), var.unit)) if var.unit else float(var.start)
    except (ValueError, UnitError):
        return ""
    if start == 0.0 or abs(value_si / start - 1.0) <= 0.1:
        return ""
    return f"its value {value_si:.6g} (SI) is not the FMU's own start value {start:.6g} (SI) within 10 %"


def _experiment_mapping_text(
    experiment: str,
    fmu_name: str,
    md_variables: list[FmuVariable],
    default_exp: dict,
    vehicle_lists: dict[str, int],
    tyres: dict,
    known_si: dict[str, float] | None = None,
    available: set[str] | None = None,
) -> str:
    signals = EXPERIMENT_SIGNALS[experiment]
    sugg = suggest_fmu_variables(signals, md_variables)
    out = [
        f"# {experiment} experiment: carparam's signals <- the variables of {fmu_name} (written by carparam new-car).",
        '# Every line starting with "# confirm: " is a suggestion: check variable and unit against your FMU, then',
        '# delete that prefix. unit = "?": write the FMU\'s unit. Signals, meaning, SI units: docs/fmu-mapping.md.',
        "",
        "[experiment]",
    ]
    for key, val in default_exp.items():
        out.append(
            f"{CONFIRM}{key} = {_exact(val)}   # the FMU's own default experiment; it changes the results "
            f"({_RUN_SETTING_NOTES.get(key, 'the simulated time')}): check it for this experiment"
        )
    if not default_exp:
        out.append("# the FMU states no default experiment: write stop_time (and step_size) for this experiment")
    for section in ("inputs", "signals"):
        rows = [s for s in signals if s.section == section]
        if not rows:
            continue
        out += ["", f"[{section}]"]
        for s in rows:
            need = "required" if s.required else "optional"
            if s.note:
                need += f" ({'needed for ' if not s.required else ''}{s.note})"
            out.append(f"# {s.name} [{s.unit}], {need}: {s.description}")
            cands = sugg[(section, s.name)]
            if not cands:
                out.append(
                    f'# no FMU variable looks like it: {s.name} = {{ variable = "?", unit = '
                    f'"{s.unit.split(" or ")[0]}" }}'
                )
                continue
            best = cands[0]
            unit, why = _fmu_unit(best.unit, s.unit)
            also = "; also: " + ", ".join(c.name for c in cands[1:]) if len(cands) > 1 else ""
            if not best.confident:  # left unset: the user picks among the candidates
                out.append(f"# low confidence ({best.reason}); candidates: " + ", ".join(c.name for c in cands))
                out.append(f'# write it yourself: {s.name} = {{ variable = "?", unit = {_toml_str(unit)} }}')
                continue
            out.append(
                f"{CONFIRM}{s.name} = {{ variable = {_toml_str(best.name)}, unit = {_toml_str(unit)} }}"
                f"   # {best.note}{'; ' + why if why else ''}; confidence high: {best.reason}{also}"
            )
    params = _stage_and_option_sources(
        experiment, md_variables, _parameter_sources(md_variables, vehicle_lists, tyres, available)
    )
    suggested = {k.split("[")[0] for k, _, _ in params}
    rest = [k for k, _, _ in _fmu_parameters(md_variables) if k.split("[")[0] not in suggested]
    out += [
        "",
        "# FMU start values set from your XML (SI), .tir files, stage results or options, converted to the",
        "# FMU's unit (`unit`).",
        "# Leave this section empty when your FMU reads its parameters itself (docs/fmu-mapping.md).",
        "[parameters]",
    ]
    starts = {k: v for k, v, length in _fmu_parameters(md_variables) if length == 1}
    for key, src, note in params:
        doubt = _value_disagrees(starts.get(key), (known_si or {}).get(src))
        if doubt:
            out.append(
                f"# low confidence ({doubt}); candidate: {_key(key)} = {{ source = {_toml_str(src)} }}   # {note}"
            )
            continue
        out.append(f"{CONFIRM}{_key(key)} = {{ source = {_toml_str(src)} }}   # {note}")
    if rest:
        out.append("# FMU parameters without a suggestion (their built-in start values stay): " + ", ".join(rest))
    out.append("")
    return "\n".join(out)


def _fits(column_unit, kind: str, unit: str) -> bool:
    try:
        column_unit(kind, unit)
    except UnitError:
        return False
    return True


def _csv_mapping_text(experiment: str, csv_path) -> str:
    """``[columns]`` skeleton of a sweep CSV: each semantic column with the closest header."""
    import csv

    from carparam.signals import SUSPENSION
    from carparam.suspension.tables import SEMANTIC_COLUMNS, column_unit

    with open(csv_path, newline="", encoding="utf-8") as f:
        header = next(csv.reader(f), [])
    columns = []
    for raw in header:
        name, unit = raw.strip(), None
        if name.endswith("]") and "[" in name:
            name, unit = name[: name.rindex("[")].strip(), name[name.rindex("[") + 1 : -1].strip()
        columns.append(FmuVariable(name, "output", unit, ""))
    front = experiment.endswith("front")
    out = [
        f"# {experiment}, CSV route: carparam's columns <- the columns of {Path(csv_path).name} (written by "
        "carparam new-car).",
        '# Every line starting with "# confirm: " is a suggestion: check column and unit, then delete that',
        "# prefix.",
        '# unit = "?": the header states none; write the one of your file. Schema: docs/suspension-csv.md.',
        "",
        "[columns]",
    ]
    for sig in SUSPENSION:
        kind = SEMANTIC_COLUMNS[sig.name][0]
        accepted = [u for _si, common in UNITS.values() for u in common if _fits(column_unit, kind, u)]
        need = (
            "required"
            if sig.name in ("z_left", "z_right") or (front and sig.name == "steer")
            else "optional (absent: that fit is skipped)"
            if sig.name.startswith("mr_")
            else "optional"
        )
        out.append(f"# {sig.name} [{sig.unit}], {need}: {sig.description}; units: {', '.join(accepted)}")
        scored = sorted(
            (
                (_score(sig.name, sig.description, c.name, ""), c)
                for c in columns
                if c.unit is None or _fits(column_unit, kind, c.unit)
            ),
            key=lambda t: -t[0],
        )
        scored = [t for t in scored if t[0] > 0.35][:3]
        if not scored:
            out.append(f'# no column looks like it: {sig.name} = {{ column = "?", unit = "{accepted[0]}" }}')
            continue
        best = scored[0][1]
        also = "; also: " + ", ".join(c.name for _, c in scored[1:]) if len(scored) > 1 else ""
        out.append(
            f"{CONFIRM}{sig.name} = {{ column = {_toml_str(best.name)}, unit = {_toml_str(best.unit or '?')} }}"
            f"   # header {best.name!r}" + (f" [{best.unit}]" if best.unit else " (no unit)") + also
        )
    out.append("")
    return "\n".join(out)


@dataclass(frozen=True)
class ScaffoldResult:
    """What :func:`scaffold_car` wrote: the folder, the files and the number of suggestions to check."""

    folder: Path
    files: list[Path] = field(default_factory=list)
    to_confirm: int = 0
    notes: list[str] = field(default_factory=list)


_EXPERIMENT_OPTIONS = {
    "static": ["[options.static]", "settle_tolerance_m_per_s = 1e-3   # largest DOF speed accepted as settled"],
    "aero_map": [
        "[options.aero_training_data]",
        "# training box [min, max] per input (docs/aero.md), e.g. front_ride_height_mm = [12.0, 48.0]; the points:",
        "# every map node inside the box (map_nodes = true) plus n_interior_points Sobol points (interior_sampling)",
    ],
}


def _fmu_start_si(variables: list[FmuVariable], signal: Signal) -> tuple[float, str] | None:
    """(SI value, note) of the start value of the FMU parameter suggested for ``signal``, if any."""
    cands = suggest_fmu_variables((signal,), variables, n=1)[(signal.section, signal.name)]
    var = next((v for v in variables if cands and v.name == cands[0].name), None)
    if var is None or var.start is None:
        return None
    try:
        value = to_si(float(var.start), var.unit or signal.unit, expect=signal.unit)
    except (ValueError, UnitError):
        return None
    return float(value), f"the FMU's own start value of {var.name} ({var.start} {var.unit or signal.unit})"


#: what each [experiment] setting changes, for the note the scaffold writes beside the FMU's default
_RUN_SETTING_NOTES = {
    "stop_time": "a run that ends early misses top speed or does not settle",
    "step_size": "the time resolution of the recorded signals",
    "start_time": "the simulated time",
}
#: the stages whose published results an experiment's FMU parameters may take (the workbook's numbers)
_STAGE_RESULTS = {"acceleration": ("static", "engine")}
_WHOLE = {"vehicle", "total", "whole"}


def _stage_and_option_sources(experiment: str, variables, sources: list) -> list:
    """``sources`` with the FMU parameters that a stage result or a stage option should set instead.

    A stage result (:data:`carparam.model.keys.MODEL_KEYS` of the stages in :data:`_STAGE_RESULTS`)
    makes the FMU run with the numbers the workbook publishes (``static:total_mass``); an option of
    the experiment's stage that the mapping passes on (``option:start_speed_m_s``) is a run setting.
    Each note gives the FMU's own start value.
    """
    from carparam.model.keys import MODEL_KEYS

    keys = [k for k in MODEL_KEYS if k.stage in _STAGE_RESULTS.get(experiment, ()) and not k.only_for]
    options = _option_fields(experiment)
    out = {key: (key, src, note) for key, src, note in sources}
    for key, v, length in _fmu_parameters(variables):
        toks = _tokens(v.name) | _tokens(v.description)
        dim = _unit_dimension(v.unit)
        default = f"; the FMU's own start value {v.start} {v.unit or ''}".rstrip() if v.start is not None else ""
        for k in keys:
            words = _tokens(k.key) - _WHOLE if toks & _WHOLE else _tokens(k.key)
            if (length > 1) != (k.kind == "curve") or (dim and v.unit and dim != _unit_dimension(k.units[0])):
                continue
            if words <= toks and not _tokens(v.name) & _FMU_QUALIFIERS - _tokens(k.key):
                note = f"a stage result: the FMU runs with the workbook's {k.key}{default}"
                base = key.split("[")[0]
                for other in [o for o in out if o.split("[")[0] == base]:
                    del out[other]  # the stage's list replaces the XML's
                whole = f"{base}[{key.split('[')[1].split('..')[0]}..]" if length > 1 else key  # as long as the list
                out[whole] = (whole, f"{k.stage}:{k.key}", note)
                break
        for name, _text in options:
            words = _tokens(name) - {"m", "s", "mass"}  # unit suffixes (_m_s) are no words
            if words and words <= _tokens(v.name):
                out[key] = (key, f"option:{name}", f"a run setting ([options.{experiment}] {name}){default}")
    return list(out.values())


def _option_fields(experiment: str) -> list[tuple[str, str]]:
    """(name, description) of the run options an experiment's mapping may pass to its FMU."""
    if experiment != "acceleration":
        return []
    from carparam.stages.acceleration import AccelerationOptions

    fields = AccelerationOptions.model_fields
    return [(k, fields[k].description or "") for k in _run_keys() if k in fields]


def _run_keys() -> tuple[str, ...]:
    """AccelerationOptions' run keys (the options a mapping may pass to the FMU)."""
    from carparam.stages.acceleration import AccelerationOptions

    keys = AccelerationOptions.__private_attributes__["_RUN_KEYS"].default  # a pydantic private attribute
    return tuple(str(k) for k in keys) if isinstance(keys, tuple) else ()


def _acceleration_options(variables: list[FmuVariable]) -> list[str]:
    """``[options.acceleration]``: every run setting that changes results, with the FMU's own value."""
    from carparam.stages.acceleration import AccelerationOptions

    fields = AccelerationOptions.model_fields
    by_option = {
        src.split(":", 1)[1]: key
        for key, src, _ in _stage_and_option_sources("acceleration", variables, [])
        if src.startswith("option:")
    }
    starts = {v.name: v for v in variables}
    out = [
        "[options.acceleration]",
        "# the run settings (they change the results); filter options (carparam.stages.acceleration):",
        "# clutch_threshold, margin_before_s, margin_after_s, start_transient_s, speed_step_rad_s, n_points",
    ]
    for name in _run_keys():
        info = fields[name]
        var = starts.get(by_option.get(name, ""))
        own = (
            f"; the FMU's own start value of {var.name}: {var.start} {var.unit or ''}".rstrip()
            if var and var.start
            else ""
        )
        text = info.description or "a setting of the launch-end detection (docs/acceleration.md)"
        value = var.start if var is not None and var.start and name == "start_speed_m_s" else info.default
        if name == "standing_start" and var is not None:
            # the FMU starts from standstill when told: the launch it measures is where the simplified
            # model's standing start begins, and what the consistency check's 0-100 km/h compares
            value, own = True, f"{own}; true: your FMU has the standing-start switch ({var.name})"
        if value is None:  # no default and no FMU value: the user writes it (where it applies)
            out.append(f"# {name} = ?   # {text}")
            continue
        shown = str(value).lower() if isinstance(value, bool) else value
        out.append(f"{CONFIRM}{name} = {shown}   # {text}{own}")
    return out


def _manoeuvre_options(variables: list[FmuVariable]) -> list[str]:
    """``[options.reference_manoeuvres]``: every field of ManoeuvreOptions, required ones to confirm."""
    from carparam.signals import VEHICLE_DYNAMICS
    from carparam.stages.reference_manoeuvres import ManoeuvreOptions

    rack = next(s for s in VEHICLE_DYNAMICS if s.name == "rack_ratio")
    known = {"rack_ratio_m_per_rad": _fmu_start_si(variables, rack)}
    out = [
        "[options.reference_manoeuvres]",
        "# the test procedure of the reference manoeuvres (docs/vehicle-model.md; fields of",
        "# carparam.stages.reference_manoeuvres.ManoeuvreOptions). Required fields: write a value for each '?' and delete",
        "# the leading '# '; the others keep the default shown.",
    ]
    for name, field_info in ManoeuvreOptions.model_fields.items():
        if name.startswith("kinematics_"):
            continue  # read when the reference car's FMU is built, not by the manoeuvres
        text = field_info.description or ""
        if field_info.is_required():
            guess = known.get(name)
            if guess is None:  # commented out, not to confirm: accepting every suggestion keeps car.toml valid TOML
                out.append(f"# {name} = ?   # {text} (required: write the value)")
                continue
            out.append(f"{CONFIRM}{name} = {guess[0]:.6g}   # {text}; {guess[1]}")
        else:
            default = field_info.default
            shown = "[" + ", ".join(f"{x:g}" for x in default) + "]" if isinstance(default, tuple) else f"{default!r}"
            out.append(f"# {name} = {shown}   # {text}")
    return out


def _known_values_si(suggestions: dict[str, list[Candidate]], values: list[XmlValue], tyres: dict) -> dict[str, float]:
    """Source (``vehicle:chassis.mass``, ``tir.front:FNOMIN``) -> its scalar SI value, where one is known.

    Vehicle parameters: the value of the confident XML suggestion, in its unit; ``.tir`` keys: the file's.
    """
    from carparam.io.vehicle import PARAMETERS
    from carparam.tyre import read_tir

    out: dict[str, float] = {}
    by_path = {v.path: v for v in values}
    for name, cands in suggestions.items():
        p = PARAMETERS.get(name)
        v = by_path.get(cands[0].name) if cands and cands[0].confident else None
        if p is None or v is None or not v.numbers or len(v.numbers) != 1 or p.kind in ("text", "table", "list"):
            continue
        try:
            out[f"vehicle:{name}"] = float(to_si(v.numbers[0], cands[0].unit or v.unit or p.unit, expect=p.unit))
        except (ValueError, UnitError):
            continue
    for axle, path in tyres.items():
        for key, value in read_tir(path).params.items():
            if isinstance(value, (int, float)):
                out[f"tir.{axle}:{key}"] = float(value)
    return out


def _check_scaffold_inputs(folder: Path, xml: Path, fmus: dict, tyres: dict, csvs: dict, force: bool) -> None:
    """Every given file there, every experiment and axle name known, one route per suspension axle."""
    if folder.exists() and not force:
        raise InputFileError("car folder exists already; expected a new folder (or --force to write into it)", folder)
    for what, p in [
        ("vehicle XML", xml),
        *[(f"FMU {k}", v) for k, v in fmus.items()],
        *[(f"tyre {k}", v) for k, v in tyres.items()],
        *[(f"CSV {k}", v) for k, v in csvs.items()],
    ]:
        if not Path(p).is_file():
            raise InputFileError(f"{what}: file not found", p)
    bad = sorted(set(fmus) - set(EXPERIMENT_SIGNALS))
    if bad:
        raise InputFileError(f"unknown experiment(s) {bad}; expected some of {list(EXPERIMENT_SIGNALS)}")
    bad = sorted(set(csvs) - {"suspension_front", "suspension_rear"})
    if bad:
        raise InputFileError(f"unknown CSV experiment(s) {bad}; expected suspension_front, suspension_rear")
    both = sorted(set(csvs) & set(fmus))
    if both:
        raise InputFileError(f"{both}: given both as FMU and as CSV; expected one route per axle")
    bad = sorted(set(tyres) - {"front", "rear"})
    if bad:
        raise InputFileError(f"unknown tyre axle(s) {bad}; expected front and rear")


def _copy_tyres(folder: Path, tyres: dict, suggestions: dict, values: list, files: list, notes: list) -> None:
    """Each .tir to where the XML's tyre entry names it (relative, inside the folder), else to ``tyres/``."""
    for axle, p in tyres.items():
        cand = suggestions.get(f"{axle}.tyre_file") or []
        rel = next((v.raw for v in values if v.path == cand[0].name), None) if cand else None
        if rel and not Path(rel).is_absolute() and ".." not in Path(rel).parts:
            dest = folder / rel
        else:
            dest = folder / "tyres" / Path(p).name
            notes.append(
                f"{axle} tyre copied to {dest.relative_to(folder)}; the XML's {axle}.tyre_file must name "
                "it (relative to the XML)"
            )
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(p, dest)
        files.append(dest)


def _vehicle_list_lengths(suggestions: dict, values: list) -> dict[str, int]:
    """Vehicle parameter -> how many numbers its best suggested XML entry holds (lists only)."""
    lengths = {}
    for name, cands in suggestions.items():
        if cands:
            v = next((x for x in values if x.path == cands[0].name), None)
            if v is not None and v.numbers:
                lengths[name] = len(v.numbers)
    return lengths


def _scaffold_fmu(folder: Path, name: str, p, variables: list, context: tuple, files: list) -> list[str]:
    """Copy FMU ``name`` with its mapping skeleton; the car.toml lines of its experiment."""
    from carparam.fmu.description import read_fmu_description

    vehicle_lists, tir_keys, known_si, available = context
    dest = folder / "fmus" / f"{name}.fmu"
    dest.parent.mkdir(exist_ok=True)
    shutil.copyfile(p, dest)
    files.append(dest)
    de = read_fmu_description(p).defaultExperiment
    default_exp = {
        k: float(getattr(de, a))
        for k, a in (("start_time", "startTime"), ("stop_time", "stopTime"), ("step_size", "stepSize"))
        if de is not None and getattr(de, a, None) not in (None, "")
    }
    mpath = folder / "mappings" / f"{name}.toml"
    atomic_write_text(
        mpath,
        _experiment_mapping_text(
            name, Path(p).name, variables, default_exp, vehicle_lists, tir_keys, known_si, available
        ),
    )
    files.append(mpath)
    toml = ["", f"[experiments.{name}]", f'fmu = "fmus/{name}.fmu"', f'mapping = "mappings/{name}.toml"']
    if name in _EXPERIMENT_OPTIONS:
        toml += [""] + _EXPERIMENT_OPTIONS[name]
    if name == "vehicle_dynamics":
        toml += [""] + _manoeuvre_options(variables)
    if name == "acceleration":
        toml += [""] + _acceleration_options(variables)
    return toml


def _scaffold_csv(folder: Path, name: str, p, files: list) -> list[str]:
    """Copy sweep CSV ``name`` with its ``[columns]`` mapping skeleton; the car.toml lines of its experiment."""
    dest = folder / "sweeps" / f"{name.split('_')[1]}.csv"
    dest.parent.mkdir(exist_ok=True)
    shutil.copyfile(p, dest)
    mpath = folder / "mappings" / f"{name}.toml"
    atomic_write_text(mpath, _csv_mapping_text(name, p))
    files += [dest, mpath]
    return ["", f"[experiments.{name}]", f'csv = "sweeps/{dest.name}"', f'mapping = "mappings/{name}.toml"']


def _car_toml_head(car_id: str, xml_name: str) -> list[str]:
    return [
        f"# The car {car_id!r}: which files make it, and the run options of each stage (written by carparam",
        '# new-car; paths relative to this folder). Lines starting with "# confirm: " are values to check and',
        '# uncomment. Schema: README ("Point it at your own car") and docs/.',
        "",
        "[car]",
        f"id = {_toml_str(car_id)}",
        f"name = {_toml_str(car_id)}",
        f"vehicle_xml = {_toml_str(xml_name)}",
        'vehicle_mapping = "mappings/vehicle.toml"',
    ]


def _car_toml_options(fmus: dict) -> list[str]:
    """The options tables a user must confirm: braking's driver inputs, the tyre fit, the sweep ranges."""
    toml = [
        "",
        "[options.braking]",
        "# driver inputs, not in the vehicle XML (required by the braking stage):",
        f"{CONFIRM}max_pressure_bar = 120.0    # brake line pressure at full pedal [bar]",
        f"{CONFIRM}brake_bias_front = 0.60     # front share of the brake pressure [-]",
        "",
        "[options.tyre]",
        "# fields of carparam.tyre.fit.TyreFitOptions (SI), e.g. kappa_range = [-0.3, 0.3]",
    ]
    if {"suspension_front", "suspension_rear"} & set(fmus):
        toml += [
            "",
            "[options.suspension]",
            "# sweep ranges per axle (docs/suspension.md):",
            f"{CONFIRM}front = {{ wheel_travel_min_mm = -30.0, wheel_travel_max_mm = 30.0, rack_travel_min_mm = "
            "-44.0, rack_travel_max_mm = 44.0, steer_steps = 5, opposite_steps = 5, ramp_points = 61 }",
            f"{CONFIRM}rear = {{ wheel_travel_min_mm = -30.0, wheel_travel_max_mm = 30.0, opposite_steps = 5, "
            "ramp_points = 61 }",
        ]
    return toml


def _unset_notes(folder: Path, xml_name: str, suggestions: dict, fmus: dict) -> list[str]:
    """What the scaffold could not fill: required vehicle parameters and FMU signals without a match."""
    from carparam.io.vehicle import PARAMETERS

    notes = []
    doubtful = [n for n, c in suggestions.items() if c and not c[0].confident and PARAMETERS[n].required]
    if doubtful:
        notes.append(
            "required vehicle parameters left unset, their suggestions not confident (candidates and why "
            f"in mappings/vehicle.toml): {', '.join(doubtful)}"
        )
    lost = [n for n, c in suggestions.items() if not c and PARAMETERS[n].required]
    if lost:
        notes.append(
            f"required vehicle parameters not found in {xml_name} (write their paths in "
            f"mappings/vehicle.toml): {', '.join(lost)}"
        )
    for name in fmus:
        text = (folder / "mappings" / f"{name}.toml").read_text()
        lost = list(
            dict.fromkeys(  # a signal and an input of one name (brake_pressure) are listed once
                s.name
                for s in EXPERIMENT_SIGNALS[name]
                if s.required and f"# no FMU variable looks like it: {s.name} = " in text
            )
        )
        if lost:
            notes.append(
                f"required {name} signals with no FMU variable like them (mappings/{name}.toml): {', '.join(lost)}"
            )
    return notes


def scaffold_car(
    folder: str | os.PathLike,
    *,
    xml: str | os.PathLike,
    fmus: dict | None = None,
    tyres: dict | None = None,
    csvs: dict | None = None,
    car_id: str | None = None,
    force: bool = False,
) -> ScaffoldResult:
    """Create a car folder from a user's files: copies of them, car.toml and mapping skeletons.

    Parameters
    ----------
    folder : path
        The car folder to create.
    xml : path
        The vehicle parameters XML (any layout).
    fmus : dict, optional
        Experiment name (``static``, ``acceleration``, ``suspension_front``, ``suspension_rear``,
        ``aero_map``) -> FMU path.
    csvs : dict, optional
        ``suspension_front`` / ``suspension_rear`` -> sweep-result CSV (the CSV route,
        ``docs/suspension-csv.md``): copied to ``sweeps/`` with a ``[columns]`` mapping skeleton.
    tyres : dict, optional
        ``front`` / ``rear`` -> .tir path. Each is copied to the place the XML's tyre entry names
        (relative to the XML) when it names one, else to ``tyres/``.
    car_id : str, optional
        ``[car] id`` (default: the folder's name).
    force : bool
        Write into an existing folder (its files of the same names are replaced).

    Returns
    -------
    ScaffoldResult

    Raises
    ------
    InputFileError
        The folder exists (and not ``force``), an input file is missing, an experiment name or
        tyre axle is unknown, or the XML is malformed.
    FmuError
        A file given as an FMU is not an FMI 2.0 co-simulation FMU.
    """
    from carparam.tyre import read_tir

    folder, xml = Path(folder), Path(xml)
    fmus, tyres, csvs = dict(fmus or {}), dict(tyres or {}), dict(csvs or {})
    _check_scaffold_inputs(folder, xml, fmus, tyres, csvs, force)
    values = xml_values(xml)  # malformed XML stops here, before anything is written
    suggestions = suggest_xml_paths(xml)
    variables = {name: fmu_variables(p) for name, p in fmus.items()}
    tir_keys = {axle: sorted(read_tir(p).params) for axle, p in tyres.items()}
    files: list[Path] = []
    notes: list[str] = []
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "mappings").mkdir(exist_ok=True)
    xml_dest = folder / xml.name
    shutil.copyfile(xml, xml_dest)
    files.append(xml_dest)
    _copy_tyres(folder, tyres, suggestions, values, files, notes)
    context = _mapping_context(suggestions, values, tyres, tir_keys)
    toml = _car_toml_head(car_id or folder.resolve().name, xml.name)
    for name, p in fmus.items():
        toml += _scaffold_fmu(folder, name, p, variables[name], context, files)
    for name, p in csvs.items():
        toml += _scaffold_csv(folder, name, p, files)
    if "static" not in fmus:
        toml += ["", '# [experiments.static] is required: fmu = "fmus/static.fmu", mapping = "mappings/static.toml"']
        notes.append("no static FMU given: the flow needs [experiments.static]")
    toml += _car_toml_options(fmus) + [""]
    car_toml = folder / "car.toml"
    atomic_write_text(car_toml, "\n".join(toml))
    vmap = folder / "mappings" / "vehicle.toml"
    atomic_write_text(vmap, _vehicle_mapping_text(suggestions, xml.name))
    files += [car_toml, vmap]
    to_confirm = sum(len(unconfirmed_lines(f)) for f in {car_toml, *(folder / "mappings").glob("*.toml")})
    notes += _unset_notes(folder, xml.name, suggestions, fmus)
    return ScaffoldResult(folder, files, to_confirm, notes)


def _mapping_context(suggestions: dict, values: list, tyres: dict, tir_keys: dict) -> tuple:
    """What the FMU mapping skeletons are suggested from: ``(XML list lengths, .tir keys, known SI values,
    the vehicle parameters the car can give)`` (suggested in the XML, or with a documented default)."""
    from carparam.io.vehicle import PARAMETERS

    available = {n for n, cands in suggestions.items() if cands}
    available |= {n for n, par in PARAMETERS.items() if par.default is not None}
    return (
        _vehicle_list_lengths(suggestions, values),
        tir_keys,
        _known_values_si(suggestions, values, tyres),
        available,
    )


def unconfirmed_lines(path: str | os.PathLike) -> list[tuple[int, str]]:
    """The suggestions of a scaffolded file still waiting for the user: ``(line number, text)``."""
    out = []
    for i, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if line.startswith(CONFIRM):
            out.append((i, line[len(CONFIRM) :]))
    return out
