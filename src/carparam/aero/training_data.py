"""Training data of the aero network: map nodes and space-filling points, run through the map FMU.

The training points (:func:`build_training_points`) lie in a box (``(min, max)`` per input):

- every node of the map inside the box (the multilinear map's kinks sit on its nodes, so a
  network trained off the nodes smooths the peaks and troughs away),
- optionally a regular grid (``(min, max, step)`` per input, the earlier layout),
- ``n_interior_points`` space-filling points inside the box: a scrambled Sobol sequence (or a
  Latin hypercube), seeded (``sampling_seed``), so the same options give the same points. Sobol points are kept in
  sequence order, so the first ``2**k`` of them are themselves a balanced Sobol set (used by the
  sensitivity study to vary the training-set size).

Each chunk of points is ONE FMU run: the points become an input time series, one point per
communication step (times 0, 1, 2, ... s, step 1 s), and the outputs recorded after step k are the
map's value at point k. The FMU's inputs are recorded too and checked against the points, so a
host or FMU that applies inputs with another timing is caught instead of silently mis-pairing.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from carparam.aero.defaults import DEFAULTS, INPUT_NAMES, INPUT_UNITS, OUTPUT_NAMES
from carparam.errors import FmuError, StageError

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
        raise StageError(
            f"training range {name} = ({start:g}, {stop:g}, step {step:g}) {INPUT_UNITS.get(name, '')}; "
            "expected finite start <= stop and step > 0"
        )
    n = (stop - start) / step
    if abs(n - round(n)) > 1e-6:
        raise StageError(
            f"training range {name}: span {stop - start:g} is {n:.4g} steps of {step:g}; "
            "expected a whole number of steps"
        )
    values = start + step * np.arange(int(round(n)) + 1)
    values[-1] = stop  # exactly: no rounding past the end of a map axis
    return values


def build_input_table(ranges: dict, names=INPUT_NAMES):
    """All combinations of regular ranges (row-major: the last input varies fastest).

    Parameters
    ----------
    ranges : dict
        ``name -> (start, stop, step)`` per input [SI].
    names : sequence of str
        Inputs, in order.

    Returns
    -------
    pandas.DataFrame
        One column per input [SI].

    Raises
    ------
    StageError
        A missing input, a range without a step or a bad step (see :func:`axis_values`).
    """
    import pandas as pd

    missing = [n for n in names if n not in ranges]
    if missing:
        raise StageError(f"training ranges lack {missing}; expected (start, stop, step) for each of {list(names)}")
    no_step = [n for n in names if len(ranges[n]) != 3]
    if no_step:
        raise StageError(f"training ranges {no_step} have no step; expected (start, stop, step) for a regular grid")
    axes = [axis_values(n, *map(float, ranges[n])) for n in names]
    grid = np.array(list(itertools.product(*axes))) if axes else np.empty((0, 0))
    return pd.DataFrame(grid, columns=list(names))


def check_ranges_inside(ranges: dict, domain: dict) -> None:
    """Raise :class:`StageError` when a training range leaves the map's domain.

    Parameters
    ----------
    ranges : dict
        ``name -> (start, stop[, step])`` [SI].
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
            problems.append(
                f"training range {n} = [{r[0]:.6g}, {r[1]:.6g}] {INPUT_UNITS.get(n, '')} "
                f"leaves the aero map axis [{lo:.6g}, {hi:.6g}]"
            )
    if problems:
        raise StageError("; ".join(problems) + "; expected training ranges inside the map (no extrapolation)")


