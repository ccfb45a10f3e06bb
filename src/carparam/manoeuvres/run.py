"""Running the reference manoeuvres on a vehicle FMU: the fan-outs, the braking-pressure search, the g-g sweep.

:func:`run_reference_manoeuvres` builds the cases (:mod:`carparam.manoeuvres.cases`), runs them
through :func:`carparam.fmu.batch.run_batch` with the car's own values of the mapping's
``[parameters]`` on every run, and analyses them (:mod:`carparam.manoeuvres.analysis`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from carparam.errors import InputFileError, StageError
from carparam.fmu.mapping import ExperimentMapping
from carparam.manoeuvres.analysis import (
    GG_AY_TOLERANCE,
    BrakingRun,
    CorneringPoint,
    GGPoint,
    ReferenceManoeuvres,
    analyse_acceleration,
    analyse_braking_run,
    analyse_cornering_runs,
    analyse_gg_run,
)
from carparam.manoeuvres.cases import (
    BRAKING_PRESSURE_FIRST,
    SIGNALS,
    acceleration_case,
    braking_case,
    cornering_case,
    gg_case,
)

if TYPE_CHECKING:
    from carparam.stages.reference_manoeuvres import ManoeuvreOptions

#: ``run(cases, **run_batch overrides)`` -> the semantic signals of each case's run
Runner = Callable[..., list]

#: Bisection steps between the last clean and the first locking braking pressure.
BRAKING_BISECTION_STEPS = 4


def run_reference_manoeuvres(
    fmu_path,
    mapping: ExperimentMapping,
    options: ManoeuvreOptions,
    *,
    brake_bias_front: float,
    wheelbase_m: float,
    parameters: dict | None = None,
    n_jobs: int = 1,
    chunk_cache=None,
    progress=None,
) -> ReferenceManoeuvres:
    """Run and analyse the reference manoeuvres on a vehicle FMU.

    Parameters
    ----------
    fmu_path : path
        The vehicle-dynamics FMU.
    mapping : ExperimentMapping
        Its mapping (``[signals]`` :data:`~carparam.manoeuvres.cases.SIGNALS`, ``[inputs]``
        :data:`~carparam.manoeuvres.cases.INPUTS`).
    options : ManoeuvreOptions
        Manoeuvre settings.
    brake_bias_front : float
        The car's brake bias (front share, 0..1), as the braking stage uses it [1].
    wheelbase_m : float
        Wheelbase for the Ackermann part of the understeer gradient [m].
    parameters : dict, optional
        FMU start values set on every run (the car's own values,
        :func:`~carparam.manoeuvres.cases.mapping_parameters`).
    n_jobs : int
        Worker processes of the fan-outs.
    chunk_cache : path, optional
        Passed to :func:`carparam.fmu.batch.run_batch` (finished runs survive a crash).
    progress : callable, optional
        ``progress(done, total)`` of the fan-outs.

    Raises
    ------
    StageError
        A manoeuvre did not reach its limit or a controller could not hold its target.
    """
    if not 0.0 < brake_bias_front < 1.0:
        raise InputFileError(f"brake_bias_front = {brake_bias_front!r}; expected 0 < BB < 1 (front share)")
    run = _runner(fmu_path, mapping, parameters, n_jobs=n_jobs, chunk_cache=chunk_cache, progress=progress)
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    speeds = [s / 3.6 for s in options.cornering_speeds_kmh]
    sem = run([acceleration_case(mapping, options)] + [cornering_case(mapping, options, s) for s in speeds])
    wall["acceleration_and_cornering_s"] = time.perf_counter() - t0
    acc = analyse_acceleration(sem[0], options)
    corners, skipped = analyse_cornering_runs(sem[1:], options, speeds, wheelbase_m)
    t0 = time.perf_counter()
    v0 = min(options.braking_start_speed_kmh / 3.6, acc.top_speed_m_s)
    best, tried = _braking(run, mapping, options, v0, brake_bias_front)
    wall["braking_s"] = time.perf_counter() - t0
    gg: tuple[GGPoint, ...] = ()
    if options.gg_speeds_kmh:
        t0 = time.perf_counter()
        gg = _gg_sweep(run, mapping, options, corners, brake_bias_front)
        wall["gg_s"] = time.perf_counter() - t0
    return ReferenceManoeuvres(acc, best, tuple(tried), corners, wall, gg, skipped)


def _runner(fmu_path, mapping: ExperimentMapping, parameters: dict | None, **run_options) -> Runner:
    """``run(cases, **overrides)``: the cases with the car's ``parameters``, run, as semantic signals."""
    from carparam.fmu.batch import run_batch

    kw = dict(output=mapping.output_variables(SIGNALS), step_size=mapping.step_size or 0.01, chunk_size=1)
    kw.update(run_options)
    kw.update(mapping.run_limits())

    def run(cases, **overrides) -> list:
        cases = [replace(c, start_values={**(parameters or {}), **(c.start_values or {})}) for c in cases]
        results = run_batch(fmu_path, cases, **{**kw, **overrides})
        return [mapping.to_semantic(r, SIGNALS) for r in results]

    return run


