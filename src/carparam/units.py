"""Unit conversion at the edges: XML, .tir, CSV, mapping and FMU values to SI and back.

Every unit carparam converts goes through one registry, pint's (``pint`` with its English
definitions), with the angle made a dimension of its own (``radian = [angle]``) so that a value in
``deg`` is never taken for a ratio and ``rpm`` is an angular speed, not a frequency. Any unit pint
knows is accepted, and products, quotients and powers of them: ``lb``, ``lbf``, ``kgf``, ``in``,
``ft``, ``psi``, ``bar``, ``mph``, ``km/h``, ``rpm``, ``deg``, ``lbf.ft``, ``lbf/in``,
``kgf/mm``, ``kg.mm2``, ``N.m/rad``, ``%`` ...

Written forms: ``.``, ``·`` and ``*`` multiply (``N.m``), ``/`` divides, a digit or ``^n`` after a
unit is its power (``kg.m2``, ``m/s^2``); ``1``, ``-`` and the empty string mean dimensionless;
``Nm`` means ``N.m``. Only linear units are converted (value_SI = value * factor): an offset unit
(``degC``) is refused. Each unit has a dimension, so a value given in ``mm`` where a mass is
expected is reported instead of silently scaled. :data:`UNITS` lists the common units by
dimension (the documentation's table and the scaffold's guesses); its factors come from pint.
"""

from __future__ import annotations

import functools
import re
import threading
from pathlib import Path

__all__ = ["UNITS", "UnitError", "article", "dimension", "factor", "from_si", "si_unit", "to_si", "unit_factor_ci"]


class UnitError(ValueError):
    """Unknown unit or a unit of the wrong dimension."""


#: dimension label -> (SI unit as carparam writes it, common units of that dimension)
UNITS: dict[str, tuple[str, tuple[str, ...]]] = {
    "dimensionless": ("1", ("1", "-", "%")),
    "length": ("m", ("m", "mm", "cm", "km", "in", "ft")),
    "mass": ("kg", ("kg", "g", "lb")),
    "time": ("s", ("s", "ms", "min", "h")),
    "angle": ("rad", ("rad", "deg")),
    "force": ("N", ("N", "kN", "lbf", "kgf")),
    "torque or energy": ("N.m", ("N.m", "Nm", "kN.m", "lbf.ft", "lbf.in", "kgf.m", "J", "kJ", "MJ")),
    "stiffness": ("N/m", ("N/m", "N/mm", "kN/m", "lbf/in", "kgf/mm")),
    "damping": ("N.s/m", ("N.s/m", "N.s/mm", "lbf.s/in")),
    "torsional stiffness": ("N.m/rad", ("N.m/rad", "N.m/deg", "kN.m/rad", "lbf.ft/deg")),
    "inertia": ("kg.m2", ("kg.m2", "kg.mm2", "kg.cm2", "lb.in2", "lb.ft2")),
    "angular speed": ("rad/s", ("rad/s", "rpm", "deg/s")),
    "angular acceleration": ("rad/s2", ("rad/s2", "deg/s2")),
    "speed": ("m/s", ("m/s", "km/h", "mph")),
    "acceleration": ("m/s2", ("m/s2", "g_0")),
    "pressure": ("Pa", ("Pa", "kPa", "MPa", "bar", "mbar", "psi")),
    "area": ("m2", ("m2", "mm2", "cm2", "in2", "ft2")),
    "volume": ("m3", ("m3", "cm3", "l")),
    "power": ("W", ("W", "kW", "hp")),
    "density": ("kg/m3", ("kg/m3",)),
    "length per angle": ("m/rad", ("m/rad", "mm/rad", "m/deg", "mm/deg")),
    "angle per length": ("rad/m", ("rad/m", "deg/mm")),
    "frequency": ("1/s", ("1/s", "Hz")),
}

#: written forms pint would read otherwise (``Nm`` is not nano-something)
_ALIASES = {"Nm": "N*m", "kNm": "kN*m", "-": "dimensionless", "1": "dimensionless", "": "dimensionless"}
_DOT = re.compile(r"(?<=[A-Za-z0-9%)])\s*[.·*]\s*(?=[A-Za-z(%])")
_POWER = re.compile(r"(?<=[A-Za-z)])\^?(-?\d+)")

_LOCK = threading.Lock()
_REGISTRY: list = []


def _registry():
    """pint's registry with its English definitions and ``radian = [angle]`` (built once)."""
    with _LOCK:
        if not _REGISTRY:
            import pint

            folder = Path(pint.__file__).parent
            text = (folder / "default_en.txt").read_text(encoding="utf-8")
            constants = (folder / "constants_en.txt").read_text(encoding="utf-8")
            text = text.replace("radian = [] = rad", "radian = [angle] = rad")
            text = text.replace("@import constants_en.txt", constants)
            reg = pint.UnitRegistry(None, system="mks", cache_folder=None, autoconvert_offset_to_baseunit=False)
            reg.load_definitions(text.splitlines())
            _REGISTRY.append(reg)
        return _REGISTRY[0]