def ranges_from_options(options: dict | None) -> dict:
    """Training box (and optional grid steps) from stage options (``[options.aero_training_data]``).

    Each input may be given as ``<input>_<unit> = [min, max]`` or ``[min, max, step]``
    (``front_ride_height_mm``, ``yaw_angle_deg``) or, in SI, ``<input> = [...]``; inputs not given
    keep ``DEFAULTS["training_box"]``. A step adds a regular grid over that input (all inputs
    need one then, see :func:`build_training_points`).

    Parameters
    ----------
    options : dict or None
        Stage options; keys that do not start with an input name are ignored.

    Returns
    -------
    dict
        ``name -> (min, max)`` or ``(min, max, step)`` [SI] for every input of ``INPUT_NAMES``.

    Raises
    ------
    StageError
        A value that is not two or three numbers, min > max, an unknown unit, a unit of the
        wrong dimension, or an input given twice.
    """
    from carparam.units import UnitError, si_unit, to_si

    ranges = dict(DEFAULTS["training_box"])
    seen: dict = {}
    for key, value in (options or {}).items():
        name = next((n for n in INPUT_NAMES if key == n or key.startswith(n + "_")), None)
        if name is None:
            continue
        unit = key[len(name) + 1 :] or INPUT_UNITS[name]
        try:
            ok_unit = si_unit(unit) == INPUT_UNITS[name]
        except UnitError:
            ok_unit = False
        if not ok_unit:
            raise StageError(
                f"training range option {key}: unit {unit!r}; expected a unit of "
                f"{INPUT_UNITS[name]!r} (e.g. {name}_{'mm' if INPUT_UNITS[name] == 'm' else 'deg'})"
            )
        if name in seen:
            raise StageError(f"training range of {name} given twice ({seen[name]} and {key}); expected one key")
        try:
            numbers = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            numbers = ()
        if len(numbers) not in (2, 3) or not all(np.isfinite(numbers)) or numbers[0] > numbers[1]:
            raise StageError(
                f"training range option {key} = {value!r}; expected [min, max] or "
                f"[min, max, step] in {unit} with min <= max"
            ) from None
        seen[name] = key
        ranges[name] = tuple(float(to_si(v, unit)) for v in numbers)
    return ranges


@dataclass(frozen=True)
class TrainingDataOptions:
    """Options of the training data (``[options.aero_training_data]``; defaults from ``DEFAULTS``).

    Parameters
    ----------
    ranges : dict
        Training box, ``name -> (min, max)`` per input [SI]; ``(min, max, step)`` for every input
        adds a regular grid (see :func:`ranges_from_options` for the car.toml keys).
    map_nodes : bool
        Include every node of the map inside the box (needs the map's axes).
    n_interior_points : int
        Space-filling points inside the box (0 = none).
    interior_sampling : {"sobol", "lhs"}
        Scrambled Sobol sequence (kept in sequence order) or Latin hypercube.
    sampling_seed : int
        Seed of the interior points.
    chunk_size : int
        Points per FMU run.
    """

    ranges: dict = field(default_factory=lambda: dict(DEFAULTS["training_box"]))
    map_nodes: bool = DEFAULTS["map_nodes"]
    n_interior_points: int = DEFAULTS["n_interior_points"]
    interior_sampling: str = DEFAULTS["interior_sampling"]
    sampling_seed: int = DEFAULTS["sampling_seed"]
    chunk_size: int = DEFAULTS["chunk_size"]

    def __post_init__(self):
        problems = []
        missing = [n for n in INPUT_NAMES if n not in self.ranges]
        if missing:
            problems.append(f"ranges lack {missing}; expected (min, max) for each of {list(INPUT_NAMES)}")
        for n, r in self.ranges.items():
            if len(r) not in (2, 3) or not np.all(np.isfinite(r)) or r[0] > r[1]:
                problems.append(f"range {n} = {tuple(r)}; expected (min, max) or (min, max, step) with min <= max")
        if self.interior_sampling not in ("sobol", "lhs"):
            problems.append(f"interior_sampling = {self.interior_sampling!r}; expected 'sobol' or 'lhs'")
        if not isinstance(self.n_interior_points, (int, np.integer)) or self.n_interior_points < 0:
            problems.append(f"n_interior_points = {self.n_interior_points!r}; expected an integer >= 0")
        if not isinstance(self.map_nodes, bool):
            problems.append(f"map_nodes = {self.map_nodes!r}; expected true or false")
        if int(self.chunk_size) < 1:
            problems.append(f"chunk_size = {self.chunk_size!r}; expected >= 1")
        if problems:
            raise StageError("bad training-data options: " + "; ".join(problems))

    @property
    def box(self) -> dict:
        """``name -> (min, max)`` of the training box [SI]."""
        return {n: (float(self.ranges[n][0]), float(self.ranges[n][1])) for n in INPUT_NAMES}

    @property
    def grid_steps(self) -> bool:
        """True when every range carries a step (a regular grid is added)."""
        return all(len(self.ranges[n]) == 3 for n in INPUT_NAMES)

    @classmethod
    def from_options(cls, options: dict | None, *, where: str = "[options.aero_training_data]"):
        """Options from a car.toml table: range keys (:func:`ranges_from_options`) and the fields.

        Raises
        ------
        StageError
            An unknown key (naming ``where``) or a bad value.
        """
        options = dict(options or {})
        range_keys = {k for k in options if any(k == n or k.startswith(n + "_") for n in INPUT_NAMES)}
        known = {f.name for f in fields(cls)} - {"ranges"}
        unknown = sorted(set(options) - range_keys - known)
        if unknown:
            raise StageError(
                f"{where} {unknown} unknown; expected <input>_<unit> = [min, max] (or "
                f"[min, max, step]) for inputs {list(INPUT_NAMES)} and some of {sorted(known)}"
            )
        ranges = ranges_from_options({k: options[k] for k in range_keys})
        return cls(ranges=ranges, **{k: v for k, v in options.items() if k in known})

    def to_dict(self) -> dict:
        """JSON-ready form (ranges as lists) [SI]."""
        return {
            "ranges": {n: list(map(float, r)) for n, r in self.ranges.items()},
            "map_nodes": self.map_nodes,
            "n_interior_points": int(self.n_interior_points),
            "interior_sampling": self.interior_sampling,
            "sampling_seed": int(self.sampling_seed),
            "chunk_size": int(self.chunk_size),
        }