def _braking(
    run: Runner, mapping: ExperimentMapping, options: ManoeuvreOptions, v0: float, brake_bias_front: float
) -> tuple[BrakingRun, list[float]]:
    """The braking run at the highest pressure that locks no wheel, and every pressure tried [Pa].

    A fan-out over ``braking_pressure_steps`` pressures, then bisection between the last clean and
    the first locking pressure.

    Raises
    ------
    StageError
        A wheel locks already at the lowest pressure tried.
    """
    pmax = options.braking_pressure_max_bar * 1e5
    pressures = list(np.linspace(BRAKING_PRESSURE_FIRST * pmax, pmax, options.braking_pressure_steps))
    sem = run([braking_case(mapping, options, v0, p, brake_bias_front) for p in pressures])
    brakes = [analyse_braking_run(s, options, p) for s, p in zip(sem, pressures)]
    tried = list(pressures)
    if brakes[0].locked:
        raise StageError(
            f"braking: a wheel locks already at the lowest pressure tried, {pressures[0] / 1e5:.1f} bar "
            f"(largest |slip ratio| {brakes[0].largest_slip:.3f} > lock_slip_ratio "
            f"{options.lock_slip_ratio:g}); expected a clean stop at {BRAKING_PRESSURE_FIRST:.0%} of braking_pressure_max_bar"
        )
    clean = max(i for i, b in enumerate(brakes) if not b.locked and all(not x.locked for x in brakes[: i + 1]))
    best = brakes[clean]
    if clean + 1 < len(brakes):
        lo, hi = pressures[clean], pressures[clean + 1]
        for _ in range(BRAKING_BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            b = analyse_braking_run(
                run([braking_case(mapping, options, v0, mid, brake_bias_front)], n_jobs=1)[0], options, mid
            )
            tried.append(mid)
            if b.locked:
                hi = mid
            else:
                lo, best = mid, b
    return best, tried


def _gg_sweep(
    run: Runner,
    mapping: ExperimentMapping,
    options: ManoeuvreOptions,
    corners: tuple[CorneringPoint, ...],
    brake_bias_front: float,
) -> tuple[GGPoint, ...]:
    """The g-g points: per g-g speed and lateral fraction of the cornering limit there, brake and drive."""
    limits = np.array([c.ay_max_m_s2 for c in corners])
    steady_speeds = [c.speed_m_s for c in corners]
    specs, cases = [], []
    for sp in options.gg_speeds_kmh:
        v = sp / 3.6
        lim = float(np.interp(v, steady_speeds, limits))
        for f in options.gg_lateral_fractions:
            for direction in ("brake", "drive"):
                specs.append((v, f * lim, direction, GG_AY_TOLERANCE * lim))
                cases.append(gg_case(mapping, options, v, f * lim, direction, brake_bias_front, GG_AY_TOLERANCE * lim))
    return tuple(analyse_gg_run(s, options, *spec) for s, spec in zip(run(cases), specs))
