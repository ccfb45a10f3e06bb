"""One reference-manoeuvre case run straight through FMPy's shape (:func:`simulate_fmu`), for the tests."""

from __future__ import annotations

from carparam.fmu.simulate import simulate_fmu
from carparam.manoeuvres.cases import SIGNALS


def run_case(fmu, mapping, case, *, stop: bool = False, **overrides):
    """``case``'s run at the vehicle FMU's 10 ms step, as semantic signals.

    ``overrides``: start values replacing the case's; ``stop``: the run ends at the case's own
    ``stop_when`` (its decision point) instead of its stop time.
    """
    r = simulate_fmu(
        fmu,
        start_values={**case.start_values, **overrides},
        stop_time=case.stop_time,
        step_size=0.01,
        output=mapping.output_variables(SIGNALS),
        stop_when=case.stop_when if stop else None,
    )
    return mapping.to_semantic(r, SIGNALS)
