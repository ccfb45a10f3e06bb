"""Element recipes as data (:class:`ElementSpec`) and the motion-ratio fits of both axles.

Fits (thesis 6.3): corner elements a cubic in the wheel's travel (rows at one opposite-wheel
position and zero steer); heave elements a cubic surface in (z_avg, steer) at the front, a cubic in
z_avg at the rear (rows at parallel travel only); ARB a full quadratic in (dz, z_avg, steer) at the
front, in (dz, z_avg) at the rear.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from carparam.errors import StageError
from carparam.suspension.fits import fit_polynomial
from carparam.suspension.tables import SEMANTIC_COLUMNS, select_columns

__all__ = [
    "DEFAULTS",
    "ElementSpec",
    "ELEMENTS",
    "ELEMENT_BY_NAME",
    "ROWS",
    "SuspensionStageResult",
    "fit_axle",
    "compute_suspension_parameters",
]

#: Options of the suspension fits (one place).
DEFAULTS: dict[str, Any] = {
    "opposite_wheel_m": 0.0,  # opposite-wheel travel of the corner rows [m]
    "position_tol_m": 5e-4,  # tolerance selecting the corner rows' opposite travel [m]
    "parallel_tol_m": 5e-4,  # |z_left - z_right| below which a row is parallel travel [m]
    "steer_zero_tol": 1e-6,  # |steer| below which a row is at zero steer [m or rad]
    "corner_degree": 3,
    "heave_degree": 3,
    "arb_degree": 2,
    "arb_min_dz_m": 1e-3,  # rows with |dz| below this are left out of the ARB fit [m]
}


@dataclass(frozen=True)
class ElementSpec:
    """The fit recipe of one suspension element.

    Attributes
    ----------
    name : str
        Parameter stem (``corner_damper``); the published key is ``<name>_<axle>``.
    mr_column : str
        Semantic MR column of the sweep table (:data:`SEMANTIC_COLUMNS`).
    unit : str
        Unit of the MR (``1`` or ``m/rad``).
    rows : str
        Which rows the fit uses, a key of :data:`ROWS` (``corner``, ``parallel``, ``travel_difference``).
    variables : tuple of str
        Fit variables in basis order (``z``, ``z_avg``, ``dz``, ``steer``); ``steer`` is dropped at an
        unsteered axle.
    degree : str
        The :data:`DEFAULTS` option giving the polynomial's total degree.
    """

    name: str
    mr_column: str
    unit: str
    rows: str
    variables: tuple
    degree: str


#: The elements, in publication order.
ELEMENTS = (
    ElementSpec("corner_damper", "mr_corner_damper", "1", "corner", ("z",), "corner_degree"),
    ElementSpec("torsion_bar", "mr_torsion_bar", "m/rad", "corner", ("z",), "corner_degree"),
    ElementSpec("heave_spring", "mr_heave_spring", "1", "parallel", ("z_avg", "steer"), "heave_degree"),
    ElementSpec("heave_damper", "mr_heave_damper", "1", "parallel", ("z_avg", "steer"), "heave_degree"),
    ElementSpec("arb", "mr_arb", "m/rad", "travel_difference", ("dz", "z_avg", "steer"), "arb_degree"),
)
ELEMENT_BY_NAME = {e.name: e for e in ELEMENTS}


def _corner_rows(zl, zr, st, opts):
    return (np.abs(zr - opts["opposite_wheel_m"]) <= opts["position_tol_m"]) & (np.abs(st) <= opts["steer_zero_tol"])


def _parallel_rows(zl, zr, st, opts):
    return np.abs(zl - zr) <= opts["parallel_tol_m"]


def _travel_difference_rows(zl, zr, st, opts):
    return np.abs(zl - zr) >= opts["arb_min_dz_m"]


#: Row selections: name -> (mask(z_left, z_right, steer, options), description(options) for messages).
ROWS = {
    "corner": (
        _corner_rows,
        lambda o: f"rows at opposite-wheel travel {o['opposite_wheel_m'] * 1e3:g} mm and zero steer",
    ),
    "parallel": (_parallel_rows, lambda o: "rows at parallel travel"),
    "travel_difference": (_travel_difference_rows, lambda o: "rows with a travel difference"),
}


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
    raise StageError(
        f"{name} table: {type(table).__name__}; expected a pandas DataFrame (a CSV is read with "
        "read_suspension_csv first)"
    )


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
    variables = {"z": zl, "z_avg": 0.5 * (zl + zr), "dz": zl - zr, "steer": st}
    for spec in ELEMENTS:
        if spec.mr_column not in table.columns:
            continue
        name = f"{spec.name}_{axle}"
        y = table[spec.mr_column].to_numpy(float)
        select, what = ROWS[spec.rows]
        m = select(zl, zr, st, opts)
        data = {v: variables[v][m] for v in spec.variables if steer or v != "steer"}
        try:
            fits[name] = fit_polynomial(
                name, data, y[m], opts[spec.degree], unit=spec.unit, variable_units={v: units[v] for v in data}
            )
        except StageError as exc:
            raise StageError(f"{exc} ({what(opts)}: {int(m.sum())} of {len(m)})") from None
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
