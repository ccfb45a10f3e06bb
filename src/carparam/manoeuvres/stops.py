"""Ending a manoeuvre run at its decision point: the ``stop_when`` of its FMU case.

A run's analysis reads its samples up to a decision point (:mod:`carparam.manoeuvres.analysis`,
``*_end``) found from those samples alone; :class:`ManoeuvreStop` asks the same function during
the run (:func:`carparam.fmu.simulate.simulate_fmu`'s ``stop_when``, every 0.1 s of simulated
time) and ends the run once it has one. A criterion on simulated signals only: the same samples on
every machine, and the result of the run to its stop time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from carparam.fmu.mapping import ExperimentMapping
from carparam.manoeuvres import analysis
from carparam.units import to_si

#: The decision point of each manoeuvre, and the semantic signals it reads.
_ENDS: dict[str, tuple[Callable[..., int | None], tuple[str, ...]]] = {
    "acceleration": (analysis.acceleration_end, ("ax",)),
    "braking": (analysis.braking_end, ("speed",)),
    "cornering": (analysis.cornering_end, ("ay", "ax", "vx", "vy", "speed", "yaw_rate")),
    "gg": (analysis.gg_end, ("ay", "ax", "vx", "vy", "speed", "kappa_fl", "kappa_fr", "kappa_rl", "kappa_rr")),
}


@dataclass(frozen=True)
class ManoeuvreStop:
    """True once a run of ``manoeuvre`` has its decision point (``analysis.<manoeuvre>_end(sig, *limits)``).

    ``signals``: ``(semantic name, FMU variable, FMU unit)`` of each signal the decision reads;
    ``limits``: its other arguments (SI). Picklable and with a repr of its fields (the chunk cache's key).
    """

    manoeuvre: str
    signals: tuple[tuple[str, str, str], ...]
    limits: tuple[float, ...]

    def __call__(self, rows: Mapping[str, np.ndarray]) -> bool:
        end, _ = _ENDS[self.manoeuvre]
        sig = {"time": np.asarray(rows["time"])}
        sig.update((s, to_si(np.asarray(rows[v]), u)) for s, v, u in self.signals)
        return end(sig, *self.limits) is not None


def manoeuvre_stop(mapping: ExperimentMapping, manoeuvre: str, *limits: float) -> ManoeuvreStop:
    """The :class:`ManoeuvreStop` of ``manoeuvre`` for an FMU with this mapping (``limits`` SI floats)."""
    _, names = _ENDS[manoeuvre]
    signals = tuple((s, mapping.variable(s), mapping.signals[s].unit) for s in names)
    return ManoeuvreStop(manoeuvre, signals, tuple(float(x) for x in limits))
