"""Least-squares polynomial fits of motion ratios (thesis 6.3): basis, fit, result object."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from carparam.errors import StageError

__all__ = ["PolynomialFit", "polynomial_basis", "fit_polynomial"]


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
        return {
            "value": [float(c) for c in self.coefficients],
            "unit": self.unit,
            "basis": list(self.basis),
            "variables": {v: self.variable_units.get(v, "") for v in self.variables},
            "r2": float(self.r2),
            "rms": float(self.rms),
            "max_residual": float(self.max_residual),
            "range": {k: [float(a), float(b)] for k, (a, b) in self.range.items()},
            "n_rows": self.n_rows,
        }


def fit_polynomial(
    name: str, data: dict, response: np.ndarray, degree: int, *, unit: str = "1", variable_units: dict | None = None
) -> PolynomialFit:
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
        raise StageError(
            f"{name}: {n} rows; expected at least {len(monos)} for a degree-{degree} polynomial in "
            f"({', '.join(variables)})"
        )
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
        raise StageError(
            f"{name}: the rows do not determine a degree-{degree} polynomial (rank {rank} of "
            f"{len(monos)}; distinct values {distinct}); expected at least {degree + 1} distinct "
            "values of each variable"
        )
    coef = np.array([c / np.prod([scale[v] for v in m]) if m else c for c, m in zip(coef_s, monos)])
    res = y - A @ coef_s
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res**2)) / ss_tot if ss_tot > 0 else 1.0
    return PolynomialFit(
        name=name,
        variables=variables,
        basis=[_term_name(m) for m in monos],
        coefficients=coef,
        unit=unit,
        r2=r2,
        rms=float(np.sqrt(np.mean(res**2))),
        max_residual=float(np.max(np.abs(res))),
        range={v: (float(X[v].min()), float(X[v].max())) for v in variables},
        n_rows=n,
        variable_units=dict(variable_units or {}),
        monomials=tuple(monos),
    )
