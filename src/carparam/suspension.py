"""Suspension stage: motion-ratio tables, polynomial MR fits, the CSV route and the stage function.

Motion ratios follow the thesis (chapter 6, virtual work), with MR = wheel travel over element
travel: corner damper ``dz_w/ds``, torsion bar ``dz_w/dtheta_rocker`` [m/rad], heave elements
``2 dz_avg/ds``, anti-roll bar ``t dtheta_car/dtheta_arb`` [m/rad] with
``theta_car = (z_L - z_R)/(y_L - y_R)``. Element displacements are counted positive in compression.

A sweep table (one per axle) is a pandas DataFrame with the semantic columns of
:data:`SEMANTIC_COLUMNS` in SI units, from either source:

- a sweep FMU (the reference car's or a user's): the sweep set of :func:`sweep_cases` (from a
  :class:`SweepSpec`, i.e. the ranges in ``[options.suspension]``) run by :func:`run_sweep` through
  :func:`carparam.fmu.run_batch` with an experiment mapping (``[inputs]`` and ``[signals]``:
  semantic names -> FMU variables), or any table mapped with a ``{semantic_name: column}`` dict
  (:func:`select_columns`);
- CSV files exported from the user's own batch runs (thesis: Dymola scripts), read by
  :func:`read_suspension_csv` with a mapping of column names and units (``docs/suspension-csv.md``).

Fits (thesis 6.3): corner elements a cubic in the wheel's travel (rows at one opposite-wheel
position and zero steer); heave elements a cubic surface in (z_avg, steer) at the front, a cubic in
z_avg at the rear (rows at parallel travel only); ARB a full quadratic in (dz, z_avg, steer) at the
front, in (dz, z_avg) at the rear.
"""

from __future__ import annotations

import itertools
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from carparam.errors import InputFileError, StageError

__all__ = [
    "DEFAULTS", "SEMANTIC_COLUMNS", "FMU_COLUMNS", "PolynomialFit", "SuspensionStageResult",
    "polynomial_basis", "fit_polynomial", "select_columns", "read_suspension_csv", "parse_csv_mapping",
    "read_csv_mapping", "fit_axle", "compute_suspension_parameters", "plot_suspension_fits",
    "SWEEP_DEFAULTS", "EXPERIMENTS", "SWEEP_INPUTS", "SweepSpec", "SweepCase", "sweep_cases", "sweep_inputs",
    "sweep_start_values", "sweep_table", "run_sweep",
]

#: Options of the suspension stage (one place).
DEFAULTS = {
    "opposite_wheel_m": 0.0,       # opposite-wheel travel of the corner rows [m]
    "position_tol_m": 5e-4,        # tolerance selecting the corner rows' opposite travel [m]
    "parallel_tol_m": 5e-4,        # |z_left - z_right| below which a row is parallel travel [m]
    "steer_zero_tol": 1e-6,        # |steer| below which a row is at zero steer [m or rad]
    "corner_degree": 3,
    "heave_degree": 3,
    "arb_degree": 2,
    "arb_min_dz_m": 1e-3,          # rows with |dz| below this are left out of the ARB fit [m]
}

#: Semantic columns of a sweep table: name -> (kind, SI unit, description).
SEMANTIC_COLUMNS = {
    "z_left": ("length", "m", "left wheel-centre travel, positive in bump"),
    "z_right": ("length", "m", "right wheel-centre travel, positive in bump"),
    "steer": ("steer", "m or rad", "rack travel [m] or steering angle [rad] (front only)"),
    "mr_corner_damper": ("ratio", "1", "left corner damper MR dz_w/ds"),
    "mr_torsion_bar": ("ratio_per_angle", "m/rad", "left torsion bar MR dz_w/dtheta_rocker"),
    "mr_heave_spring": ("ratio", "1", "heave spring MR 2 dz_avg/ds"),
    "mr_heave_damper": ("ratio", "1", "heave damper MR 2 dz_avg/ds"),
    "mr_arb": ("ratio_per_angle", "m/rad", "ARB MR t dtheta_car/dtheta_arb"),
}

#: Default mapping of semantic names to the reference sweep FMU's variables.
FMU_COLUMNS = {
    "z_left": "z_wheel_left", "z_right": "z_wheel_right", "steer": "rack_travel_used",
    "mr_corner_damper": "mr_damper_left", "mr_torsion_bar": "mr_torsion_left",
    "mr_heave_spring": "mr_heave_spring", "mr_heave_damper": "mr_heave_damper", "mr_arb": "mr_arb",
}

# unit -> (factor to SI, kind); the CSV route accepts these
_UNITS = {
    "length": {"m": 1.0, "mm": 1e-3},
    "steer": {"m": 1.0, "mm": 1e-3, "rad": 1.0, "deg": math.pi / 180.0},
    "ratio": {"1": 1.0, "-": 1.0, "m/m": 1.0, "mm/mm": 1.0},
    "ratio_per_angle": {"m/rad": 1.0, "mm/rad": 1e-3, "mm/deg": 180.0 / math.pi * 1e-3,
                        "m/deg": 180.0 / math.pi},
}
_STEER_SI = {"m": "m", "mm": "m", "rad": "rad", "deg": "rad"}

#: Elements: parameter suffix -> (semantic MR column, unit).
ELEMENTS = {
    "corner_damper": ("mr_corner_damper", "1"),
    "torsion_bar": ("mr_torsion_bar", "m/rad"),
    "heave_spring": ("mr_heave_spring", "1"),
    "heave_damper": ("mr_heave_damper", "1"),
    "arb": ("mr_arb", "m/rad"),
}


# ------------------------------------------------------------------------------ fitting
def polynomial_basis(variables: tuple[str, ...], degree: int) -> list[tuple[str, ...]]:
    """Monomials of total degree <= ``degree``, graded (thesis order): [(), (a,), (b,), (a, a), ...]."""
    out = []
    for d in range(degree + 1):
        out += list(itertools.combinations_with_replacement(variables, d))
    return out


