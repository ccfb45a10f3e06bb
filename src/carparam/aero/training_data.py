"""Training data of the aero network: the input table of all combinations, run through the map FMU.

Each chunk of points is ONE FMU run: the points become an input time series, one point per
communication step (times 0, 1, 2, ... s, step 1 s), and the outputs recorded after step k are the
map's value at point k. The FMU's inputs are recorded too and checked against the points, so a
host or FMU that applies inputs with another timing is caught instead of silently mis-pairing.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from carparam.errors import FmuError, StageError
from carparam.aero.defaults import DEFAULTS, INPUT_NAMES, INPUT_UNITS, OUTPUT_NAMES

#: Semantic name of the optional out-of-range flag output of the map FMU.
OUT_OF_RANGE = "out_of_range"


@dataclass(frozen=True)
class AeroSignal:
    """One mapped FMU variable: name in the FMU and the unit the FMU uses (SI by default)."""

    variable: str
    unit: str | None = None


def _resolve_mapping(mapping) -> dict:
    """Normalise a mapping to ``{semantic: AeroSignal}``.

    Accepts a :class:`carparam.fmu.ExperimentMapping` (its ``signals``), a dict of
    ``semantic -> variable name`` (SI units), or ``semantic -> {"variable": .., "unit": ..}``.
    """
    signals = getattr(mapping, "signals", mapping)
    if signals is None:
        signals = {}
    out = {}
    for key, val in dict(signals).items():
        if isinstance(val, str):
            out[key] = AeroSignal(val)
        elif isinstance(val, dict):
            out[key] = AeroSignal(val["variable"], val.get("unit"))
        else:
            out[key] = AeroSignal(val.variable, getattr(val, "unit", None))
    return out


def _to_fmu(values, unit):
    if unit is None:
        return values
    from carparam.units import from_si
    return from_si(values, unit)


def _from_fmu(values, unit):
    if unit is None:
        return values
    from carparam.units import to_si
    return to_si(values, unit)


def axis_values(name: str, start: float, stop: float, step: float) -> np.ndarray:
    """Values ``start, start + step, ..., stop`` of one training range (stop included).

    Raises
    ------
    StageError
        ``step <= 0``, ``stop < start`` or a span that is not a whole number of steps.
    """
    if not (np.isfinite(start) and np.isfinite(stop) and np.isfinite(step)) or step <= 0 or stop < start:
        raise StageError(f"training range {name} = ({start:g}, {stop:g}, step {step:g}) {INPUT_UNITS.get(name, '')}; "
                         "expected finite start <= stop and step > 0")
    n = (stop - start) / step
    if abs(n - round(n)) > 1e-6:
        raise StageError(f"training range {name}: span {stop - start:g} is {n:.4g} steps of {step:g}; "
                         "expected a whole number of steps")
    values = start + step * np.arange(int(round(n)) + 1)
    values[-1] = stop  # exactly: no rounding past the end of a map axis
    return values


def build_input_table(ranges: dict | None = None, names=INPUT_NAMES):
    """All combinations of the configured input values (row-major: the last input varies fastest).

    Parameters
    ----------
    ranges : dict, optional
        ``name -> (start, stop, step)`` per input [SI]; default ``DEFAULTS["training_ranges"]``.
    names : sequence of str
        Inputs, in order.

    Returns
    -------
    pandas.DataFrame
        One column per input [SI].
    """
    import pandas as pd

    ranges = DEFAULTS["training_ranges"] if ranges is None else ranges
    missing = [n for n in names if n not in ranges]
    if missing:
        raise StageError(f"training ranges lack {missing}; expected (start, stop, step) for each of {list(names)}")
    axes = [axis_values(n, *map(float, ranges[n])) for n in names]
    grid = np.array(list(itertools.product(*axes))) if axes else np.empty((0, 0))
    return pd.DataFrame(grid, columns=list(names))


def check_ranges_inside(ranges: dict, domain: dict) -> None:
    """Raise :class:`StageError` when a training range leaves the map's domain.

    Parameters
    ----------
    ranges : dict
        ``name -> (start, stop, step)`` [SI].
    domain : dict
        ``name -> (min, max)`` or ``name -> axis array`` [SI] (e.g. ``AeroMap.axes``).
    """
    problems = []
    for n, r in ranges.items():
        if n not in domain:
            continue
        d = np.asarray(domain[n], dtype=float)
        lo, hi = float(d[0]), float(d[-1])
        tol = 1e-12 * max(1.0, abs(lo), abs(hi))
        if r[0] < lo - tol or r[1] > hi + tol:
            problems.append(f"training range {n} = [{r[0]:.6g}, {r[1]:.6g}] {INPUT_UNITS.get(n, '')} "
                            f"leaves the aero map axis [{lo:.6g}, {hi:.6g}]")
    if problems:
        raise StageError("; ".join(problems) + "; expected training ranges inside the map (no extrapolation)")


def ranges_from_options(options: dict | None) -> dict:
    """Training ranges from stage options (e.g. ``[options.aero_training_data]`` of car.toml).

    Each input may be given as ``<input>_<unit> = [start, stop, step]`` (``front_ride_height_mm``,
    ``yaw_angle_deg``) or, in SI, ``<input> = [start, stop, step]``; inputs not given keep
    ``DEFAULTS["training_ranges"]``.

    Parameters
    ----------
    options : dict or None
        Stage options; keys that do not start with an input name are ignored.

    Returns
    -------
    dict
        ``name -> (start, stop, step)`` [SI] for every input of ``INPUT_NAMES``.

    Raises
    ------
    StageError
        A value that is not three numbers, an unknown unit, a unit of the wrong dimension, or an
        input given twice.
    """
    from carparam.units import UnitError, si_unit, to_si

    ranges = dict(DEFAULTS["training_ranges"])
    seen: dict = {}
    for key, value in (options or {}).items():
        name = next((n for n in INPUT_NAMES if key == n or key.startswith(n + "_")), None)
        if name is None:
            continue
        unit = key[len(name) + 1:] or INPUT_UNITS[name]
        try:
            ok_unit = si_unit(unit) == INPUT_UNITS[name]
        except UnitError:
            ok_unit = False
        if not ok_unit:
            raise StageError(f"training range option {key}: unit {unit!r}; expected a unit of "
                             f"{INPUT_UNITS[name]!r} (e.g. {name}_{'mm' if INPUT_UNITS[name] == 'm' else 'deg'})")
        if name in seen:
            raise StageError(f"training range of {name} given twice ({seen[name]} and {key}); expected one key")
        try:
            start, stop, step = (float(v) for v in value)
        except (TypeError, ValueError):
            raise StageError(f"training range option {key} = {value!r}; expected [start, stop, step] "
                             f"in {unit}") from None
        seen[name] = key
        ranges[name] = tuple(float(to_si(v, unit)) for v in (start, stop, step))
    return ranges


def _series(points: np.ndarray, in_vars, in_units) -> np.ndarray:
    arr = np.empty(len(points), dtype=[("time", float)] + [(v, float) for v in in_vars])
    arr["time"] = np.arange(len(points), dtype=float)
    for j, (v, u) in enumerate(zip(in_vars, in_units)):
        arr[v] = _to_fmu(points[:, j], u)
    return arr


def evaluate_map_fmu(fmu_path, mapping, points, *, n_jobs: int = 1, chunk_size: int = DEFAULTS["chunk_size"],
                     dask_address: str | None = None, progress=None, outputs=OUTPUT_NAMES,
                     chunk_cache=None) -> np.ndarray:
    """Evaluate the map FMU at many points, chunk by chunk (one FMU run per chunk).

    Parameters
    ----------
    fmu_path : path
        The aero-map FMU.
    mapping : ExperimentMapping or dict
        Semantic names (``INPUT_NAMES``, the outputs, optionally ``out_of_range``) to FMU variables.
    points : ndarray, shape (n, 5)
        Inputs in the order of ``INPUT_NAMES`` [SI].
    n_jobs, chunk_size, dask_address, progress
        Fan-out (see :func:`carparam.fmu.run_batch`); ``progress(done_points, total_points)``.
    outputs : sequence of str
        Outputs wanted.
    chunk_cache : path, optional
        Folder of finished FMU runs (see :func:`carparam.fmu.run_batch`): a rerun after a crash
        runs only the chunks not stored there.

    Returns
    -------
    ndarray, shape (n, len(outputs))
        Outputs [SI].

    Raises
    ------
    StageError
        A point flagged out of range by the FMU, or a mapping without a needed key.
    FmuError
        Missing FMU variables, failed runs, or recorded inputs that do not match the points.
    """
    from carparam.fmu import BatchCase, run_batch

    sig = _resolve_mapping(mapping)
    missing = [n for n in (*INPUT_NAMES, *outputs) if n not in sig]
    if missing:
        raise StageError(f"aero mapping lacks {missing}; expected entries for the inputs {list(INPUT_NAMES)} "
                         f"and outputs {list(outputs)} (have {sorted(sig)})")
    points = np.atleast_2d(np.asarray(points, dtype=float))
    in_vars = [sig[n].variable for n in INPUT_NAMES]
    in_units = [sig[n].unit for n in INPUT_NAMES]
    out_vars = [sig[n].variable for n in outputs]
    flag_var = sig[OUT_OF_RANGE].variable if OUT_OF_RANGE in sig else None
    record = out_vars + ([flag_var] if flag_var else []) + in_vars
    chunk_size = max(1, int(chunk_size))
    starts = list(range(0, len(points), chunk_size))
    cases = [BatchCase(inputs=_series(points[s:s + chunk_size], in_vars, in_units),
                       stop_time=float(len(points[s:s + chunk_size]))) for s in starts]
    sizes = [len(points[s:s + chunk_size]) for s in starts]
    cum = np.cumsum([0] + sizes)
    cb = None if progress is None else (lambda done, total: progress(int(cum[done]), len(points)))
    extra = {} if chunk_cache is None else {"chunk_cache": str(chunk_cache)}
    results = run_batch(fmu_path, cases, output=record, n_jobs=n_jobs, chunk_size=1,
                        dask_address=dask_address, progress=cb, start_time=0.0, step_size=1.0, **extra)
    out = np.empty((len(points), len(outputs)))
    for s, n, res in zip(starts, sizes, results):
        rows = res[1:n + 1]
        if len(rows) != n:
            raise FmuError(f"{fmu_path}: a chunk of {n} points returned {len(res)} rows; expected {n + 1}")
        got_in = np.column_stack([_from_fmu(np.asarray(rows[v], float), u) for v, u in zip(in_vars, in_units)])
        want = points[s:s + n]
        if not np.allclose(got_in, want, rtol=1e-9, atol=1e-12):
            k = int(np.argmax(np.any(~np.isclose(got_in, want, rtol=1e-9, atol=1e-12), axis=1)))
            raise FmuError(f"{fmu_path}: recorded inputs after step {k + 1} are {got_in[k].tolist()}; expected "
                           f"point {s + k} = {want[k].tolist()} (input timing of the host/FMU differs)")
        if flag_var is not None:
            flagged = np.flatnonzero(np.asarray(rows[flag_var]) != 0)
            if flagged.size:
                k = int(flagged[0])
                raise StageError(f"{fmu_path}: the map FMU flags {flagged.size} points out of range, first point "
                                 f"{s + k} = " + ", ".join(f"{nm} {v:.6g}" for nm, v in zip(INPUT_NAMES, want[k]))
                                 + "; expected training ranges inside the map's axes (no extrapolation)")
        for j, (v, nm) in enumerate(zip(out_vars, outputs)):
            out[s:s + n, j] = _from_fmu(np.asarray(rows[v], float), sig[nm].unit)
    return out


def generate_training_data(fmu_path, mapping, ranges: dict | None = None, *, n_jobs: int = DEFAULTS["n_jobs"],
                           chunk_size: int = DEFAULTS["chunk_size"], dask_address: str | None = None,
                           progress=None, domain: dict | None = None, outputs=OUTPUT_NAMES, chunk_cache=None):
    """Training table: every combination of the ranges, evaluated through the map FMU.

    Parameters
    ----------
    fmu_path : path
        The aero-map FMU (5 inputs, 6 outputs, optional ``out_of_range`` flag).
    mapping : ExperimentMapping or dict
        Semantic name -> FMU variable for ``INPUT_NAMES``, the outputs and optionally
        ``out_of_range`` (checked: flagged points raise).
    ranges : dict, optional
        ``name -> (start, stop, step)`` [SI]; default ``DEFAULTS["training_ranges"]``. Need not
        coincide with the map's grid.
    n_jobs : int
        Local processes.
    chunk_size : int
        Points per FMU run.
    dask_address : str, optional
        Dask scheduler to fan chunks out to.
    progress : callable, optional
        ``progress(done_points, total_points)``.
    domain : dict, optional
        The map's axes (``AeroMap.axes``) or ``name -> (min, max)`` [SI]: ranges are checked
        against it before anything runs. Without it, the corners of the ranges are run first and
        checked with the FMU's ``out_of_range`` flag (when mapped).
    outputs : sequence of str
        Outputs to record.
    chunk_cache : path, optional
        Folder of finished FMU runs, reused after a crash (see :func:`carparam.fmu.run_batch`).

    Returns
    -------
    pandas.DataFrame
        Columns ``INPUT_NAMES`` then ``outputs`` [SI]; one row per combination.

    Raises
    ------
    StageError
        Bad ranges, ranges outside the map, mapping keys missing.
    FmuError
        FMU problems (missing variables with the closest names, failed runs).
    """
    ranges = DEFAULTS["training_ranges"] if ranges is None else ranges
    table = build_input_table(ranges)
    if domain is not None:
        check_ranges_inside(ranges, domain)
    sig = _resolve_mapping(mapping)
    if OUT_OF_RANGE in sig:  # cheap pre-check: the 32 corners of the ranges in one run
        corners = np.array(list(itertools.product(*[(float(ranges[n][0]), float(ranges[n][1]))
                                                    for n in INPUT_NAMES])))
        evaluate_map_fmu(fmu_path, mapping, corners, n_jobs=1, chunk_size=len(corners), outputs=outputs[:1])
    values = evaluate_map_fmu(fmu_path, mapping, table.to_numpy(), n_jobs=n_jobs, chunk_size=chunk_size,
                              dask_address=dask_address, progress=progress, outputs=outputs,
                              chunk_cache=chunk_cache)
    for j, n in enumerate(outputs):
        table[n] = values[:, j]
    return table


#: Mapping of the reference car's map FMU (variables named as the semantic names, SI units).
REFERENCE_MAPPING = {n: n for n in (*INPUT_NAMES, *OUTPUT_NAMES, OUT_OF_RANGE)}
