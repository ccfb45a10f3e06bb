"""Aero maps as plain arrays: reading the vehicle XML's ``<aero>`` element, checks, interpolation.

An aero map is a regular 5-D grid over (front ride height, rear ride height, yaw, roll, steer)
with six tables (Cx, Czf, Czr, Cyf, Cyr as C*A [m2], Cmx [m3]). The interpolation reference of
the toolchain is multilinear interpolation (:class:`scipy.interpolate.RegularGridInterpolator`),
the same scheme as the map FMU.

XML layout (see ``docs/aero.md``)::

    <aero source="synthetic">
      <axis name="front_ride_height" unit="mm">6 12 18 ...</axis>
      ... (five axes, in the order of INPUT_NAMES)
      <table name="Cx" unit="m2">v0 v1 ...</table>
      ... (six tables, flattened row-major: the last axis, steer_angle, varies fastest)
    </aero>
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from carparam.aero.defaults import INPUT_NAMES, INPUT_UNITS, OUTPUT_NAMES, OUTPUT_UNITS
from carparam.errors import InputFileError
from carparam.units import UnitError, to_si


@dataclass(frozen=True)
class AeroMap:
    """A 5-D aero map in SI units.

    Parameters
    ----------
    axes : dict of str to ndarray
        Grid values of each input, strictly increasing, in the order of ``INPUT_NAMES``
        [m for ride heights, rad for angles].
    tables : dict of str to ndarray
        One array per output of shape ``(len(axis_0), ..., len(axis_4))`` [m2; Cmx m3].
    source : str
        Free text: where the map comes from (e.g. ``"synthetic"``).
    path : str or None
        File it was read from, for messages.
    """

    axes: dict
    tables: dict
    source: str = ""
    path: str | None = field(default=None, compare=False)

    def __post_init__(self):
        validate_map(self.axes, self.tables, path=self.path)

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape (nodes per axis)."""
        return tuple(len(self.axes[n]) for n in self.axes)

    @property
    def bounds(self) -> dict:
        """(min, max) of each axis [SI]."""
        return {n: (float(a[0]), float(a[-1])) for n, a in self.axes.items()}


def validate_map(axes: dict, tables: dict, *, path=None) -> None:
    """Check a map's axes and tables; raise one error listing every problem.

    Parameters
    ----------
    axes : dict of str to array_like
        Grid values per input (strictly increasing, finite, >= 2 values).
    tables : dict of str to array_like
        Output tables, each of the grid's shape, finite.
    path : str, optional
        File the map came from, for the message.

    Raises
    ------
    InputFileError
        NaN/Inf values, a non-monotone axis, a table of the wrong shape, a missing axis/table.
    """
    problems = []
    if list(axes) != list(INPUT_NAMES):
        problems.append(f"aero map axes = {list(axes)}; expected exactly {list(INPUT_NAMES)} in this order")
    shape = []
    for name, a in axes.items():
        a = np.asarray(a, dtype=float)
        shape.append(a.size)
        if a.ndim != 1 or a.size < 2:
            problems.append(f"aero axis {name} has {a.size} values; expected a 1-D list of >= 2")
            continue
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            problems.append(f"aero axis {name} value #{bad} = {a[bad]}; expected a finite number")
        elif np.any(np.diff(a) <= 0):
            bad = int(np.flatnonzero(np.diff(a) <= 0)[0])
            problems.append(
                f"aero axis {name} is not strictly increasing: value #{bad + 1} = {a[bad + 1]:g} "
                f"after {a[bad]:g}; expected strictly increasing values"
            )
    missing = [n for n in OUTPUT_NAMES if n not in tables]
    if missing:
        problems.append(f"aero tables {missing} missing; expected {list(OUTPUT_NAMES)}")
    for name, t in tables.items():
        t = np.asarray(t, dtype=float)
        if t.shape != tuple(shape):
            problems.append(
                f"aero table {name} has shape {t.shape} ({t.size} values); "
                f"expected {tuple(shape)} ({int(np.prod(shape))} values)"
            )
            continue
        if not np.all(np.isfinite(t)):
            idx = np.unravel_index(int(np.flatnonzero(~np.isfinite(t))[0]), t.shape)
            problems.append(
                f"aero table {name} value at grid index {tuple(int(i) for i in idx)} = "
                f"{t[idx]}; expected a finite number"
            )
    if problems:
        msg = (
            problems[0]
            if len(problems) == 1
            else (f"{len(problems)} problems in the aero map:\n  - " + "\n  - ".join(problems))
        )
        raise InputFileError(msg, path)