#: Column of the training table marking map nodes (1) and other points (0).
MAP_NODE_COLUMN = "map_node"


def map_nodes_inside(axes: dict, box: dict) -> np.ndarray:
    """Every node of the map inside a box (row-major, the last input fastest).

    Parameters
    ----------
    axes : dict
        Map axes [SI] (``AeroMap.axes``), in the order of ``INPUT_NAMES``.
    box : dict
        ``name -> (min, max)`` [SI].

    Returns
    -------
    ndarray, shape (n, 5)
        Node coordinates [SI].
    """
    inside = []
    for n in INPUT_NAMES:
        a = np.asarray(axes[n], dtype=float)
        lo, hi = box[n][0], box[n][1]
        tol = 1e-9 * max(1.0, abs(lo), abs(hi))
        inside.append(a[(a >= lo - tol) & (a <= hi + tol)])
    if any(v.size == 0 for v in inside):
        return np.empty((0, len(INPUT_NAMES)))
    return np.array(list(itertools.product(*inside)), dtype=float)


def interior_points(box: dict, n: int, *, sampling: str = "sobol", seed: int = 0) -> np.ndarray:
    """Space-filling points inside a box, seeded (the same arguments give the same points).

    Parameters
    ----------
    box : dict
        ``name -> (min, max)`` [SI].
    n : int
        Number of points.
    sampling : {"sobol", "lhs"}
        Scrambled Sobol sequence in sequence order (its first ``2**k`` points form a balanced
        set) or a Latin hypercube.
    seed : int
        Seed of the scrambling / permutation.

    Returns
    -------
    ndarray, shape (n, 5)
        Points [SI].

    References
    ----------
    Sobol', I. M. (1967). USSR Comput. Math. Math. Phys. 7(4), 86-112. doi:10.1016/0041-5553(67)90144-9
    """
    import warnings

    from scipy.stats import qmc

    lo = np.array([box[k][0] for k in INPUT_NAMES], dtype=float)
    hi = np.array([box[k][1] for k in INPUT_NAMES], dtype=float)
    if n == 0:
        return np.empty((0, len(INPUT_NAMES)))
    if sampling == "sobol":
        with warnings.catch_warnings():  # balance is only exact for powers of two; any n is allowed
            warnings.simplefilter("ignore", UserWarning)
            u = qmc.Sobol(len(lo), scramble=True, rng=np.random.default_rng(seed)).random(n)
    elif sampling == "lhs":
        u = qmc.LatinHypercube(len(lo), rng=np.random.default_rng(seed)).random(n)
    else:
        raise StageError(f"interior_sampling = {sampling!r}; expected 'sobol' or 'lhs'")
    return lo + (hi - lo) * u


