"""Evaluate a published motion-ratio polynomial (coefficients + basis terms) at given inputs."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from carparam.errors import StageError

__all__ = ["MotionRatioPolynomial"]


def _parse_term(term: str) -> tuple[tuple[str, int], ...]:
    """``'z_avg^2*steer'`` -> ``(('z_avg', 2), ('steer', 1))``; ``'1'`` -> ``()``."""
    if term.strip() == "1":
        return ()
    out = []
    for factor in term.split("*"):
        name, _, power = factor.strip().partition("^")
        out.append((name, int(power) if power else 1))
    return tuple(out)


@dataclass(frozen=True)
class MotionRatioPolynomial:
    """A motion ratio as published by the suspension stage (``PolynomialFit.as_parameter``).

    Parameters
    ----------
    name : str
        ``stage.key`` for messages.
    coefficients : tuple of float
        One per basis term [unit of the MR].
    basis : tuple of str
        Terms such as ``'1'``, ``'z'``, ``'z_avg^2*steer'``.
    variables : tuple of str
        Input names (SI: m, or rad for a steering angle).
    value_range : dict
        Input -> (low, high): where the fit is valid [SI].
    unit : str
        Unit of the MR (``1`` or ``m/rad``).
    """

    name: str
    coefficients: tuple
    basis: tuple
    variables: tuple
    value_range: dict
    unit: str
    # the parsed basis, derived in __post_init__ (not an argument, not compared)
    _terms: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if len(self.coefficients) != len(self.basis) or not self.basis:
            raise StageError(
                f"{self.name}: {len(self.coefficients)} coefficients for {len(self.basis)} basis terms; "
                "expected one coefficient per term"
            )
        terms = tuple(_parse_term(t) for t in self.basis)
        for t in terms:
            for var, _ in t:
                if var not in self.variables:
                    raise StageError(f"{self.name}: basis term uses {var!r}; expected one of {list(self.variables)}")
        object.__setattr__(self, "_terms", terms)

    @classmethod
    def from_parameter(cls, name: str, entry: dict) -> MotionRatioPolynomial:
        """Build from a ``parameters.json`` entry (value, unit, basis, variables, range)."""
        for key in ("value", "basis", "variables"):
            if key not in entry:
                raise StageError(
                    f"{name}: field {key!r} missing; expected a polynomial with value, basis, "
                    "variables and range (suspension stage)"
                )
        variables = entry["variables"]
        rng = entry.get("range", {})
        return cls(
            name,
            tuple(float(c) for c in entry["value"]),
            tuple(entry["basis"]),
            tuple(variables),
            {k: (float(a), float(b)) for k, (a, b) in rng.items()},
            entry.get("unit", ""),
        )

    def evaluate(self, **inputs) -> np.ndarray:
        """The MR at the inputs (arrays broadcast; a variable left out is 0, e.g. steer) [unit].

        Inputs outside the fit's range are held at its edge; :meth:`outside_range` tells where.
        """
        unknown = set(inputs) - set(self.variables)
        if unknown:
            raise StageError(f"{self.name}: inputs {sorted(unknown)} not in its variables {list(self.variables)}")
        vals = {}
        for var in self.variables:
            x = np.asarray(inputs.get(var, 0.0), dtype=float)
            lo, hi = self.value_range.get(var, (-np.inf, np.inf))
            vals[var] = np.clip(x, lo, hi)
        shape = np.broadcast(*vals.values()).shape if vals else ()
        out = np.zeros(shape)
        for c, term in zip(self.coefficients, self._terms):
            t = np.full(shape, c)
            for var, p in term:
                t = t * vals[var] ** p
            out = out + t
        return out

    def outside_range(self, **inputs) -> np.ndarray:
        """True where an input lies outside the fit's range (bool, broadcast shape)."""
        flags = np.zeros((), dtype=bool)
        for var, x in inputs.items():
            lo, hi = self.value_range.get(var, (-np.inf, np.inf))
            x = np.asarray(x, dtype=float)
            flags = flags | (x < lo - 1e-12) | (x > hi + 1e-12)
        return flags