def _pint_form(unit: str) -> str:
    key = (unit or "").strip()
    if key in _ALIASES:
        return _ALIASES[key]
    key = key.replace("%", "percent")
    key = _DOT.sub("*", key)
    return _POWER.sub(r"**\1", key)


@functools.lru_cache(maxsize=1024)
def _lookup(unit: str) -> tuple[float, str, str]:
    """(factor to SI, dimension label, SI unit) of one written unit."""
    reg = _registry()
    try:
        quantity = reg.Quantity(1.0, _pint_form(unit))
    except Exception as exc:  # pint raises its own errors and SyntaxError/TokenError on bad text
        raise UnitError(
            f"unknown unit {unit!r} ({type(exc).__name__}: {exc}); expected a unit such as "
            "m, mm, in, kg, lb, N, lbf, N/mm, lbf/in, kg.m2, rpm, deg, bar, psi, km/h, % "
            "(docs/fmu-mapping.md lists the common ones)"
        ) from None
    if not quantity._is_multiplicative:
        raise UnitError(f"unit {unit!r} has an offset (e.g. degC); expected a linear unit")
    base = quantity.to_base_units()
    label, si = _label(quantity.dimensionality)
    return float(base.magnitude), label, si


@functools.lru_cache(maxsize=1)
def _labels() -> dict:
    reg = _registry()
    out = {}
    for label, (si, _common) in UNITS.items():
        out[reg.Quantity(1.0, _pint_form(si)).dimensionality] = (label, si)
    return out


def _label(dims) -> tuple[str, str]:
    known = _labels().get(dims)
    if known is not None:
        return known
    text = str(dims).replace(" ** ", "^").replace(" * ", ".").replace(" / ", "/")
    si = text.replace("[length]", "m").replace("[mass]", "kg").replace("[time]", "s").replace("[angle]", "rad")
    si = si.replace("[current]", "A").replace("[temperature]", "K").replace("^", "")
    return text, si


def article(label: str) -> str:
    """``label`` with its indefinite article (``'an angle'``, ``'a length'``)."""
    return ("an " if label[:1] in "aeiou" else "a ") + label


def factor(unit: str) -> float:
    """The factor from ``unit`` to SI (``0.0254`` for ``'in'``)."""
    return _lookup(unit)[0]


def dimension(unit: str) -> str:
    """The dimension label of a unit (``'length'`` for ``'mm'``, ``'stiffness'`` for ``'lbf/in'``)."""
    return _lookup(unit)[1]


def si_unit(unit: str) -> str:
    """The SI unit of the same dimension (``'m'`` for ``'mm'``)."""
    return _lookup(unit)[2]


def to_si(value, unit: str, *, expect: str | None = None):
    """Convert ``value`` given in ``unit`` to SI.

    Parameters
    ----------
    value : float or array
        Value(s) in ``unit``.
    unit : str
        Unit of ``value``.
    expect : str, optional
        An SI unit (or any unit) whose dimension ``unit`` must have; a mismatch raises UnitError.
    """
    scale, dim, _ = _lookup(unit)
    if expect is not None:
        edim = _lookup(expect)[1]
        if edim != dim:
            raise UnitError(f"unit {unit!r} is {article(dim)}; expected {article(edim)} (e.g. {expect!r})")
    return value * scale


def from_si(value, unit: str):
    """Convert an SI value to ``unit``."""
    return value / _lookup(unit)[0]


def unit_factor_ci(unit: str, expect: str) -> float:
    """Factor to SI of ``unit`` of ``expect``'s dimension, its case as written or, failing that, any case.

    For files that write unit names in any case (a .tir's ``'newton'``, ``'N'``, ``'kn'``): the
    unit as written is tried first; otherwise every reading of it regardless of case that has the
    expected dimension, which must all give one factor (``'kn'`` as a force is the kilonewton, not
    the knot).
    """
    try:
        return to_si(1.0, unit, expect=expect)
    except UnitError as exact:
        reg = _registry()
        want = dimension(expect)
        factors = set()
        readings = [unit.strip().lower()] + [
            f"{prefix}{name}{suffix}"
            for prefix, name, suffix in reg.parse_unit_name(unit.strip(), case_sensitive=False)
        ]
        for written in readings:
            try:
                if dimension(written) == want:
                    factors.add(factor(written))
            except UnitError:
                continue
        if len(factors) == 1:
            return factors.pop()
        raise exact from None