def build_training_points(options: TrainingDataOptions | None = None, map_axes: dict | None = None):
    """The training points: map nodes in the box, the optional grid, then the interior points.

    Parameters
    ----------
    options : TrainingDataOptions, optional
        Box, sizes and seed (default ``TrainingDataOptions()``).
    map_axes : dict, optional
        The map's axes [SI] (``AeroMap.axes``); needed when ``options.map_nodes``. The box is
        checked against them.

    Returns
    -------
    pandas.DataFrame
        Columns ``INPUT_NAMES`` [SI] and ``map_node`` (1 for a map node, else 0 [1]); map nodes
        first, then grid points that are not map nodes, then the interior points in sequence order.

    Raises
    ------
    StageError
        ``map_nodes`` without the map's axes, a box outside the map, an empty set of points.
    """
    import pandas as pd

    opt = options or TrainingDataOptions()
    box = opt.box
    if map_axes is not None:
        check_ranges_inside(box, map_axes)
    parts, node_flag = [], []
    if opt.map_nodes:
        if map_axes is None:
            raise StageError(
                "training-data option map_nodes = true needs the map's axes (domain); expected "
                "the aero map, or map_nodes = false"
            )
        nodes = map_nodes_inside(map_axes, box)
        parts.append(nodes)
        node_flag.append(np.ones(len(nodes)))
    if opt.grid_steps:
        grid = build_input_table(opt.ranges).to_numpy()
        if opt.map_nodes and len(parts[0]):
            key = {tuple(np.round(p, 12)) for p in parts[0]}
            grid = grid[[tuple(np.round(p, 12)) not in key for p in grid]]
        parts.append(grid)
        node_flag.append(np.zeros(len(grid)))
    inner = interior_points(
        box, int(opt.n_interior_points), sampling=opt.interior_sampling, seed=int(opt.sampling_seed)
    )
    parts.append(inner)
    node_flag.append(np.zeros(len(inner)))
    pts = np.vstack(parts)
    if len(pts) == 0:
        raise StageError(
            f"training-data options give no points (map_nodes = {opt.map_nodes}, n_interior_points = "
            f"{opt.n_interior_points}, no grid steps); expected at least one source of points"
        )
    table = pd.DataFrame(pts, columns=list(INPUT_NAMES))
    table[MAP_NODE_COLUMN] = np.concatenate(node_flag)
    return table


def _series(points: np.ndarray, in_vars, in_units) -> np.ndarray:
    arr = np.empty(len(points), dtype=[("time", float)] + [(v, float) for v in in_vars])
    arr["time"] = np.arange(len(points), dtype=float)
    for j, (v, u) in enumerate(zip(in_vars, in_units)):
        arr[v] = _to_fmu(points[:, j], u)
    return arr


