"""Defaults of the FMU runner, in one place: model-exchange tolerance, per-run timeout, fan-out."""

from __future__ import annotations

from typing import Any

#: Defaults of the runner (one place): model-exchange relative tolerance (FMPy's), per-run timeout.
#: The timeout of a run is ``timeout_start_s + timeout_factor x wall_s_per_simulated_s x span``: a
#: start allowance (worker start, extraction, instantiation, initialisation on a loaded machine)
#: plus a margin over the FMU's stated cost per simulated second (an experiment mapping may state
#: its own, ``[experiment] wall_s_per_simulated_s``; without it, real time).
DEFAULTS: dict[str, Any] = {
    "relative_tolerance": 1e-5,
    "timeout_start_s": 10.0,
    "timeout_factor": 10.0,
    "wall_s_per_simulated_s": 1.0,
    # auto_workers fans out only above this estimated serial time [s]: below it, fan-out of the
    # reference car's light runs lost on the shared 2-core machine (bench/bench_fmu_kinds.py)
    "fanout_min_serial_s": 1.0,
    # run_batch's isolate=None: single runs in a guarded worker process (False: in this process, unguarded)
    "isolate": True,
}


def default_timeout_s(simulated_span_s: float, wall_s_per_simulated_s: float | None = None) -> float:
    """Default wall-clock limit of one run [s], from the run's simulated span and the FMU's cost.

    ``DEFAULTS["timeout_start_s"] + DEFAULTS["timeout_factor"] * wall_s_per_simulated_s *
    simulated_span_s``; ``wall_s_per_simulated_s`` [s/s] ``None`` = ``DEFAULTS["wall_s_per_simulated_s"]``
    (real time). A 3 s static settle: 10 + 10 x 1 x 3 = 40 s.
    """
    cost = DEFAULTS["wall_s_per_simulated_s"] if wall_s_per_simulated_s is None else float(wall_s_per_simulated_s)
    return DEFAULTS["timeout_start_s"] + DEFAULTS["timeout_factor"] * cost * float(simulated_span_s)
