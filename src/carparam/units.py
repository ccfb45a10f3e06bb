"""Unit conversion at the edges: XML, .tir, CSV and FMU values to SI and back.

Only linear units are supported (value_SI = value * factor). Each unit has a dimension, so a value
given in ``mm`` where a mass is expected is reported instead of silently scaled.
"""

from __future__ import annotations

import math

__all__ = ["UNITS", "to_si", "from_si", "si_unit", "dimension", "UnitError"]


class UnitError(ValueError):
    """Unknown unit or a unit of the wrong dimension."""


# unit -> (factor to SI, dimension label, SI unit)
UNITS: dict[str, tuple[float, str, str]] = {
    "1": (1.0, "dimensionless", "1"),
    "-": (1.0, "dimensionless", "1"),
    "": (1.0, "dimensionless", "1"),
    "%": (0.01, "dimensionless", "1"),
    "m": (1.0, "length", "m"),
    "mm": (1e-3, "length", "m"),
    "cm": (1e-2, "length", "m"),
    "km": (1e3, "length", "m"),
    "in": (0.0254, "length", "m"),
    "kg": (1.0, "mass", "kg"),
    "g": (1e-3, "mass", "kg"),
    "s": (1.0, "time", "s"),
    "ms": (1e-3, "time", "s"),
    "rad": (1.0, "angle", "rad"),
    "deg": (math.pi / 180.0, "angle", "rad"),
    "N": (1.0, "force", "N"),
    "kN": (1e3, "force", "N"),
    "N.m": (1.0, "torque", "N.m"),
    "Nm": (1.0, "torque", "N.m"),
    "kN.m": (1e3, "torque", "N.m"),
    "N/m": (1.0, "stiffness", "N/m"),
    "N/mm": (1e3, "stiffness", "N/m"),
    "kN/m": (1e3, "stiffness", "N/m"),
    "N.s/m": (1.0, "damping", "N.s/m"),
    "N.s/mm": (1e3, "damping", "N.s/m"),
    "N.m/rad": (1.0, "torsional stiffness", "N.m/rad"),
    "N.m/deg": (180.0 / math.pi, "torsional stiffness", "N.m/rad"),
    "kg.m2": (1.0, "inertia", "kg.m2"),
    "kg.mm2": (1e-6, "inertia", "kg.m2"),
    "rad/s": (1.0, "angular speed", "rad/s"),
    "rpm": (2.0 * math.pi / 60.0, "angular speed", "rad/s"),
    "deg/s": (math.pi / 180.0, "angular speed", "rad/s"),
    "rad/s2": (1.0, "angular acceleration", "rad/s2"),
    "m/s": (1.0, "speed", "m/s"),
    "km/h": (1.0 / 3.6, "speed", "m/s"),
    "m/s2": (1.0, "acceleration", "m/s2"),
    "Pa": (1.0, "pressure", "Pa"),
    "kPa": (1e3, "pressure", "Pa"),
    "bar": (1e5, "pressure", "Pa"),
    "MPa": (1e6, "pressure", "Pa"),
    "m3": (1.0, "volume", "m3"),
    "m2": (1.0, "area", "m2"),
    "mm2": (1e-6, "area", "m2"),
    "cm2": (1e-4, "area", "m2"),
    "W": (1.0, "power", "W"),
    "kW": (1e3, "power", "W"),
    "J": (1.0, "energy", "J"),
    "kJ": (1e3, "energy", "J"),
    "MJ": (1e6, "energy", "J"),
    "kg/m3": (1.0, "density", "kg/m3"),
    "m/rad": (1.0, "length per angle", "m/rad"),
    "mm/rad": (1e-3, "length per angle", "m/rad"),
    "m/deg": (180.0 / math.pi, "length per angle", "m/rad"),
    "mm/deg": (1e-3 * 180.0 / math.pi, "length per angle", "m/rad"),
    "rad/m": (1.0, "angle per length", "rad/m"),
    "deg/mm": (math.pi / 180.0 * 1e3, "angle per length", "rad/m"),
}


def _lookup(unit: str) -> tuple[float, str, str]:
    key = (unit or "1").strip()
    key = key.replace("·", ".").replace("*", ".").replace("^2", "2")
    if key not in UNITS:
        raise UnitError(f"unknown unit {unit!r}; known: {', '.join(sorted(u for u in UNITS if u))}")
    return UNITS[key]


def dimension(unit: str) -> str:
    """The dimension label of a unit (``'length'`` for ``'mm'``)."""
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
    factor, dim, _ = _lookup(unit)
    if expect is not None:
        edim = _lookup(expect)[1]
        if edim != dim:
            raise UnitError(f"unit {unit!r} is a {dim}; expected a {edim} (e.g. {expect!r})")
    return value * factor


def from_si(value, unit: str):
    """Convert an SI value to ``unit``."""
    return value / _lookup(unit)[0]
