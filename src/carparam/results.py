"""Result objects shared by every stage: parameters with units and where they came from."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["ParameterValue", "StageResult"]


@dataclass(frozen=True)
class ParameterValue:
    """One published parameter of the simple model.

    ``value`` is a float, a list of floats (curves, polynomial coefficients) or a string; ``unit``
    its SI unit; ``source`` a short note of where it came from (experiment signal, formula, file).
    ``extra`` holds further JSON-able fields (e.g. a fit's basis, R^2 and range).
    """

    value: object
    unit: str
    description: str = ""
    source: str = ""
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        out = {"value": self.value, "unit": self.unit}
        if self.description:
            out["description"] = self.description
        if self.source:
            out["source"] = self.source
        out.update(self.extra)
        return out


@dataclass(frozen=True)
class StageResult:
    """What a stage publishes: parameters (ordered), metrics (numbers about the run) and notes."""

    stage: str
    parameters: dict[str, ParameterValue]
    metrics: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict:
        return {name: p.to_json() for name, p in self.parameters.items()}