def evaluate_map_fmu(
    fmu_path,
    mapping,
    points,
    *,
    n_jobs: int = 1,
    chunk_size: int = DEFAULTS["chunk_size"],
    dask_address: str | None = None,
    progress=None,
    outputs=OUTPUT_NAMES,
    chunk_cache=None,
) -> np.ndarray:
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
        Fan-out (see :func:`carparam.fmu.batch.run_batch`); ``progress(done_points, total_points)``.
    outputs : sequence of str
        Outputs wanted.
    chunk_cache : path, optional
        Folder of finished FMU runs (see :func:`carparam.fmu.batch.run_batch`): a rerun after a crash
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
    from carparam.fmu.batch import run_batch

    sig = _resolve_mapping(mapping)
    missing = [n for n in (*INPUT_NAMES, *outputs) if n not in sig]
    if missing:
        raise StageError(
            f"aero mapping lacks {missing}; expected entries for the inputs {list(INPUT_NAMES)} "
            f"and outputs {list(outputs)} (have {sorted(sig)})"
        )
    points = np.atleast_2d(np.asarray(points, dtype=float))
    in_vars = [sig[n].variable for n in INPUT_NAMES]
    out_vars = [sig[n].variable for n in outputs]
    flag_var = sig[OUT_OF_RANGE].variable if OUT_OF_RANGE in sig else None
    record = out_vars + ([flag_var] if flag_var else []) + in_vars
    starts, sizes, cases = _chunk_cases(points, max(1, int(chunk_size)), in_vars, [sig[n].unit for n in INPUT_NAMES])
    cum = np.cumsum([0] + sizes)
    cb = None if progress is None else (lambda done, total: progress(int(cum[done]), len(points)))
    extra: dict[str, Any] = {} if chunk_cache is None else {"chunk_cache": str(chunk_cache)}
    if hasattr(mapping, "run_limits"):
        extra.update(mapping.run_limits())
    results = run_batch(
        fmu_path,
        cases,
        output=record,
        n_jobs=n_jobs,
        chunk_size=1,
        dask_address=dask_address,
        progress=cb,
        start_time=0.0,
        step_size=1.0,
        **extra,
    )
    out = np.empty((len(points), len(outputs)))
    for s, n, res in zip(starts, sizes, results):
        rows = _checked_chunk(fmu_path, res, points[s : s + n], s, sig, flag_var)
        for j, (v, nm) in enumerate(zip(out_vars, outputs)):
            out[s : s + n, j] = _from_fmu(np.asarray(rows[v], float), sig[nm].unit)
    return out


def _chunk_cases(points: np.ndarray, chunk_size: int, in_vars: list, in_units: list):
    """``(starts, sizes, cases)``: one FMU run per chunk of ``chunk_size`` points, one point per second."""
    from carparam.fmu.batch import BatchCase

    starts = list(range(0, len(points), chunk_size))
    cases = [
        BatchCase(
            inputs=_series(points[s : s + chunk_size], in_vars, in_units),
            stop_time=float(len(points[s : s + chunk_size])),
        )
        for s in starts
    ]
    sizes = [len(points[s : s + chunk_size]) for s in starts]
    return starts, sizes, cases


def _checked_chunk(fmu_path, res: np.ndarray, want: np.ndarray, s: int, sig: dict, flag_var: str | None):
    """The rows of one chunk's run that hold its points (``want``, the first at index ``s``), checked.

    Raises FmuError where the rows or the recorded inputs do not match the points, StageError where
    the FMU flags a point out of range.
    """
    n = len(want)
    rows = res[1 : n + 1]
    if len(rows) != n:
        raise FmuError(f"{fmu_path}: a chunk of {n} points returned {len(res)} rows; expected {n + 1}")
    in_vars = [sig[nm].variable for nm in INPUT_NAMES]
    in_units = [sig[nm].unit for nm in INPUT_NAMES]
    got_in = np.column_stack([_from_fmu(np.asarray(rows[v], float), u) for v, u in zip(in_vars, in_units)])
    if not np.allclose(got_in, want, rtol=1e-9, atol=1e-12):
        k = int(np.argmax(np.any(~np.isclose(got_in, want, rtol=1e-9, atol=1e-12), axis=1)))
        raise FmuError(
            f"{fmu_path}: recorded inputs after step {k + 1} are {got_in[k].tolist()}; expected "
            f"point {s + k} = {want[k].tolist()} (input timing of the host/FMU differs)"
        )
    if flag_var is not None:
        flagged = np.flatnonzero(np.asarray(rows[flag_var]) != 0)
        if flagged.size:
            k = int(flagged[0])
            raise StageError(
                f"{fmu_path}: the map FMU flags {flagged.size} points out of range, first point "
                f"{s + k} = "
                + ", ".join(f"{nm} {v:.6g}" for nm, v in zip(INPUT_NAMES, want[k]))
                + "; expected training ranges inside the map's axes (no extrapolation)"
            )
    return rows