def _term_name(mono: tuple[str, ...]) -> str:
    if not mono:
        return "1"
    parts = []
    for v in dict.fromkeys(mono):
        k = mono.count(v)
        parts.append(v if k == 1 else f"{v}^{k}")
    return "*".join(parts)


@dataclass(frozen=True)
class PolynomialFit:
    """A least-squares polynomial MR fit.

    Attributes
    ----------
    name : str
        Parameter name, e.g. ``heave_spring_front``.
    variables : tuple of str
        Input variables (``z``, ``z_avg``, ``dz``, ``steer``).
    basis : list of str
        The monomials, e.g. ``["1", "z", "z^2", "z^3"]``, in coefficient order.
    coefficients : numpy.ndarray
        One per basis term, SI units of MR over SI units of the monomial.
    unit : str
        Unit of the MR (``1`` or ``m/rad``).
    r2, rms, max_residual : float
        Coefficient of determination [-]; RMS and largest absolute residual [unit].
    range : dict
        ``{variable: [min, max]}`` of the rows fitted (the valid input range, SI).
    n_rows : int
        Rows used.
    variable_units : dict
        SI unit of each variable.
    """

    name: str
    variables: tuple
    basis: list
    coefficients: np.ndarray
    unit: str
    r2: float
    rms: float
    max_residual: float
    range: dict
    n_rows: int
    variable_units: dict = field(default_factory=dict)
    monomials: tuple = ()

    def evaluate(self, **values) -> np.ndarray:
        """MR at the given variable values (arrays broadcast) [unit]."""
        missing = [v for v in self.variables if v not in values]
        if missing:
            raise TypeError(f"{self.name}: missing variable(s) {missing}; expected {list(self.variables)}")
        arrs = {v: np.asarray(values[v], float) for v in self.variables}
        out = 0.0
        for c, mono in zip(self.coefficients, self.monomials):
            term = np.ones(np.broadcast(*arrs.values()).shape)
            for v in mono:
                term = term * arrs[v]
            out = out + c * term
        return np.asarray(out)

    def as_parameter(self) -> dict:
        """The published entry: value, unit, basis, r2, rms, max_residual, range."""
        return {"value": [float(c) for c in self.coefficients], "unit": self.unit, "basis": list(self.basis),
                "variables": {v: self.variable_units.get(v, "") for v in self.variables},
                "r2": float(self.r2), "rms": float(self.rms), "max_residual": float(self.max_residual),
                "range": {k: [float(a), float(b)] for k, (a, b) in self.range.items()}, "n_rows": self.n_rows}


def fit_polynomial(name: str, data: dict, response: np.ndarray, degree: int, *, unit: str = "1",
                   variable_units: dict | None = None) -> PolynomialFit:
    """Least-squares fit of a full polynomial of total degree ``degree`` in ``data``'s variables.

    Parameters
    ----------
    name : str
        Name used in messages and in the result.
    data : dict of str -> array
        Input variables (SI), in basis order.
    response : array
        The MR values [unit].
    degree : int
        Total degree (3: cubic, 2: quadratic).

    Raises
    ------
    StageError
        Fewer rows than basis terms, rank-deficient data (too few distinct values of a variable),
        or non-finite values.
    """
    variables = tuple(data)
    y = np.asarray(response, float).ravel()
    X = {v: np.asarray(data[v], float).ravel() for v in variables}
    monos = polynomial_basis(variables, degree)
    n = len(y)
    if n < len(monos):
        raise StageError(f"{name}: {n} rows; expected at least {len(monos)} for a degree-{degree} polynomial in "
                         f"({', '.join(variables)})")
    bad = ~np.isfinite(y)
    for v in variables:
        bad |= ~np.isfinite(X[v])
    if bad.any():
        raise StageError(f"{name}: {int(bad.sum())} rows with non-finite values; expected finite MRs and inputs")
    scale = {v: (np.max(np.abs(X[v])) or 1.0) for v in variables}
    A = np.column_stack([np.prod([X[v] / scale[v] for v in m], axis=0) if m else np.ones(n) for m in monos])
    coef_s, _, rank, _ = np.linalg.lstsq(A, y, rcond=None)
    if rank < len(monos):
        distinct = {v: len(np.unique(np.round(X[v], 9))) for v in variables}
        raise StageError(f"{name}: the rows do not determine a degree-{degree} polynomial (rank {rank} of "
                         f"{len(monos)}; distinct values {distinct}); expected at least {degree + 1} distinct "
                         "values of each variable")
    coef = np.array([c / np.prod([scale[v] for v in m]) if m else c for c, m in zip(coef_s, monos)])
    res = y - A @ coef_s
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res ** 2)) / ss_tot if ss_tot > 0 else 1.0
    return PolynomialFit(name=name, variables=variables, basis=[_term_name(m) for m in monos], coefficients=coef,
                         unit=unit, r2=r2, rms=float(np.sqrt(np.mean(res ** 2))),
                         max_residual=float(np.max(np.abs(res))),
                         range={v: (float(X[v].min()), float(X[v].max())) for v in variables}, n_rows=n,
                         variable_units=dict(variable_units or {}), monomials=tuple(monos))


