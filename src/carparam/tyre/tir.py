"""Reader of TYDEX / ADAMS tyre property files (.tir) for the MF5.2 model.

``read_tir(path)`` opens a file and ``parse_tir(text)`` does the work (pvlib's
``read_epw`` / ``_parse_epw`` split). The result is a frozen :class:`TyreProperties`
whose ``params`` hold SI floats keyed by the upper-case .tir key.

What is read
------------
* MF-Tyre 5.2 files (``FITTYP = 6`` or ``21``) and Adams PAC2002 files without a FITTYP
  line (treated as FITTYP 6). MF6.1 / MF6.2 (FITTYP 61 / 62), MF5.0/5.1 (FITTYP 5) and
  other FITTYP values are refused with :class:`~carparam.errors.InputFileError`.
* ``KEY = value`` rows in any section; ``$`` starts a comment (also after a value, and a
  comment may hold another ``=``); ``!`` lines are comments; quoted strings (``'...'`` or
  ``"..."``); CRLF line ends; tabs; files without ``[MDI_HEADER]``.
* Table sections whose rows have no ``=`` (e.g. ``[SHAPE]`` with a ``{radial width}``
  header) are kept in ``tables`` as tuples of float rows.
* ``IP`` / ``IP_NOM`` (Adams) are copied to ``INFLPRES`` / ``NOMPRES`` (TNO) when those are
  absent, and the other way round.

Units
-----
The ``[UNITS]`` section is honoured for the dimensional keys listed in
:data:`UNIT_DIMENSIONS` (lengths, forces, angles, pressures, masses, times and their
products, e.g. VERTICAL_STIFFNESS is FORCE/LENGTH, LONGVL is LENGTH/TIME). All other
numeric keys, in particular every Pacejka coefficient (P*, Q*, R*, S*), every scaling
factor (L*), BREFF, DREFF, FREFF, the slip limits KPUMIN/KPUMAX and ASPECT_RATIO are
dimensionless by definition of the Magic Formula (its coefficients relate to SI units
whatever [UNITS] says) and are taken as written.

Missing keys
------------
A file must hold every coefficient its declared FITTYP needs (:data:`MF52_REQUIRED`: each
coefficient of the MF5.2 pure- and combined-slip force equations, the validity ranges FZMIN/FZMAX,
KPUMIN/KPUMAX, ALPMIN/ALPMAX, CAMMIN/CAMMAX, VXLOW/LONGVL, and UNLOADED_RADIUS and
VERTICAL_STIFFNESS, which the stages use). A file lacking any of them is refused with one
:class:`~carparam.errors.InputFileError` naming the file and, per section, the missing keys.
``allow_defaults=True`` (or a collection of key names) fills those keys from MFeval-like
defaults (:data:`MF52_DEFAULTS`, after MFeval 4.3.1 ``readTIR``: e.g. PKX1 = 20, RBX1 = 20,
PKY1 = -20, FZMAX = 10000 N) instead; every key filled this way is listed in
``TyreProperties.defaulted``. Two groups are optional by definition and always take their
documented default, also listed in ``defaulted``: the scaling factors (L* = 1, the TNO
definition of an unscaled tyre) and the pressures INFLPRES/NOMPRES/IP/IP_NOM (220000 Pa;
MF5.2 has no pressure terms, so they change no force). FNOMIN has no default: it must be
present and > 0.

Checks
------
Signs and ranges of the [MODEL]/[DIMENSION]/[VERTICAL]/range values the stages use are checked
on reading (e.g. UNLOADED_RADIUS > 0, LONGVL > 0, FZMAX > FZMIN >= 0, KPUMIN < KPUMAX); every
problem of a file is reported at once. :func:`check_operating_range` checks the loads, slips
and cambers a stage is about to evaluate against the file's validity ranges (refuse or warn,
never clip silently).

References
----------
H. B. Pacejka, *Tire and Vehicle Dynamics*, 3rd ed., Butterworth-Heinemann, 2012,
ISBN 978-0-08-097016-5, sec. 4.3.2.
M. Gonzalez, MFeval 4.3.1 (BSD-3), ``readTIR`` and ``Solver`` (MathWorks File Exchange).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

from carparam.errors import InputFileError
from carparam.units import UnitError, unit_factor_ci

__all__ = [
    "TyreProperties",
    "read_tir",
    "parse_tir",
    "effective_rolling_radius_m",
    "loaded_radius_m",
    "MF52_DEFAULTS",
    "MF52_REQUIRED",
    "OPTIONAL_DEFAULTS",
    "check_operating_range",
    "RANGE_POLICIES",
    "UNIT_DIMENSIONS",
    "UNIT_FACTORS",
]

#: FITTYP values accepted as MF5.2.
MF52_FITTYPS = (6, 21)

#: The SI unit of each [UNITS] dimension; the unit a file names is read by :mod:`carparam.units`
#: (any unit of that dimension, its name in any case: ``'meter'``, ``'mm'``, ``'inch'``, ``'N'``,
#: ``'newton'``, ``'lbf'``, ``'kgf'``, ``'degree'``, ``'gram'``, ``'pound'``, ``'ms'``, ``'kPa'``, ``'psi'`` ...).
UNIT_FACTORS: dict[str, str] = {
    "LENGTH": "m",
    "FORCE": "N",
    "ANGLE": "rad",
    "MASS": "kg",
    "TIME": "s",
    "PRESSURE": "Pa",
}

#: Dimension of every key the reader converts, as exponents of the [UNITS] base dimensions.
#: Keys not listed here are dimensionless (see module docstring).
UNIT_DIMENSIONS: dict[str, dict[str, int]] = {
    # lengths
    **{
        k: {"LENGTH": 1}
        for k in (
            "UNLOADED_RADIUS",
            "WIDTH",
            "RIM_RADIUS",
            "RIM_WIDTH",
            "BOTTOMING_RADIUS",
            "ROAD_INCREMENT",
            "BOTTOM_OFFST",
            "ELLIPS_MAX_STEP",
        )
    },
    # speeds
    **{k: {"LENGTH": 1, "TIME": -1} for k in ("LONGVL", "VXLOW")},
    # forces
    **{k: {"FORCE": 1} for k in ("FNOMIN", "FZMIN", "FZMAX")},
    # stiffnesses and damping
    **{
        k: {"FORCE": 1, "LENGTH": -1}
        for k in (
            "VERTICAL_STIFFNESS",
            "LONGITUDINAL_STIFFNESS",
            "LATERAL_STIFFNESS",
            "BOTTOM_STIFF",
            "DYNAMIC_STIFFNESS",
        )
    },
    **{k: {"FORCE": 1, "TIME": 1, "LENGTH": -1} for k in ("VERTICAL_DAMPING", "DYNAMIC_DAMPING")},
    "YAW_STIFFNESS": {"FORCE": 1, "LENGTH": 1, "ANGLE": -1},
    # angles
    **{k: {"ANGLE": 1} for k in ("ALPMIN", "ALPMAX", "CAMMIN", "CAMMAX")},
    # pressures
    **{k: {"PRESSURE": 1} for k in ("IP", "IP_NOM", "INFLPRES", "NOMPRES", "PRESMIN", "PRESMAX")},
    # masses and inertias
    **{k: {"MASS": 1} for k in ("MASS", "BELT_MASS")},
    **{k: {"MASS": 1, "LENGTH": 2} for k in ("IXX", "IYY", "BELT_IXX", "BELT_IYY")},
}

#: MFeval-like defaults (MFeval 4.3.1 readTIR) for keys the MF5.2 force equations or the
#: limit checks need, used when a file lacks them. SI units. Scaling factors (L*) not listed
#: here also default to 1 (see :data:`SCALING_KEYS`).
MF52_DEFAULTS: dict[str, float] = {
    # [MODEL]
    "LONGVL": 16.7,
    "VXLOW": 1.0,
    # [OPERATING_CONDITIONS]
    "INFLPRES": 220000.0,
    "NOMPRES": 220000.0,
    # ranges
    "FZMIN": 100.0,
    "FZMAX": 10000.0,
    "KPUMIN": -1.5,
    "KPUMAX": 1.5,
    "ALPMIN": -1.5,
    "ALPMAX": 1.5,
    "CAMMIN": -0.175,
    "CAMMAX": 0.175,
    # longitudinal
    "PCX1": 1.65,
    "PDX1": 1.3,
    "PDX2": -0.15,
    "PDX3": 0.0,
    "PEX1": 0.0,
    "PEX2": 0.0,
    "PEX3": 0.0,
    "PEX4": 0.0,
    "PKX1": 20.0,
    "PKX2": 0.0,
    "PKX3": 0.0,
    "PHX1": 0.0,
    "PHX2": 0.0,
    "PVX1": 0.0,
    "PVX2": 0.0,
    "RBX1": 20.0,
    "RBX2": 15.0,
    "RCX1": 1.0,
    "REX1": 0.0,
    "REX2": 0.0,
    "RHX1": 0.0,
    # lateral
    "PCY1": 1.3,
    "PDY1": 1.1,
    "PDY2": -0.15,
    "PDY3": 0.0,
    "PEY1": 0.0,
    "PEY2": 0.0,
    "PEY3": 0.0,
    "PEY4": 0.0,
    "PKY1": -20.0,
    "PKY2": 1.0,
    "PKY3": 0.0,
    "PHY1": 0.0,
    "PHY2": 0.0,
    "PHY3": 0.0,
    "PVY1": 0.0,
    "PVY2": 0.0,
    "PVY3": 0.0,
    "PVY4": 0.0,
    "RBY1": 10.0,
    "RBY2": 10.0,
    "RBY3": 0.0,
    "RCY1": 1.0,
    "REY1": 0.0,
    "REY2": 0.0,
    "RHY1": 0.0,
    "RHY2": 0.0,
    "RVY1": 0.0,
    "RVY2": 0.0,
    "RVY3": 0.0,
    "RVY4": 20.0,
    "RVY5": 2.0,
    "RVY6": 10.0,
}

#: Scaling factors; every one defaults to 1 when absent.
SCALING_KEYS: tuple[str, ...] = (
    "LFZO",
    "LCX",
    "LMUX",
    "LEX",
    "LKX",
    "LHX",
    "LVX",
    "LGAX",
    "LCY",
    "LMUY",
    "LEY",
    "LKY",
    "LHY",
    "LVY",
    "LGAY",
    "LTR",
    "LRES",
    "LGAZ",
    "LXAL",
    "LYKA",
    "LVYKA",
    "LS",
    "LSGKP",
    "LSGAL",
    "LGYR",
    "LMX",
    "LVMX",
    "LMY",
    "LKYC",
    "LKZC",
    "LCZ",
    "LIP",
    "LMP",
    "LKG",
)

#: Section of each key a FITTYP 6 / 21 (MF5.2) file must hold, in the order messages list them.
MF52_REQUIRED: dict[str, str] = {
    "LONGVL": "MODEL",
    "VXLOW": "MODEL",
    "UNLOADED_RADIUS": "DIMENSION",
    "VERTICAL_STIFFNESS": "VERTICAL",
    "KPUMIN": "LONG_SLIP_RANGE",
    "KPUMAX": "LONG_SLIP_RANGE",
    "ALPMIN": "SLIP_ANGLE_RANGE",
    "ALPMAX": "SLIP_ANGLE_RANGE",
    "CAMMIN": "INCLINATION_ANGLE_RANGE",
    "CAMMAX": "INCLINATION_ANGLE_RANGE",
    "FZMIN": "VERTICAL_FORCE_RANGE",
    "FZMAX": "VERTICAL_FORCE_RANGE",
    **{
        k: "LONGITUDINAL_COEFFICIENTS"
        for k in (
            "PCX1",
            "PDX1",
            "PDX2",
            "PDX3",
            "PEX1",
            "PEX2",
            "PEX3",
            "PEX4",
            "PKX1",
            "PKX2",
            "PKX3",
            "PHX1",
            "PHX2",
            "PVX1",
            "PVX2",
            "RBX1",
            "RBX2",
            "RCX1",
            "REX1",
            "REX2",
            "RHX1",
        )
    },
    **{
        k: "LATERAL_COEFFICIENTS"
        for k in (
            "PCY1",
            "PDY1",
            "PDY2",
            "PDY3",
            "PEY1",
            "PEY2",
            "PEY3",
            "PEY4",
            "PKY1",
            "PKY2",
            "PKY3",
            "PHY1",
            "PHY2",
            "PHY3",
            "PVY1",
            "PVY2",
            "PVY3",
            "PVY4",
            "RBY1",
            "RBY2",
            "RBY3",
            "RCY1",
            "REY1",
            "REY2",
            "RHY1",
            "RHY2",
            "RVY1",
            "RVY2",
            "RVY3",
            "RVY4",
            "RVY5",
            "RVY6",
        )
    },
}

#: Keys that are optional by definition and take a documented default when absent [SI]
#: (pressures: MF5.2 has no pressure terms). Scaling factors (:data:`SCALING_KEYS`) default to 1.
OPTIONAL_DEFAULTS: dict[str, float] = {"INFLPRES": 220000.0, "NOMPRES": 220000.0}

_REFUSED_FORMATS = ("PAC2006", "MF61", "MF_61", "MF62", "MF_62", "PAC_MC", "MF-SWIFT", "MFSWIFT")


@dataclass(frozen=True, eq=False)
class TyreProperties:
    """Contents of one .tir file, numeric values in SI units.

    Attributes
    ----------
    source : str
        Path of the file read (or the ``source`` label given to :func:`parse_tir`).
    fittyp : int
        Magic Formula version: 6 or 21 (MF5.2). PAC2002 files without FITTYP get 6.
    params : dict of str to float
        Every numeric key of the file, upper case, converted to SI, plus the defaults in
        ``defaulted``. Treat as read-only.
    strings : dict of str to str
        String-valued keys (quotes removed), e.g. ``TYRESIDE``, ``PROPERTY_FILE_FORMAT``.
    sections : dict of str to tuple of str
        Keys seen in each section, in file order (``[SHAPE]``-like tables are in ``tables``).
    units : dict of str to str
        The [UNITS] entries as written (lower case), e.g. ``{"LENGTH": "meter"}``.
    tables : dict of str to tuple
        Rows without ``=`` per section, each row a tuple of floats.
    tyreside : str
        ``"LEFT"`` or ``"RIGHT"`` (file's TYRESIDE, upper case; ``"LEFT"`` when absent).
    defaulted : tuple of str
        Keys absent from the file and filled with a default: scaling factors (1), pressures
        (:data:`OPTIONAL_DEFAULTS`) and, only where ``allow_defaults`` permitted it, required
        coefficients (:data:`MF52_DEFAULTS`). Show these to the user (workbook, run summary).
    model_kind : str
        ``"MF5.2"`` (FITTYP line present) or ``"PAC2002"`` (no FITTYP line).
    """

    source: str
    fittyp: int
    params: dict[str, float]
    strings: dict[str, str] = field(default_factory=dict)
    sections: dict[str, tuple[str, ...]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    tables: dict[str, tuple[tuple[float, ...], ...]] = field(default_factory=dict)
    tyreside: str = "LEFT"
    defaulted: tuple[str, ...] = ()
    model_kind: str = "MF5.2"

    @property
    def name(self) -> str:
        """File name of the source (for messages)."""
        return os.path.basename(self.source)

    def require(self, key: str) -> float:
        """Value of ``key`` [SI]; raise :class:`InputFileError` naming the key if absent."""
        try:
            return self.params[key]
        except KeyError:
            raise InputFileError(f"{key} is missing; expected a numeric value in the .tir file", self.source) from None

    @property
    def defaulted_required(self) -> tuple[str, ...]:
        """Required coefficients (:data:`MF52_REQUIRED`) filled from defaults (only with ``allow_defaults``)."""
        return tuple(k for k in self.defaulted if k in MF52_REQUIRED)

    @property
    def fnomin_n(self) -> float:
        """Nominal wheel load FNOMIN [N]."""
        return self.params["FNOMIN"]

    @property
    def unloaded_radius_m(self) -> float:
        """Free tyre radius UNLOADED_RADIUS [m]."""
        return self.require("UNLOADED_RADIUS")

    @property
    def vertical_stiffness_n_per_m(self) -> float:
        """Tyre vertical stiffness VERTICAL_STIFFNESS [N/m]."""
        return self.require("VERTICAL_STIFFNESS")

    @property
    def width_m(self) -> float:
        """Nominal section width WIDTH [m]."""
        return self.require("WIDTH")


def effective_rolling_radius_m(tyre: TyreProperties, fz_n):
    """Effective rolling radius of a free-rolling tyre at load ``fz_n`` [m].

    MF5.2 (MF-Tyre / MFeval, zero speed so R_omega = R0)::

        Re = R0 - (Fz0 / Cz) * (DREFF * atan(BREFF * Fz / Fz0) + FREFF * Fz / Fz0)

    with R0 = UNLOADED_RADIUS, Cz = VERTICAL_STIFFNESS and Fz0 = FNOMIN (not scaled by
    LFZO, as in MFeval). When any of BREFF, DREFF, FREFF is absent from the file, the
    classic approximation ``Re = R0 - Fz / Cz / 3`` (a third of the static deflection) is
    used instead.

    Parameters
    ----------
    tyre : TyreProperties
        Tyre read by :func:`read_tir`.
    fz_n : float or array_like
        Vertical wheel load [N].

    Returns
    -------
    float or numpy.ndarray
        Effective rolling radius [m].
    """
    import numpy as np

    fz = np.asarray(fz_n, dtype=float)
    r0 = tyre.unloaded_radius_m
    cz = tyre.vertical_stiffness_n_per_m
    p = tyre.params
    if all(k in p and k not in tyre.defaulted for k in ("BREFF", "DREFF", "FREFF")):
        fz0 = tyre.fnomin_n
        re = r0 - (fz0 / cz) * (p["DREFF"] * np.arctan(p["BREFF"] * fz / fz0) + p["FREFF"] * fz / fz0)
    else:
        re = r0 - fz / cz / 3.0
    return float(re) if re.ndim == 0 else re


def loaded_radius_m(tyre: TyreProperties, fz_n):
    """Loaded radius with a linear vertical spring, ``R0 - Fz / Cz`` [m].

    Parameters
    ----------
    tyre : TyreProperties
        Tyre read by :func:`read_tir`.
    fz_n : float or array_like
        Vertical wheel load [N].
    """
    import numpy as np

    re = tyre.unloaded_radius_m - np.asarray(fz_n, dtype=float) / tyre.vertical_stiffness_n_per_m
    return float(re) if re.ndim == 0 else re


def read_tir(path, *, allow_defaults: bool | Collection[str] = False) -> TyreProperties:
    """Read a .tir tyre property file (MF5.2 / PAC2002).

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    allow_defaults : bool or collection of str, optional
        False (default): a missing required coefficient (:data:`MF52_REQUIRED`) is an error.
        True: every missing one with a default in :data:`MF52_DEFAULTS` takes it; a collection
        of key names: only those may. Defaulted keys are listed in ``defaulted``.

    Returns
    -------
    TyreProperties
        Parsed properties in SI units.

    Raises
    ------
    InputFileError
        File unreadable, not a text file, malformed, an MF6.x file, a non-numeric value,
        a missing required coefficient, FNOMIN absent or <= 0, a value of the wrong sign or
        range, an unknown unit.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputFileError(f"cannot read tyre property file: {exc.strerror}", path) from None
    if b"\x00" in raw[:65536]:
        # never echo any of it: a binary file (or something else entirely) named as a tyre file
        raise InputFileError(
            "is not a .tir text file (binary content); expected a TYDEX/ADAMS tyre property file", path
        )
    text = raw.decode("utf-8", errors="replace")
    return parse_tir(text, source=str(path), allow_defaults=allow_defaults)


_SECTION_RE = re.compile(r"^\[\s*([A-Za-z0-9_]+)\s*\]")
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_FORTRAN_EXP_RE = re.compile(r"^([-+]?(?:\d+\.?\d*|\.\d+))[dD]([-+]?\d+)$")


def _strip_comment(line: str) -> str:
    """Cut a ``$`` comment that is not inside quotes."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "$":
            return line[:i]
    return line


def _to_float(text: str) -> float:
    m = _FORTRAN_EXP_RE.match(text)
    if m:
        text = f"{m.group(1)}e{m.group(2)}"
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(text)
    return value


@dataclass
class _TirScan:
    """What the lines of a .tir file hold, as written (before units and defaults).

    ``raw_values``: key -> (value as written, section, line); ``units``: [UNITS] lower-cased,
    ``units_written``: as the file writes them ('N' and 'n', 'MPa' and 'mpa' differ).
    """

    name: str
    source: str
    raw_values: dict[str, tuple[float, str, int]] = field(default_factory=dict)
    strings: dict[str, str] = field(default_factory=dict)
    sections: dict[str, list[str]] = field(default_factory=dict)
    tables: dict[str, list[tuple[float, ...]]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    units_written: dict[str, str] = field(default_factory=dict)
    section: str = ""

    @property
    def before_any_content(self) -> bool:
        """No [SECTION] and no KEY = value line yet (a line of another kind of file is not echoed then)."""
        return not self.section and not self.raw_values and not self.strings

    def not_a_tir(self, lineno: int, why: str) -> InputFileError:
        return InputFileError(
            f"{self.name} does not look like a .tir file (line {lineno}{why}); expected a TYDEX/ADAMS tyre "
            "property file",
            self.source,
            lineno,
        )

    def add_line(self, lineno: int, line: str) -> None:
        """Take one line: a comment, a [SECTION], a table row or a KEY = value."""
        stripped = line.strip().replace("\t", " ")
        if not stripped or stripped[0] in "$!#":
            return
        m = _SECTION_RE.match(stripped)
        if m:
            self.section = m.group(1).upper()
            self.sections.setdefault(self.section, [])
            return
        body = _strip_comment(stripped).strip()
        if not body:
            return
        if "=" not in body:
            self._add_row(lineno, body)
        else:
            self._add_key(lineno, body)

    def _add_row(self, lineno: int, body: str) -> None:
        """A table row (e.g. [SHAPE]); a {header} row names the columns."""
        if body.startswith("{"):
            return
        try:
            row = tuple(_to_float(t) for t in body.split())
        except ValueError:
            if self.before_any_content:
                raise self.not_a_tir(lineno, " comes before any [SECTION] or KEY = value line and is neither") from None
            raise InputFileError(
                f"{self.name} [{self.section}] row {body!r} is neither 'KEY = value' nor a row of numbers",
                self.source,
                lineno,
            ) from None
        self.tables.setdefault(self.section, []).append(row)

    def _add_key(self, lineno: int, body: str) -> None:
        """A ``KEY = value`` line: a quoted string (a unit in [UNITS]) or a number, each key once."""
        name, section, source = self.name, self.section, self.source
        key, value = (s.strip() for s in body.split("=", 1))
        key = key.upper()
        if not _KEY_RE.match(key):
            if self.before_any_content:
                raise self.not_a_tir(lineno, " comes before any [SECTION] and is not a .tir KEY = value line")
            raise InputFileError(f"{name} [{section}] key {key!r} is not a valid .tir key", source, lineno)
        self.sections.setdefault(section, []).append(key)
        if len(value) >= 2 and value[0] in "'\"" and value[-1] == value[0]:
            sval = value[1:-1].strip()
            if section == "UNITS":
                self.units[key] = sval.lower()
                self.units_written[key] = sval
            else:
                self.strings[key] = sval
            return
        if value[:1] in "'\"":
            raise InputFileError(f"{name} [{section}] {key} = {value}: unterminated quoted string", source, lineno)
        try:
            num = _to_float(value)
        except ValueError:
            if self.before_any_content:
                raise self.not_a_tir(lineno, ", before any [SECTION], holds a non-numeric KEY = value") from None
            raise InputFileError(f"{name} [{section}] {key} = {value!r}; expected a number", source, lineno) from None
        if key in self.raw_values and self.raw_values[key][0] != num:
            prev = self.raw_values[key]
            raise InputFileError(
                f"{name} [{section}] {key} = {num:g} repeats [{prev[1]}] {key} = {prev[0]:g} "
                f"(line {prev[2]}) with another value; expected one value",
                source,
                lineno,
            )
        self.raw_values[key] = (num, section, lineno)


def _model_version(scan: _TirScan) -> tuple[int, str]:
    """``(FITTYP, "MF5.2" or "PAC2002")``; an MF6.x or unknown FITTYP is refused."""
    name, source = scan.name, scan.source
    fmt = scan.strings.get("PROPERTY_FILE_FORMAT", "").upper()
    if "FITTYP" in scan.raw_values:
        fitval, _, fitline = scan.raw_values["FITTYP"]
        fittyp = int(fitval)
        if fittyp in (61, 62):
            raise InputFileError(
                f"{name} [MODEL] FITTYP = {fittyp} is MF6.{fittyp - 60}; expected 6 or 21 (MF5.2): "
                "this reader and model implement MF5.2 only",
                source,
                fitline,
            )
        if fittyp not in MF52_FITTYPS or fitval != fittyp:
            raise InputFileError(
                f"{name} [MODEL] FITTYP = {fitval:g} is not supported; expected 6 or 21 (MF5.2)", source, fitline
            )
        return fittyp, "MF5.2"
    if any(f in fmt.replace(" ", "") for f in _REFUSED_FORMATS):
        raise InputFileError(
            f"{name} [MODEL] PROPERTY_FILE_FORMAT = '{fmt}' without FITTYP is an MF6.x file; expected MF5.2 / PAC2002",
            source,
        )
    return 6, "PAC2002"


def _si_values(scan: _TirScan) -> dict[str, float]:
    """Every numeric key in SI (the file's [UNITS] applied), both pressure spellings; FNOMIN required."""
    factors: dict[str, float] = {}
    for dim, si in UNIT_FACTORS.items():
        unit = scan.units_written.get(dim)
        if unit is None:
            factors[dim] = 1.0
            continue
        try:
            factors[dim] = unit_factor_ci(unit.replace(" ", "_"), si)
        except UnitError as exc:
            raise InputFileError(
                f"{scan.name} [UNITS] {dim} = '{unit}' is not a known unit of {dim.lower()}: {exc}", scan.source
            ) from None
    params: dict[str, float] = {}
    for key, (written, _sec, _line) in scan.raw_values.items():
        dims = UNIT_DIMENSIONS.get(key)
        if dims:
            scale = 1.0
            for dim, exp in dims.items():
                scale *= factors[dim] ** exp
            written = written * scale
        params[key] = written
    # pressures: Adams IP / IP_NOM <-> TNO INFLPRES / NOMPRES
    for adams, tno in (("IP", "INFLPRES"), ("IP_NOM", "NOMPRES")):
        if adams in params and tno not in params:
            params[tno] = params[adams]
        elif tno in params and adams not in params:
            params[adams] = params[tno]
    if "FNOMIN" not in params:
        raise InputFileError(
            f"{scan.name} [VERTICAL] FNOMIN is missing; expected the nominal wheel load > 0 N", scan.source
        )
    return params


def _fill_required(
    scan: _TirScan, params: dict, fittyp: int, model_kind: str, allow_defaults: bool | Collection[str]
) -> list[str]:
    """Fill the missing MF5.2 coefficients ``allow_defaults`` lets default (MFeval's); the keys filled.

    Raises
    ------
    InputFileError
        Required keys missing that may not default, listed by section.
    """
    missing = [k for k in MF52_REQUIRED if k not in params]
    if allow_defaults is True:
        may_default = set(MF52_DEFAULTS)
    elif allow_defaults is False or allow_defaults is None:
        may_default = set()
    else:
        may_default = {str(k).upper() for k in allow_defaults} & set(MF52_DEFAULTS)
    refused = [k for k in missing if k not in may_default]
    if refused:
        by_section: dict[str, list[str]] = {}
        for k in refused:
            by_section.setdefault(MF52_REQUIRED[k], []).append(k)
        listing = "; ".join(f"[{sec}] {', '.join(keys)}" for sec, keys in by_section.items())
        hint = (
            ""
            if all(k in MF52_DEFAULTS for k in refused)
            else " (UNLOADED_RADIUS and VERTICAL_STIFFNESS have no default)"
        )
        raise InputFileError(
            f"{scan.name} (FITTYP {fittyp}, {model_kind}) lacks {len(refused)} required key(s): {listing}; "
            f"expected every coefficient MF5.2 needs. To fill them from MFeval defaults instead, "
            f"allow named defaults (car.toml [options.tyre] allow_tir_defaults = [names] or true){hint}",
            scan.source,
        )
    for key in missing:
        params[key] = MF52_DEFAULTS[key]
    return list(missing)


def _check_ranges(scan: _TirScan, params: dict, defaulted: list[str]) -> None:
    """Signs and ranges of the physical keys: every problem in one :class:`InputFileError`."""
    problems: list[tuple[str, int | None]] = []

    def need(key, ok, expected, unit=""):
        if key in params and not ok(params[key]):
            entry = scan.raw_values.get(key)
            sec, line = (f"[{entry[1]}] " if entry and entry[1] else ""), (entry[2] if entry else None)
            shown = f"{params[key]:g}{' ' + unit if unit else ''}"
            problems.append(
                (f"{sec}{key} = {shown}{' (default)' if key in defaulted else ''}; expected {expected}", line)
            )

    need("FNOMIN", lambda v: v > 0.0, "> 0", "N")
    need("LFZO", lambda v: v > 0.0, "> 0")
    need("UNLOADED_RADIUS", lambda v: v > 0.0, "> 0 m", "m")
    need("WIDTH", lambda v: v > 0.0, "> 0 m", "m")
    need(
        "RIM_RADIUS",
        lambda v: 0.0 < v < params.get("UNLOADED_RADIUS", math.inf) or params.get("UNLOADED_RADIUS", 1.0) <= 0.0,
        "> 0 m and below UNLOADED_RADIUS",
        "m",
    )
    need("VERTICAL_STIFFNESS", lambda v: v > 0.0, "> 0 N/m", "N/m")
    need("VERTICAL_DAMPING", lambda v: v >= 0.0, ">= 0 N s/m", "N s/m")
    need("LONGVL", lambda v: v > 0.0, "> 0 m/s (the measurement speed)", "m/s")
    need("VXLOW", lambda v: v > 0.0, "> 0 m/s", "m/s")
    need("FZMIN", lambda v: v >= 0.0, ">= 0 N", "N")
    for lo, hi, unit in (
        ("FZMIN", "FZMAX", "N"),
        ("KPUMIN", "KPUMAX", ""),
        ("ALPMIN", "ALPMAX", "rad"),
        ("CAMMIN", "CAMMAX", "rad"),
    ):
        need(hi, lambda v, lo=lo: v > params[lo], f"> {lo} = {params[lo]:g}{' ' + unit if unit else ''}", unit)
    for key in ("INFLPRES", "NOMPRES"):
        need(key, lambda v: v > 0.0, "> 0 Pa", "Pa")
    if problems:
        text = (
            problems[0][0]
            if len(problems) == 1
            else "; ".join(msg + (f" (line {line})" if line else "") for msg, line in problems)
        )
        raise InputFileError(f"{scan.name} {text}", scan.source, problems[0][1])


def _fill_optional(params: dict) -> list[str]:
    """Fill the optional keys with their documented defaults (scaling factors 1); the keys filled."""
    filled = []
    for key in SCALING_KEYS:
        if key not in params:
            params[key] = 1.0
            filled.append(key)
    for key, default in OPTIONAL_DEFAULTS.items():
        if key not in params:
            params[key] = default
            filled.append(key)
    for key in ("IP", "IP_NOM"):
        if key not in params:
            params[key] = params["INFLPRES" if key == "IP" else "NOMPRES"]
            filled.append(key)
    return filled


def _tyre_side(scan: _TirScan) -> str:
    """``TYRESIDE``: LEFT (the default, and SYMMETRIC) or RIGHT."""
    side = scan.strings.get("TYRESIDE", "LEFT").strip().upper() or "LEFT"
    if side not in ("LEFT", "RIGHT", "SYMMETRIC"):
        raise InputFileError(f"{scan.name} [MODEL] TYRESIDE = '{side}'; expected 'LEFT' or 'RIGHT'", scan.source)
    return "LEFT" if side == "SYMMETRIC" else side


def parse_tir(text: str, source: str = "<string>", *, allow_defaults: bool | Collection[str] = False) -> TyreProperties:
    """Parse the text of a .tir file (see :func:`read_tir`).

    Parameters
    ----------
    text : str
        File contents (any line ends).
    source : str, optional
        Name used in messages and stored in ``TyreProperties.source``.
    allow_defaults : bool or collection of str, optional
        See :func:`read_tir`.

    Returns
    -------
    TyreProperties
        Parsed properties in SI units.

    Raises
    ------
    InputFileError
        See :func:`read_tir`.
    """
    scan = _TirScan(os.path.basename(source), source)
    for lineno, line in enumerate(text.splitlines(), start=1):
        scan.add_line(lineno, line)
    fittyp, model_kind = _model_version(scan)
    params = _si_values(scan)
    defaulted = _fill_required(scan, params, fittyp, model_kind, allow_defaults)
    _check_ranges(scan, params, defaulted)
    defaulted += _fill_optional(params)
    side = _tyre_side(scan)
    return TyreProperties(
        source=source,
        fittyp=fittyp,
        params=params,
        strings=scan.strings,
        sections={k: tuple(v) for k, v in scan.sections.items()},
        units=scan.units,
        tables={k: tuple(v) for k, v in scan.tables.items()},
        tyreside=side,
        defaulted=tuple(defaulted),
        model_kind=model_kind,
    )


#: What :func:`check_operating_range` may do with an input outside the file's validity range.
RANGE_POLICIES = ("error", "warn")


def check_operating_range(
    tyre: TyreProperties,
    *,
    loads_n,
    kappa_range=None,
    alpha_range_rad=None,
    inclination_rad=None,
    policy: str = "error",
) -> tuple[str, ...]:
    """Check the loads, slips and inclinations a stage evaluates against the file's ranges.

    MF-Tyre saturates its inputs at FZMAX, KPUMIN/KPUMAX, ALPMIN/ALPMAX and CAMMIN/CAMMAX; a
    stage that evaluates beyond them would get a clipped (silently wrong) force. This check
    makes that visible before any evaluation.

    Parameters
    ----------
    tyre : TyreProperties
        Tyre read by :func:`read_tir`.
    loads_n : float or array_like
        Vertical loads the stage evaluates [N].
    kappa_range : (float, float), optional
        Longitudinal slip range of the stage [-].
    alpha_range_rad : (float, float), optional
        Slip angle range of the stage [rad].
    inclination_rad : float or array_like, optional
        Inclination angles of the stage [rad] (ISO, both sides: pass ``+c`` and ``-c``).
    policy : {"error", "warn"}
        ``"error"``: raise on the first check that fails (all failures named); ``"warn"``:
        return the messages.

    Returns
    -------
    tuple of str
        One message per value outside its range (empty when all are inside).

    Raises
    ------
    InputFileError
        ``policy="error"`` and a value outside its range, or an unknown policy.
    """
    import numpy as np

    if policy not in RANGE_POLICIES:
        raise InputFileError(f"tyre range policy = {policy!r}; expected one of {', '.join(RANGE_POLICIES)}")
    p = tyre.params
    out: list[str] = []

    def check(what, values, lo_key, hi_key, unit):
        arr = np.atleast_1d(np.asarray(values, dtype=float))
        lo, hi = p[lo_key], p[hi_key]
        low, high = float(arr.min()), float(arr.max())
        if low < lo or high > hi:
            bad = low if low < lo else high
            out.append(
                f"{tyre.name}: {what} {bad:g} {unit} used by the stage lies outside "
                f"[{lo_key}, {hi_key}] = [{lo:g}, {hi:g}] {unit}"
                f"{' (defaulted)' if lo_key in tyre.defaulted or hi_key in tyre.defaulted else ''}; "
                f"MF5.2 would be clipped or extrapolated there"
            )

    check("wheel load", loads_n, "FZMIN", "FZMAX", "N")
    if kappa_range is not None:
        check("longitudinal slip", kappa_range, "KPUMIN", "KPUMAX", "")
    if alpha_range_rad is not None:
        check("slip angle", alpha_range_rad, "ALPMIN", "ALPMAX", "rad")
    if inclination_rad is not None:
        check("inclination angle", inclination_rad, "CAMMIN", "CAMMAX", "rad")
    if out and policy == "error":
        raise InputFileError(
            "; ".join(out) + ". Widen the stage's range, fix the file, or set the "
            'tyre stage\'s out_of_range = "warn" to accept it',
            tyre.source,
        )
    return tuple(out)