def generate_training_data(
    fmu_path,
    mapping,
    options: TrainingDataOptions | dict | None = None,
    *,
    n_jobs: int = DEFAULTS["n_jobs"],
    chunk_size: int | None = None,
    dask_address: str | None = None,
    progress=None,
    domain: dict | None = None,
    outputs=OUTPUT_NAMES,
    chunk_cache=None,
):
    """Training table: the training points (:func:`build_training_points`) through the map FMU.

    Parameters
    ----------
    fmu_path : path
        The aero-map FMU (5 inputs, 6 outputs, optional ``out_of_range`` flag).
    mapping : ExperimentMapping or dict
        Semantic name -> FMU variable for ``INPUT_NAMES``, the outputs and optionally
        ``out_of_range`` (checked: flagged points raise).
    options : TrainingDataOptions or dict, optional
        Box, map nodes, interior points (default ``TrainingDataOptions()``). A plain dict of
        ``name -> (start, stop, step)`` [SI] is a regular grid alone (no map nodes, no interior
        points).
    n_jobs : int
        Local processes.
    chunk_size : int, optional
        Points per FMU run (default ``options.chunk_size``).
    dask_address : str, optional
        Dask scheduler to fan chunks out to.
    progress : callable, optional
        ``progress(done_points, total_points)``.
    domain : dict, optional
        The map's axes (``AeroMap.axes``) [SI]: the box is checked against them before anything
        runs, and the map nodes come from them (needed when ``options.map_nodes``). Without it,
        the corners of the box are run first and checked with the FMU's ``out_of_range`` flag
        (when mapped).
    outputs : sequence of str
        Outputs to record.
    chunk_cache : path, optional
        Folder of finished FMU runs, reused after a crash (see :func:`carparam.fmu.batch.run_batch`).

    Returns
    -------
    pandas.DataFrame
        Columns ``INPUT_NAMES``, ``map_node`` [1], then ``outputs`` [SI]; one row per point.

    Raises
    ------
    StageError
        Bad options, a box outside the map, ``map_nodes`` without the map's axes, mapping keys
        missing.
    FmuError
        FMU problems (missing variables with the closest names, failed runs).
    """
    opt = _training_options(options)
    chunk_size = opt.chunk_size if chunk_size is None else chunk_size
    table = _checked_training_points(opt, domain)
    if OUT_OF_RANGE in _resolve_mapping(mapping):  # cheap pre-check: the 32 corners of the box in one run
        corners = np.array(list(itertools.product(*[opt.box[n] for n in INPUT_NAMES])))
        evaluate_map_fmu(fmu_path, mapping, corners, n_jobs=1, chunk_size=len(corners), outputs=outputs[:1])
    values = evaluate_map_fmu(
        fmu_path,
        mapping,
        table[list(INPUT_NAMES)].to_numpy(),
        n_jobs=n_jobs,
        chunk_size=chunk_size,
        dask_address=dask_address,
        progress=progress,
        outputs=outputs,
        chunk_cache=chunk_cache,
    )
    for j, n in enumerate(outputs):
        table[n] = values[:, j]
    return table


def _checked_training_points(opt: TrainingDataOptions, domain: dict | None):
    """The training points of ``opt`` (:func:`build_training_points`), its box checked inside ``domain`` first.

    Raises StageError for a box outside the map's axes or ``map_nodes`` without them.
    """
    if domain is not None:
        check_ranges_inside(opt.box, domain)
    if opt.map_nodes and domain is None:
        raise StageError(
            "training-data option map_nodes = true needs the map's axes as domain "
            "(AeroMap.axes); expected them, or map_nodes = false"
        )
    return build_training_points(opt, domain)


def _training_options(options) -> TrainingDataOptions:
    """``options`` as :class:`TrainingDataOptions` (None: the defaults; a dict of ranges: a grid alone)."""
    if options is None:
        return TrainingDataOptions()
    if isinstance(options, TrainingDataOptions):
        return options
    opt = TrainingDataOptions(ranges=dict(options), map_nodes=False, n_interior_points=0)
    if not opt.grid_steps:
        raise StageError(
            f"training ranges {dict(options)} without steps; expected (start, stop, step) per "
            "input for a grid, or TrainingDataOptions for map nodes and interior points"
        )
    return opt


#: Mapping of the reference car's map FMU (variables named as the semantic names, SI units).
REFERENCE_MAPPING = {n: n for n in (*INPUT_NAMES, *OUTPUT_NAMES, OUT_OF_RANGE)}