# ------------------------------------------------------------------------ table sources
def select_columns(table, columns: dict | None = None, *, source: str = "table"):
    """Rename a table's columns to the semantic names of :data:`SEMANTIC_COLUMNS`.

    Parameters
    ----------
    table : pandas.DataFrame
        A sweep table (e.g. from the sweep FMU), SI units.
    columns : dict, optional
        ``{semantic_name: column}``; default :data:`FMU_COLUMNS` for names absent from the table.
    source : str
        Name used in messages.

    Raises
    ------
    StageError
        A mapped column is missing (lists the closest names).
    """
    import difflib

    import pandas as pd

    columns = dict(columns or {})
    unknown = set(columns) - set(SEMANTIC_COLUMNS)
    if unknown:
        raise StageError(f"{source}: unknown semantic name(s) {sorted(unknown)}; expected some of "
                         f"{sorted(SEMANTIC_COLUMNS)}")
    out = {}
    for sem in SEMANTIC_COLUMNS:
        col = columns.get(sem)
        if col is None:
            col = sem if sem in table.columns else FMU_COLUMNS[sem]
        if col in table.columns:
            out[sem] = table[col].to_numpy(dtype=float)
        elif sem in columns:
            close = difflib.get_close_matches(col, list(map(str, table.columns)), n=3)
            raise StageError(f"{source}: column {col!r} (for {sem}) missing; closest: {close}")
    keep = [c for c in ("experiment", "case") if c in table.columns]
    df = pd.DataFrame(out)
    for c in keep:
        df[c] = table[c].to_numpy()
    df.attrs.update(getattr(table, "attrs", {}))
    return df


def parse_csv_mapping(doc: dict, path=None) -> dict:
    """Validate a CSV mapping ``{semantic: {"column": str, "unit": str}}`` (or a TOML ``[columns]`` doc)."""
    import difflib

    def near(word, choices):
        m = difflib.get_close_matches(str(word), sorted(choices), n=3, cutoff=0.6)
        return f"; closest: {', '.join(m)}" if m else ""

    if "columns" in doc:
        extra = [k for k in doc if k != "columns"]
        if extra:
            raise InputFileError(f"unknown table or key {extra[0]!r} beside [columns]; a CSV mapping holds only "
                                 "[columns]", path)
    cols = doc.get("columns", doc)
    out = {}
    for sem, spec in cols.items():
        if sem not in SEMANTIC_COLUMNS:
            raise InputFileError(f"[columns] {sem}: unknown semantic name{near(sem, SEMANTIC_COLUMNS)}; expected one of "
                                 f"{sorted(SEMANTIC_COLUMNS)}", path)
        if isinstance(spec, str):
            spec = {"column": spec}
        if not isinstance(spec, dict):
            raise InputFileError(f"[columns] {sem} = {spec!r}; expected {{ column = \"...\", unit = \"...\" }}", path)
        bad = [k for k in spec if k not in ("column", "unit")]
        if bad:
            raise InputFileError(f"[columns] {sem}: unknown key {bad[0]!r}{near(bad[0], ('column', 'unit'))}; "
                                 "expected column and unit", path)
        kind = SEMANTIC_COLUMNS[sem][0]
        unit = str(spec.get("unit", "1" if kind == "ratio" else ""))
        if unit not in _UNITS[kind]:
            raise InputFileError(f"[columns] {sem}: unit {unit!r}; expected one of {sorted(_UNITS[kind])}", path)
        if "column" not in spec:
            raise InputFileError(f"[columns] {sem}: no 'column'; expected the CSV header name", path)
        out[sem] = {"column": str(spec["column"]), "unit": unit}
    return out