def parse_aero_element(element, *, path=None) -> AeroMap:
    """Build an :class:`AeroMap` from a parsed ``<aero>`` XML element (units converted to SI).

    Parameters
    ----------
    element : xml.etree.ElementTree.Element
        The ``<aero>`` element.
    path : str, optional
        File name for messages.

    Returns
    -------
    AeroMap

    Raises
    ------
    InputFileError
        Unknown unit, a value that is not a number, and everything :func:`validate_map` checks.
    """

    def line_of(el):
        return getattr(el, "sourceline", None)

    def values(el, kind, name, expected_si):
        unit = el.get("unit", "")
        try:
            if not unit.strip():
                raise UnitError("no unit attribute")
            scale = to_si(1.0, unit, expect=expected_si)
        except UnitError as exc:
            raise InputFileError(
                f"<aero> {kind} {name} unit = {unit!r}: {exc}; expected a unit of {expected_si!r}",
                path,
                line_of(el),
            ) from None
        try:
            v = np.array((el.text or "").split(), dtype=float)
        except ValueError as exc:
            raise InputFileError(
                f"<aero> {kind} {name}: {exc}; expected numbers separated by blanks", path, line_of(el)
            ) from None
        return v * scale

    axes, flat = {}, {}
    for el in element.findall("axis"):
        name = el.get("name", "")
        if name not in INPUT_UNITS:
            raise InputFileError(f"<aero> axis name = {name!r}; expected one of {list(INPUT_NAMES)}", path, line_of(el))
        axes[name] = values(el, "axis", name, INPUT_UNITS[name])
    for el in element.findall("table"):
        name = el.get("name", "")
        if name not in OUTPUT_UNITS:
            raise InputFileError(
                f"<aero> table name = {name!r}; expected one of {list(OUTPUT_NAMES)}", path, line_of(el)
            )
        flat[name] = values(el, "table", name, OUTPUT_UNITS[name])
    shape = tuple(a.size for a in axes.values())
    tables = {}
    for name, v in flat.items():
        if v.size != int(np.prod(shape)):
            raise InputFileError(
                f"<aero> table {name} has {v.size} values; expected {int(np.prod(shape))} "
                f"(= {' x '.join(str(s) for s in shape)}, row-major)",
                path,
            )
        tables[name] = v.reshape(shape)
    return AeroMap(axes=axes, tables=tables, source=element.get("source", ""), path=path)


def read_aero_map(path) -> AeroMap:
    """Read the ``<aero>`` element of a vehicle XML file.

    Parameters
    ----------
    path : str or os.PathLike
        Vehicle parameters XML holding one ``<aero>`` element (anywhere below the root).

    Returns
    -------
    AeroMap
        Axes and tables in SI units.

    Raises
    ------
    InputFileError
        No ``<aero>`` element, malformed XML or any problem of :func:`parse_aero_element`.
    """
    import defusedxml.ElementTree as ET

    try:
        root = ET.parse(str(path)).getroot()
    except Exception as exc:  # ParseError and friends from defusedxml
        raise InputFileError(f"cannot parse XML: {exc}", path) from None
    element = root if root.tag == "aero" else root.find(".//aero")
    if element is None:
        raise InputFileError("no <aero> element; expected one with <axis> and <table> children", path)
    return parse_aero_element(element, path=str(path))


def stack_tables(tables: dict, names=OUTPUT_NAMES) -> np.ndarray:
    """Stack the tables into one array of shape grid + (n_outputs,)."""
    return np.stack([np.asarray(tables[n], dtype=float) for n in names], axis=-1)


def make_interpolator(axes: dict, tables: dict, names=OUTPUT_NAMES):
    """Multilinear interpolator of the map (the toolchain's interpolation reference).

    Parameters
    ----------
    axes, tables : dict
        Map axes and tables in SI units (see :class:`AeroMap`).
    names : sequence of str
        Outputs to interpolate, in this order.

    Returns
    -------
    callable
        ``f(points)`` with points of shape (n, 5) [SI] -> (n, len(names)); raises
        :class:`InputFileError`-free ``ValueError`` from scipy outside the grid (no extrapolation).
    """
    from scipy.interpolate import RegularGridInterpolator

    validate_map(axes, tables)
    grid = tuple(np.asarray(axes[n], dtype=float) for n in INPUT_NAMES)
    return RegularGridInterpolator(
        grid, stack_tables(tables, names), method="linear", bounds_error=True, fill_value=None
    )


def interpolate_map(axes: dict, tables: dict, points, names=OUTPUT_NAMES) -> np.ndarray:
    """Evaluate the map by multilinear interpolation at points inside its grid.

    Parameters
    ----------
    axes, tables : dict
        Map axes and tables [SI].
    points : array_like, shape (n, 5) or (5,)
        Inputs in the order of ``INPUT_NAMES`` [m, m, rad, rad, rad].
    names : sequence of str
        Outputs wanted.

    Returns
    -------
    ndarray, shape (n, len(names)) or (len(names),)

    Raises
    ------
    InputFileError
        A point outside the map's axes (no extrapolation), naming the input and its bounds.
    """
    p = np.asarray(points, dtype=float)
    single = p.ndim == 1
    p = np.atleast_2d(p)
    check_inside(axes, p)
    lo = np.array([axes[n][0] for n in INPUT_NAMES], dtype=float)
    hi = np.array([axes[n][-1] for n in INPUT_NAMES], dtype=float)
    p = np.clip(p, lo, hi)  # only round-off beyond the bounds is left after the check
    out = make_interpolator(axes, tables, names)(p)
    return out[0] if single else out


def check_inside(axes: dict, points: np.ndarray, *, what: str = "point") -> None:
    """Raise :class:`InputFileError` if any point lies outside the map's axes."""
    for j, name in enumerate(INPUT_NAMES):
        lo, hi = float(axes[name][0]), float(axes[name][-1])
        col = points[:, j]
        tol = 1e-12 * max(1.0, abs(lo), abs(hi))
        bad = np.flatnonzero((col < lo - tol) | (col > hi + tol) | ~np.isfinite(col))
        if bad.size:
            k = int(bad[0])
            raise InputFileError(
                f"{what} #{k} {name} = {col[k]:.6g} {INPUT_UNITS[name]} is outside the aero map axis "
                f"[{lo:.6g}, {hi:.6g}] {INPUT_UNITS[name]} ({bad.size} such {what}s); "
                f"expected values inside the map (no extrapolation)"
            )