def read_csv_mapping(path: str | os.PathLike) -> dict:
    """Read a TOML CSV mapping (``[columns] z_left = {column = "...", unit = "mm"}``)."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"not valid TOML: {exc}", p) from None
    return parse_csv_mapping(doc, p)


def _split_header(name: str) -> tuple[str, str | None]:
    name = name.strip()
    if name.endswith("]") and "[" in name:
        i = name.rindex("[")
        return name[:i].strip(), name[i + 1:-1].strip()
    return name, None


def read_suspension_csv(path: str | os.PathLike, mapping: dict | str | os.PathLike, *,
                        required=("z_left", "z_right")):
    """Read one sweep-result CSV into a semantic table in SI units.

    Header names may carry their unit in brackets (``z_L [mm]``); it must then match the mapping's
    unit. See ``docs/suspension-csv.md``.

    Parameters
    ----------
    path : path
        The CSV (comma separated, one header row).
    mapping : dict or path
        ``{semantic: {"column": name, "unit": unit}}`` or a TOML file of that shape.
    required : sequence of str
        Semantic columns that must be mapped.

    Raises
    ------
    InputFileError
        Missing column, unit mismatch, non-numeric value, duplicated header, no data rows, a row
        of another width (decimal commas) (names the file, line, column, value seen and expected;
        :mod:`carparam.csvfile`).
    """
    import pandas as pd

    p = Path(path)
    if not isinstance(mapping, dict):
        mapping = read_csv_mapping(mapping)
    else:
        mapping = parse_csv_mapping(mapping)
    for sem in required:
        if sem not in mapping:
            raise InputFileError(f"mapping has no {sem!r}; expected a column for it", p)
    from carparam.csvfile import numeric_column, read_csv_table

    raw = read_csv_table(p, what="suspension CSV")
    headers = {}
    for h in raw.columns:
        base, unit = _split_header(str(h))
        if base in headers:
            raise InputFileError(f"suspension CSV: headers {headers[base][0]!r} and {h!r} name the same column "
                                 f"{base!r}; expected unique column names", p, 1)
        headers[base] = (h, unit)
    out, steer_unit = {}, None
    for sem, spec in mapping.items():
        base, unit_in_name = _split_header(spec["column"])
        if base not in headers:
            import difflib

            close = difflib.get_close_matches(base, list(headers), n=3)
            raise InputFileError(f"column {spec['column']!r} (for {sem}) missing; closest: {close}", p, 1)
        h, unit_seen = headers[base]
        unit_seen = unit_seen if unit_seen is not None else unit_in_name
        if unit_seen is not None and unit_seen != spec["unit"]:
            raise InputFileError(f"column {base!r} (for {sem}): unit {unit_seen!r} seen; expected "
                                 f"{spec['unit']!r} (the mapping's unit)", p, 1)
        values = numeric_column(raw, h, what="suspension CSV", label=base, context=f" (for {sem})")
        kind = SEMANTIC_COLUMNS[sem][0]
        out[sem] = values * _UNITS[kind][spec["unit"]]
        if sem == "steer":
            steer_unit = _STEER_SI[spec["unit"]]
    df = pd.DataFrame(out)
    df.attrs["source"] = str(p)
    df.attrs["steer_unit"] = steer_unit
    return df


# ----------------------------------------------------------------------- sweep set (FMU route)
#: Defaults of the sweep experiments (one place); ``SweepSpec`` fields without a value here are required.
SWEEP_DEFAULTS = {
    "steer_min": 0.0,            # smallest held steer [m of rack travel or rad of steering angle]
    "steer_max": 0.0,            # largest held steer [m or rad]
    "steer_steps": 1,            # discrete steer values (1: the mid value only)
    "opposite_steps": 5,         # discrete opposite-wheel positions / average travels
    "ramp_points": 61,           # samples of one ramp
    "ramp_time_s": 1.0,          # duration of one ramp [s]
    "steer_unit": "m",           # "m": rack travel, "rad": steering angle
}

#: The sweep experiments (thesis 6.2), in case order within one steer value.
EXPERIMENTS = ("one_wheel", "parallel", "opposite")

#: Semantic inputs of a sweep FMU (``[inputs]`` of its mapping): name -> dimension(s) allowed.
SWEEP_INPUTS = {"z_left": ("length",), "z_right": ("length",), "steer": ("length", "angle")}

# [options.suspension] <axle> keys: base name -> (SweepSpec field, dimension)
_SPEC_QUANTITIES = {
    "wheel_travel_min": ("wheel_travel_min_m", "length"), "wheel_travel_max": ("wheel_travel_max_m", "length"),
    "rack_travel_min": ("steer_min", "length"), "rack_travel_max": ("steer_max", "length"),
    "steer_angle_min": ("steer_min", "angle"), "steer_angle_max": ("steer_max", "angle"),
}
_SPEC_PLAIN = {"steer_steps": int, "opposite_steps": int, "ramp_points": int, "ramp_time_s": float,
               "experiments": tuple}


@dataclass(frozen=True)
class SweepSpec:
    """Ranges of the suspension sweep experiments of one axle (the generic sweep set).

    Attributes
    ----------
    wheel_travel_min_m, wheel_travel_max_m : float
        Full rebound (< 0) and full bump (> 0) wheel-centre travel [m].
    steer_min, steer_max : float
        Range of the held steer [m of rack travel, or rad of steering angle: ``steer_unit``];
        0, 0 at a rear axle.
    steer_steps : int
        Discrete steer values over the range (1: the mid value).
    opposite_steps : int
        Discrete opposite-wheel positions (``one_wheel``) and average travels (``opposite``).
    ramp_points : int
        Samples along one ramp.
    ramp_time_s : float
        Duration of one ramp [s].
    steer_unit : str
        ``m`` (rack travel) or ``rad`` (steering angle).
    experiments : tuple of str
        Subset of :data:`EXPERIMENTS`.

    Raises
    ------
    InputFileError
        A range that does not contain the design position, a count below 1, an unknown experiment.
    """

    wheel_travel_min_m: float
    wheel_travel_max_m: float
    steer_min: float = SWEEP_DEFAULTS["steer_min"]
    steer_max: float = SWEEP_DEFAULTS["steer_max"]
    steer_steps: int = SWEEP_DEFAULTS["steer_steps"]
    opposite_steps: int = SWEEP_DEFAULTS["opposite_steps"]
    ramp_points: int = SWEEP_DEFAULTS["ramp_points"]
    ramp_time_s: float = SWEEP_DEFAULTS["ramp_time_s"]
    steer_unit: str = SWEEP_DEFAULTS["steer_unit"]
    experiments: tuple = EXPERIMENTS

    def __post_init__(self):
        object.__setattr__(self, "experiments", tuple(self.experiments))
        if not self.wheel_travel_min_m < 0.0 < self.wheel_travel_max_m:
            raise InputFileError(f"sweep wheel travel [{self.wheel_travel_min_m * 1e3:g}, "
                                 f"{self.wheel_travel_max_m * 1e3:g}] mm; expected min < 0 < max")
        if self.steer_min > self.steer_max:
            raise InputFileError(f"sweep steer range [{self.steer_min:g}, {self.steer_max:g}] {self.steer_unit}; "
                                 "expected min <= max")
        for name in ("steer_steps", "opposite_steps"):
            if int(getattr(self, name)) < 1:
                raise InputFileError(f"sweep {name} = {getattr(self, name)}; expected >= 1")
        if int(self.ramp_points) < 2:
            raise InputFileError(f"sweep ramp_points = {self.ramp_points}; expected >= 2")
        if not self.ramp_time_s > 0.0:
            raise InputFileError(f"sweep ramp_time_s = {self.ramp_time_s}; expected > 0")
        if self.steer_unit not in ("m", "rad"):
            raise InputFileError(f"sweep steer_unit = {self.steer_unit!r}; expected 'm' (rack travel) or 'rad'")
        bad = [e for e in self.experiments if e not in EXPERIMENTS]
        if bad or not self.experiments:
            raise InputFileError(f"sweep experiments {list(self.experiments)}; expected a non-empty subset of "
                                 f"{list(EXPERIMENTS)}")

    @classmethod
    def from_options(cls, options: dict, *, where: str = "[options.suspension]") -> "SweepSpec":
        """A spec from ``car.toml`` options (one axle's table).

        Keys: ``wheel_travel_min_mm`` / ``wheel_travel_max_mm`` (or ``_m``; required), either
        ``rack_travel_min_mm`` / ``rack_travel_max_mm`` (``_m``) or ``steer_angle_min_deg`` /
        ``steer_angle_max_deg`` (``_rad``), ``steer_steps``, ``opposite_steps``, ``ramp_points``,
        ``ramp_time_s``, ``experiments``.

        Raises
        ------
        InputFileError
            An unknown key, a unit suffix of the wrong kind, a missing wheel travel, rack and steer
            angle mixed, or a bad value (the message starts with ``where``).
        """
        from carparam.units import UnitError, dimension, to_si

        values, kinds = {}, set()
        for key, value in dict(options).items():
            if key in _SPEC_PLAIN:
                conv = _SPEC_PLAIN[key]
                try:
                    values[key] = tuple(str(v) for v in value) if conv is tuple else conv(value)
                except (TypeError, ValueError):
                    raise InputFileError(f"{where} {key} = {value!r}; expected {conv.__name__}") from None
                continue
            base, _, unit = key.rpartition("_")
            if base not in _SPEC_QUANTITIES:
                allowed = [f"{b}_{'mm' if d == 'length' else 'deg'}" for b, (_, d) in _SPEC_QUANTITIES.items()]
                raise InputFileError(f"{where} {key}: unknown key; expected some of {allowed + list(_SPEC_PLAIN)}")
            fld, dim = _SPEC_QUANTITIES[base]
            try:
                ok = dimension(unit) == dim
            except UnitError:
                ok = False
            if not ok:
                raise InputFileError(f"{where} {key}: unit suffix {unit!r}; expected a {dim} unit "
                                     f"({'mm, m' if dim == 'length' else 'deg, rad'})")
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise InputFileError(f"{where} {key} = {value!r}; expected a number")
            if fld.startswith("steer"):
                kinds.add(dim)
            values[fld] = float(to_si(float(value), unit))
        if len(kinds) > 1:
            raise InputFileError(f"{where}: both rack_travel_* and steer_angle_* given; expected one of them")
        missing = [f for f in ("wheel_travel_min_m", "wheel_travel_max_m") if f not in values]
        if missing:
            raise InputFileError(f"{where}: {', '.join(m[:-2] + '_mm' for m in missing)} missing; expected the "
                                 "full rebound and full bump wheel travel")
        if kinds:
            values["steer_unit"] = "m" if kinds == {"length"} else "rad"
        try:
            return cls(**values)
        except InputFileError as exc:
            raise InputFileError(f"{where}: {exc}") from None

    def steer_values(self) -> np.ndarray:
        """Discrete held steer values [m or rad]."""
        if self.steer_steps == 1:
            return np.array([0.5 * (self.steer_min + self.steer_max)])
        return np.linspace(self.steer_min, self.steer_max, self.steer_steps)

    def opposite_values_m(self) -> np.ndarray:
        """Discrete opposite-wheel travels of the ``one_wheel`` runs [m]."""
        if self.opposite_steps == 1:
            return np.array([0.0])
        return np.linspace(self.wheel_travel_min_m, self.wheel_travel_max_m, self.opposite_steps)

    def average_values_m(self) -> np.ndarray:
        """Discrete average travels of the ``opposite`` runs (across half the range) [m]."""
        if self.opposite_steps == 1:
            return np.array([0.0])
        return np.linspace(0.5 * self.wheel_travel_min_m, 0.5 * self.wheel_travel_max_m, self.opposite_steps)


@dataclass(frozen=True)
class SweepCase:
    """One sweep run: experiment, held values and the wheel-travel time series.

    Attributes
    ----------
    experiment : str
        ``one_wheel``, ``parallel`` or ``opposite``.
    steer : float
        Steer held during the run [m of rack travel or rad].
    held_m : float
        Right-wheel travel (``one_wheel``) or average travel (``opposite``) held [m]; 0 for ``parallel``.
    time_s, z_left_m, z_right_m : numpy.ndarray
        Time [s] and wheel-centre travels [m] of the ramp.
    """

    experiment: str
    steer: float
    held_m: float
    time_s: np.ndarray
    z_left_m: np.ndarray
    z_right_m: np.ndarray

    @property
    def rack_m(self) -> float:
        """The held steer as rack travel [m] (reference car)."""
        return self.steer


def _smooth_ramp(n: int) -> np.ndarray:
    """0 -> 1 in n samples, cosine-smoothed (zero slope at both ends)."""
    s = np.linspace(0.0, 1.0, n)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def sweep_cases(spec: SweepSpec, *, experiments=None) -> list[SweepCase]:
    """The sweep set of an axle: steer values x (experiments x held wheel positions).

    For each steer value: ``one_wheel`` (left wheel ramped from full rebound to full bump by a
    cosine-smoothed ramp, right wheel held at each of :meth:`SweepSpec.opposite_values_m`),
    ``parallel`` (both wheels ramped together), ``opposite`` (the travel difference ramped at each
    of :meth:`SweepSpec.average_values_m`, both wheels inside the range).

    Parameters
    ----------
    spec : SweepSpec
        Ranges and counts.
    experiments : sequence of str, optional
        Subset of :data:`EXPERIMENTS` (default ``spec.experiments``).

    Returns
    -------
    list of SweepCase
        ``steer_steps * (opposite_steps + 1 + opposite_steps)`` runs with every experiment.
    """
    experiments = tuple(experiments or spec.experiments)
    bad = set(experiments) - set(EXPERIMENTS)
    if bad:
        raise InputFileError(f"experiments {sorted(bad)}; expected some of {', '.join(EXPERIMENTS)}")
    n = int(spec.ramp_points)
    t = np.linspace(0.0, float(spec.ramp_time_s), n)
    ramp = _smooth_ramp(n)
    zlo, zhi = spec.wheel_travel_min_m, spec.wheel_travel_max_m
    full = zlo + (zhi - zlo) * ramp
    cases = []
    for u in spec.steer_values():
        if "one_wheel" in experiments:
            for zo in spec.opposite_values_m():
                cases.append(SweepCase("one_wheel", float(u), float(zo), t, full, np.full(n, zo)))
        if "parallel" in experiments:
            cases.append(SweepCase("parallel", float(u), 0.0, t, full, full.copy()))
        if "opposite" in experiments:
            for za in spec.average_values_m():
                half = min(zhi - za, za - zlo)
                dz = -2 * half + 4 * half * ramp
                cases.append(SweepCase("opposite", float(u), float(za), t, za + 0.5 * dz, za - 0.5 * dz))
    return cases


def sweep_inputs(mapping) -> dict:
    """The ``[inputs]`` of a sweep mapping: ``{semantic: SignalMap}`` (``z_left``, ``z_right``, ``steer``).

    Parameters
    ----------
    mapping : carparam.fmu.ExperimentMapping
        Read with :func:`carparam.fmu.read_experiment_mapping`; ``[inputs]`` is in ``mapping.extra``.

    Raises
    ------
    InputFileError
        ``[inputs]`` missing or incomplete, an unknown semantic name, an entry without ``variable``,
        a unit of the wrong kind.
    """
    from carparam.fmu.mapping import SignalMap
    from carparam.units import UnitError, dimension

    raw = mapping.extra.get("inputs")
    if not isinstance(raw, dict):
        raise InputFileError("[inputs] missing; expected z_left, z_right (and steer at a steered axle) = "
                             "{ variable = \"<FMU input>\", unit = \"m\" }", mapping.path)
    out = {}
    for sem, entry in raw.items():
        if sem not in SWEEP_INPUTS:
            raise InputFileError(f"[inputs] {sem}: unknown semantic name; expected some of {list(SWEEP_INPUTS)}",
                                 mapping.path)
        if isinstance(entry, str):
            entry = {"variable": entry}
        if not isinstance(entry, dict) or not isinstance(entry.get("variable"), str):
            raise InputFileError(f"[inputs] {sem} = {entry!r}; expected {{ variable = \"...\", unit = \"...\" }}",
                                 mapping.path)
        unit = str(entry.get("unit", "m"))
        try:
            dim = dimension(unit)
        except UnitError as exc:
            raise InputFileError(f"[inputs] {sem}: {exc}", mapping.path) from None
        if dim not in SWEEP_INPUTS[sem]:
            raise InputFileError(f"[inputs] {sem}: unit {unit!r} ({dim}); expected a {' or '.join(SWEEP_INPUTS[sem])}"
                                 " unit", mapping.path)
        out[sem] = SignalMap(sem, entry["variable"], unit)
    for sem in ("z_left", "z_right"):
        if sem not in out:
            raise InputFileError(f"[inputs] {sem} missing; expected the FMU input of the "
                                 f"{sem.split('_')[1]} wheel-centre travel", mapping.path)
    return out


def sweep_start_values(mapping, *, vehicle=None, tyres: dict | None = None, options: dict | None = None) -> dict:
    """FMU start values of a sweep mapping's ``[parameters]`` (``{}`` when it has none).

    ``vehicle`` / ``tyres`` are needed only for ``vehicle:`` / ``tir.*:`` sources (see
    :func:`carparam.sources.make_resolver`); the values are in the FMU's units.
    """
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.sources import make_resolver

    if isinstance(mapping, (str, os.PathLike)):
        mapping = read_experiment_mapping(mapping)
    return mapping.start_values(make_resolver(vehicle, tyres, options, mapping.path))


def sweep_table(cases: list[SweepCase], data: list[dict], *, key_columns=("z_left", "z_right", "steer")):
    """One tidy table of a sweep set: ``case``, ``experiment``, ``steer_held``, ``held_m``, then the data.

    Parameters
    ----------
    cases : list of SweepCase
        The runs, in order.
    data : list of dict
        Per run ``{column: array}`` (SI), equal lengths within a run.
    key_columns : sequence of str
        Columns whose repetition marks a repeated sample (a co-simulation runner records the
        initial pose twice, and the held last sample): a row equal to the previous one in all of
        those present is dropped.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    frames = []
    for k, (case, cols) in enumerate(zip(cases, data)):
        df = pd.DataFrame({n: np.asarray(v, float) for n, v in cols.items()})
        keys = [c for c in key_columns if c in df.columns]
        if keys and len(df) > 1:
            zz = df[keys].to_numpy()
            keep = np.ones(len(df), bool)
            keep[1:] = np.any(np.abs(np.diff(zz, axis=0)) > 1e-15, axis=1)
            df = df[keep]
        df.insert(0, "held_m", case.held_m)
        df.insert(0, "steer_held", case.steer)
        df.insert(0, "experiment", case.experiment)
        df.insert(0, "case", k)
        frames.append(df)
    if not frames:
        raise StageError("sweep table: no runs; expected at least one sweep case")
    return pd.concat(frames, ignore_index=True)


def run_sweep(fmu_path: str | os.PathLike, cases: list[SweepCase], mapping, *, start_values: dict | None = None,
              n_jobs: int = 1, chunk_size: int | None = None, dask_address: str | None = None,
              chunk_cache: str | os.PathLike | None = None, progress=None,
              key_columns=("z_left", "z_right", "steer")):
    """Run a sweep set on a sweep FMU with :func:`carparam.fmu.run_batch`; one tidy table (SI).

    Parameters
    ----------
    fmu_path : path
        The FMU: inputs wheel travels (and steer), outputs wheel travels, element displacements, MRs.
    cases : list of SweepCase
        From :func:`sweep_cases`.
    mapping : ExperimentMapping or path
        ``[inputs]`` (semantic ``z_left``, ``z_right``, ``steer`` -> FMU inputs, :func:`sweep_inputs`),
        ``[signals]`` (semantic -> FMU variables recorded: :data:`SEMANTIC_COLUMNS` names and any
        others, e.g. element displacements), ``[experiment] step_size`` (default: the ramp's
        sample interval), ``[parameters]``.
    start_values : dict, optional
        FMU start values (default: the mapping's ``[parameters]`` that need no vehicle,
        :func:`sweep_start_values`).
    n_jobs, chunk_size, dask_address, chunk_cache, progress
        Passed to :func:`carparam.fmu.run_batch`.
    key_columns : sequence of str
        See :func:`sweep_table`.

    Returns
    -------
    pandas.DataFrame
        ``case``, ``experiment``, ``steer_held``, ``held_m`` and one column per signal
        (semantic names, SI); ``steer`` filled with the held value when the mapping has a steer
        input but no steer signal. ``attrs["steer_unit"]`` is ``m`` or ``rad`` (from the steer input).

    Raises
    ------
    InputFileError
        Incomplete ``[inputs]`` / ``[signals]``, or steer values but no steer input.
    FmuError
        Missing FMU variables, failed runs.
    """
    from carparam.fmu import BatchCase, run_batch
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.units import dimension, from_si

    if isinstance(mapping, (str, os.PathLike)):
        mapping = read_experiment_mapping(mapping)
    inputs = sweep_inputs(mapping)
    for sem in key_columns:
        if sem != "steer" and sem not in mapping.signals:
            raise InputFileError(f"[signals] {sem} missing; expected the FMU variable of the solved {sem} "
                                 "(the input variable itself if the FMU has no such output)", mapping.path)
    cases = list(cases)
    if not cases:
        raise StageError("run_sweep: no cases; expected the list of sweep_cases(spec)")
    if "steer" not in inputs and any(c.steer != 0.0 for c in cases):
        raise InputFileError("[inputs] steer missing but the sweep holds steer values "
                             f"{sorted({c.steer for c in cases})}; expected the FMU input of the rack travel or "
                             "steering angle", mapping.path)
    if start_values is None:
        start_values = sweep_start_values(mapping)
    names = list(inputs)
    dtype = [("time", float)] + [(inputs[n].variable, float) for n in names]
    batch = []
    for c in cases:
        series = {"z_left": c.z_left_m, "z_right": c.z_right_m, "steer": np.full(len(c.time_s), c.steer)}
        dt = float(c.time_s[1] - c.time_s[0])
        inp = np.empty(len(c.time_s) + 1, dtype=dtype)
        inp["time"][:-1] = c.time_s
        inp["time"][-1] = c.time_s[-1] + dt           # one held sample: the last ramp point is recorded
        for n in names:
            v = np.asarray(from_si(np.asarray(series[n], float), inputs[n].unit), float)
            inp[inputs[n].variable][:-1] = v
            inp[inputs[n].variable][-1] = v[-1]
        batch.append(BatchCase(start_values=dict(start_values) or None, inputs=inp, stop_time=float(inp["time"][-1])))
    step = mapping.step_size or float(cases[0].time_s[1] - cases[0].time_s[0])
    res = run_batch(fmu_path, batch, output=mapping.output_variables(), n_jobs=n_jobs, chunk_size=chunk_size,
                    dask_address=dask_address, chunk_cache=chunk_cache, progress=progress, step_size=step)
    data = []
    for c, r in zip(cases, res):
        sig = mapping.to_semantic(r)
        sig.pop("time")          # the runner's communication time (may lead the pose by a step): not kept
        if "steer" in inputs and "steer" not in sig:
            sig["steer"] = np.full(len(r), c.steer)
        data.append(sig)
    table = sweep_table(cases, data, key_columns=key_columns)
    if "steer" in inputs:
        table.attrs["steer_unit"] = "m" if dimension(inputs["steer"].unit) == "length" else "rad"
    return table


# --------------------------------------------------------------------------- stage
@dataclass(frozen=True)
class SuspensionStageResult:
    """Outputs of the suspension stage.

    Attributes
    ----------
    parameters : dict
        One entry per element and axle (``corner_damper_front`` ... ``arb_rear``), each
        ``{"value": [coefficients], "unit", "basis", "r2", "rms", "max_residual", "range", ...}``.
    fits : dict of str -> PolynomialFit
        The same fits as objects (``evaluate``).
    tables : dict of str -> pandas.DataFrame
        The semantic tables used, per axle.
    """

    parameters: dict
    fits: dict
    tables: dict


def _as_table(table, name: str, opts: dict):
    import pandas as pd

    if isinstance(table, pd.DataFrame):
        return select_columns(table, _per_axle(opts.get("columns") or {}, name), source=f"{name} table")
    raise StageError(f"{name} table: {type(table).__name__}; expected a pandas DataFrame (a CSV is read with "
                     "read_suspension_csv first)")


def _per_axle(value, axle: str):
    """``{"front": x, "rear": y}`` -> the axle's entry; anything else is shared by both axles."""
    if isinstance(value, dict) and value and set(value) <= {"front", "rear"}:
        return value.get(axle, {})
    return value


def _steer_unit(df, opts):
    return opts.get("steer_unit") or df.attrs.get("steer_unit") or "m"


def fit_axle(table, axle: str, *, steer: bool, options: dict | None = None) -> dict:
    """Fit every element MR of one axle from its semantic table; ``{parameter_name: PolynomialFit}``.

    Raises
    ------
    StageError
        A needed column is missing or too few rows for a fit.
    """
    opts = {**DEFAULTS, **(options or {})}
    for c in ("z_left", "z_right") + (("steer",) if steer else ()):
        if c not in table.columns:
            raise StageError(f"{axle} table: column {c!r} missing; expected {c} ({SEMANTIC_COLUMNS[c][2]})")
    zl, zr = table["z_left"].to_numpy(float), table["z_right"].to_numpy(float)
    st = table["steer"].to_numpy(float) if steer else np.zeros(len(table))
    su = _steer_unit(table, opts)
    units = {"z": "m", "z_avg": "m", "dz": "m", "steer": su}
    fits = {}

    def mr(col):
        if col not in table.columns:
            raise StageError(f"{axle} table: column {col!r} missing; expected {SEMANTIC_COLUMNS[col][2]}")
        return table[col].to_numpy(float)

    corner = (np.abs(zr - opts["opposite_wheel_m"]) <= opts["position_tol_m"]) & (np.abs(st) <= opts["steer_zero_tol"])
    parallel = np.abs(zl - zr) <= opts["parallel_tol_m"]
    za = 0.5 * (zl + zr)
    dz = zl - zr
    for elem, (col, unit) in ELEMENTS.items():
        if col not in table.columns:
            continue
        name = f"{elem}_{axle}"
        y = mr(col)
        if elem in ("corner_damper", "torsion_bar"):
            m = corner
            data = {"z": zl[m]}
            deg = opts["corner_degree"]
            what = f"rows at opposite-wheel travel {opts['opposite_wheel_m'] * 1e3:g} mm and zero steer"
        elif elem in ("heave_spring", "heave_damper"):
            m = parallel
            data = {"z_avg": za[m]} | ({"steer": st[m]} if steer else {})
            deg = opts["heave_degree"]
            what = "rows at parallel travel"
        else:
            m = np.abs(dz) >= opts["arb_min_dz_m"]
            data = {"dz": dz[m], "z_avg": za[m]} | ({"steer": st[m]} if steer else {})
            deg = opts["arb_degree"]
            what = "rows with a travel difference"
        try:
            fits[name] = fit_polynomial(name, data, y[m], deg, unit=unit,
                                        variable_units={v: units[v] for v in data})
        except StageError as exc:
            raise StageError(f"{exc} ({what}: {int(m.sum())} of {len(m)})") from None
    return fits


def compute_suspension_parameters(front_table, rear_table, *, options: dict | None = None) -> SuspensionStageResult:
    """Fit the suspension MR polynomials of both axles.

    Parameters
    ----------
    front_table, rear_table : pandas.DataFrame
        Sweep tables: the FMU route's (columns mapped by ``options["columns"]``, default
        :data:`FMU_COLUMNS`) or a user's CSV read by :func:`read_suspension_csv` (semantic columns).
    options : dict, optional
        Overrides of :data:`DEFAULTS`, plus ``columns``, ``steer_unit``.

    Returns
    -------
    SuspensionStageResult
        ``parameters`` with ``corner_damper_front``, ``torsion_bar_front``, ``heave_spring_front``,
        ``heave_damper_front``, ``arb_front`` and the same for ``_rear``.

    Raises
    ------
    StageError, InputFileError
        Missing columns, wrong units, too few rows.
    """
    opts = dict(options or {})
    unknown = set(opts) - set(DEFAULTS) - {"columns", "steer_unit"}
    if unknown:
        raise TypeError(f"unknown suspension option(s) {sorted(unknown)}")
    fit_opts = {k: v for k, v in opts.items() if k in DEFAULTS}
    tables, fits = {}, {}
    for axle, table, steer in (("front", front_table, True), ("rear", rear_table, False)):
        df = _as_table(table, axle, opts)
        if "steer_unit" in opts:
            df.attrs["steer_unit"] = opts["steer_unit"]
        tables[axle] = df
        fits.update(fit_axle(df, axle, steer=steer, options=fit_opts))
    return SuspensionStageResult({k: f.as_parameter() for k, f in fits.items()}, fits, tables)


# --------------------------------------------------------------------------- plots
def plot_suspension_fits(result: SuspensionStageResult, out_dir: str | os.PathLike, *,
                         options: dict | None = None) -> list[Path]:
    """One PNG per fitted element: MR data and fit (curves), or contour plots of surfaces.

    Returns
    -------
    list of pathlib.Path
        The files written (``<parameter>.png``).
    """
    from carparam.figures import new_figure, save_figure

    opts = {**DEFAULTS, **(options or {})}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fit in result.fits.items():
        elem, axle = name.rsplit("_", 1)
        df = result.tables[axle]
        col = ELEMENTS[elem][0]
        zl, zr = df["z_left"].to_numpy(float), df["z_right"].to_numpy(float)
        data = {"z": zl, "z_avg": 0.5 * (zl + zr), "dz": zl - zr,
                "steer": df["steer"].to_numpy(float) if "steer" in df else np.zeros(len(df))}
        y = df[col].to_numpy(float)
        fig = new_figure(figsize=(6, 4.5))
        ax = fig.subplots()
        v = fit.variables
        if len(v) == 1:
            lo, hi = fit.range[v[0]]
            x = data[v[0]]
            sel = (x >= lo) & (x <= hi)
            if v[0] == "z":
                sel &= np.abs(zr - opts["opposite_wheel_m"]) <= opts["position_tol_m"]
            else:
                sel &= np.abs(zl - zr) <= opts["parallel_tol_m"]
            xs = np.linspace(lo, hi, 200)
            ax.plot(x[sel] * 1e3, y[sel], "o", ms=3, label="data")
            ax.plot(xs * 1e3, fit.evaluate(**{v[0]: xs}), "-", label="cubic fit")
            ax.set_xlabel(f"{v[0]} [mm]")
            ax.set_ylabel(f"MR [{fit.unit}]")
            ax.legend()
        else:
            a, b = v[0], v[-1]
            ga = np.linspace(*fit.range[a], 60)
            gb = np.linspace(*fit.range[b], 60)
            A, B = np.meshgrid(ga, gb)
            kw = {a: A, b: B}
            for other in v[1:-1]:
                kw[other] = np.zeros_like(A)
            cs = ax.contourf(A * 1e3, B * (1e3 if fit.variable_units.get(b) == "m" else 1.0), fit.evaluate(**kw),
                             levels=20)
            fig.colorbar(cs, ax=ax, label=f"MR fit [{fit.unit}]")
            ax.scatter(data[a] * 1e3, data[b] * (1e3 if fit.variable_units.get(b) == "m" else 1.0), s=2, c="k",
                       alpha=0.3, label="data points")
            ax.set_xlabel(f"{a} [mm]")
            ax.set_ylabel(f"{b} [{'mm' if fit.variable_units.get(b) == 'm' else fit.variable_units.get(b)}]")
            if len(v) == 3:
                ax.set_title(f"{name} ({', '.join(v[1:-1])} = 0)", fontsize=9)
        ax.set_title((ax.get_title() + "\n" if ax.get_title() else "")
                     + f"{name}: R2 {fit.r2:.5f}, RMS {fit.rms:.2g} {fit.unit}", fontsize=9)
        fig.tight_layout()
        p = out / f"{name}.png"
        paths.append(save_figure(fig, p, dpi=90))
    return paths
