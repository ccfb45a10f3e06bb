"""Validation of the aero network against multilinear interpolation of the map and a logged lap.

Errors are absolute errors as % of each coefficient's range, the range being the span of that
coefficient over the training data (``AeroNetwork.output_min/max``); reported as mean, p99 and
max. Off-grid points are uniform random points (seeded), almost surely off every grid, in two
boxes: the training box (the network's training domain) and the logged lap's bounding box (the
box of inputs the car actually covers), each against multilinear interpolation of the map.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from carparam.aero.defaults import DEFAULTS, INPUT_NAMES, LAP_OUTPUT_NAMES
from carparam.aero.maps import check_inside, interpolate_map, validate_map
from carparam.aero.network import AeroNetwork
from carparam.errors import InputFileError, StageError


@dataclass(frozen=True)
class ValidationOptions:
    """Options of :func:`validate_network`.

    Parameters
    ----------
    n_offgrid_points : int
        Random points inside each box (training box, lap box).
    seed : int
        Seed of the random points.
    lap_outputs : tuple of str
        Logged coefficients compared on the lap.
    """

    n_offgrid_points: int = DEFAULTS["n_offgrid_points"]
    seed: int = DEFAULTS["validation_seed"]
    lap_outputs: tuple = LAP_OUTPUT_NAMES


@dataclass(frozen=True)
class ValidationResult:
    """Outcome of :func:`validate_network`.

    Attributes
    ----------
    metrics : dict
        ``{"offgrid": {coef: {"mean_pct", "p99_pct", "max_pct"}}`` (training box),
        ``"offgrid_lap_box": {coef: {...}}`` (the lap's bounding box, with a lap),
        ``"training_box": {input: [min, max]}``, ``"lap_box": {input: [min, max]}`` [SI],
        ``"lap": {comparison: {coef: {...}}}``, ``"ranges": {coef: range [SI]}``,
        ``"n_offgrid_points"``, ``"n_lap_points"``, ``"lap_points_outside_training_domain"}``;
        comparisons are ``network_vs_interpolation``, ``network_vs_logged`` and
        ``interpolation_vs_logged``.
    offgrid_points : ndarray, shape (n, 5)
        The random points [SI].
    offgrid_interpolation, offgrid_network : ndarray, shape (n, n_outputs)
        Reference and network values there [SI].
    lap : pandas.DataFrame or None
        ``time`` then ``<coef>_logged``, ``<coef>_interpolation``, ``<coef>_network`` [SI].
    """

    metrics: dict
    offgrid_points: np.ndarray
    offgrid_interpolation: np.ndarray
    offgrid_network: np.ndarray
    lap: object = None
    output_names: tuple = field(default=())


def read_logged_lap(path):
    """Read a logged lap CSV (``#`` comment lines allowed) and check its columns.

    Read strictly (:mod:`carparam.io.csvfile`): duplicated headers, 0 rows, rows of another width
    (decimal commas), non-numeric values and a ``time`` column that is not strictly increasing
    (unsorted or repeated rows) are each one error naming the file and line.

    Raises
    ------
    InputFileError
        Unreadable file, a missing column, non-finite values, or a defect listed above.
    """
    from carparam.io.csvfile import check_increasing, numeric_column, read_csv_table

    what = "logged lap CSV"
    table = read_csv_table(path, what=what, comment="#")
    need = ["time", *INPUT_NAMES, *LAP_OUTPUT_NAMES]
    missing = [c for c in need if c not in table.columns]
    if len(missing) == len(need):
        # none of the expected columns: maybe not a logged lap at all; echo none of its content
        raise InputFileError(
            f"{what}: none of the expected columns {need} in the header; expected a logged lap",
            path,
            table.attrs["header_line"],
        )
    if missing:
        raise InputFileError(
            f"logged lap lacks column(s) {missing}; expected {need} (have {list(table.columns)})", path
        )
    df = table.copy()
    for c in table.columns:
        if c in need:
            df[c] = numeric_column(table, c, what=what)
    check_increasing(table, df["time"].to_numpy(dtype=float), column="time", what=what)
    check_logged_lap(df, path=path)
    return df


def check_logged_lap(df, *, outputs=LAP_OUTPUT_NAMES, path=None) -> None:
    """Raise :class:`InputFileError` if a logged lap lacks a column or holds NaN."""
    need = ["time", *INPUT_NAMES, *outputs]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise InputFileError(f"logged lap lacks column(s) {missing}; expected {need} (have {list(df.columns)})", path)
    for c in need:
        v = np.asarray(df[c], dtype=float)
        if not np.all(np.isfinite(v)):
            k = int(np.flatnonzero(~np.isfinite(v))[0])
            raise InputFileError(f"logged lap column {c} row {k} = {v[k]}; expected a finite number", path)


def error_stats(predicted, reference, value_range) -> dict:
    """Mean, p99 and max absolute error, as % of ``value_range`` (per column)."""
    e = np.abs(np.asarray(predicted) - np.asarray(reference)) / np.asarray(value_range) * 100.0
    return {"mean_pct": np.mean(e, axis=0), "p99_pct": np.percentile(e, 99, axis=0), "max_pct": np.max(e, axis=0)}


def _per_coef(stats: dict, names) -> dict:
    return {n: {k: float(v[j]) for k, v in stats.items()} for j, n in enumerate(names)}


def validate_network(
    network: AeroNetwork, map_axes: dict, map_tables: dict, logged_lap_df=None, options: ValidationOptions | None = None
) -> ValidationResult:
    """Compare the network with multilinear interpolation off the grid and on a logged lap.

    Parameters
    ----------
    network : AeroNetwork
        Trained network (its training domain and output ranges are used).
    map_axes, map_tables : dict
        The map as plain arrays [SI] (``AeroMap.axes``, ``AeroMap.tables``).
    logged_lap_df : pandas.DataFrame, optional
        ``time``, the five inputs and logged ``Cx, Czf, Czr`` [SI]; skipped when None.
    options : ValidationOptions, optional

    Returns
    -------
    ValidationResult

    Raises
    ------
    InputFileError
        A map with NaN / non-monotone axes, a lap missing a column, lap points outside the map.
    StageError
        The network's training domain leaves the map, or an output the map does not have.
    """
    opt = options or ValidationOptions()
    names, lo, hi = _checked_network(network, map_axes, map_tables)
    rng = np.random.default_rng(opt.seed)
    pts = lo + (hi - lo) * rng.random((opt.n_offgrid_points, len(lo)))
    ref = interpolate_map(map_axes, map_tables, pts, names=names)
    net = network.evaluate(pts)
    value_range = np.asarray(network.output_max, float) - np.asarray(network.output_min, float)
    value_range = np.where(value_range > 0, value_range, 1.0)
    metrics = {
        "offgrid": _per_coef(error_stats(net, ref, value_range), names),
        "training_box": {n: [float(a), float(b)] for n, a, b in zip(INPUT_NAMES, lo, hi)},
        "ranges": dict(zip(names, value_range.tolist())),
        "n_offgrid_points": int(opt.n_offgrid_points),
    }
    lap = None
    if logged_lap_df is not None:
        lap_metrics, lap = _lap_comparison(network, map_axes, map_tables, logged_lap_df, opt, value_range, (lo, hi))
        metrics.update(lap_metrics)
    return ValidationResult(
        metrics=metrics, offgrid_points=pts, offgrid_interpolation=ref, offgrid_network=net, lap=lap, output_names=names
    )


def _checked_network(network: AeroNetwork, map_axes: dict, map_tables: dict):
    """``(output names, training-domain low, high)`` of a network the map can validate.

    Raises InputFileError for a bad map, StageError for other inputs, an output the map lacks or a
    training domain leaving the map.
    """
    validate_map(map_axes, map_tables)
    names = tuple(network.output_names)
    if tuple(network.input_names) != INPUT_NAMES:
        raise StageError(f"network inputs {list(network.input_names)}; expected {list(INPUT_NAMES)}")
    unknown = [n for n in names if n not in map_tables]
    if unknown:
        raise StageError(f"network outputs {unknown} are not tables of the map ({sorted(map_tables)})")
    lo, hi = np.asarray(network.input_min, float), np.asarray(network.input_max, float)
    try:
        check_inside(map_axes, np.vstack([lo, hi]), what="training-domain corner")
    except InputFileError as exc:
        raise StageError(f"the network's training domain leaves the map: {exc}") from None
    return names, lo, hi


def _lap_comparison(
    network: AeroNetwork,
    map_axes: dict,
    map_tables: dict,
    logged_lap_df,
    opt: ValidationOptions,
    value_range,
    training_box,
) -> tuple[dict, object]:
    """The logged lap's metrics (network, interpolation and log against each other; the lap's box) and its table."""
    import pandas as pd

    names = tuple(network.output_names)
    lo, hi = training_box
    check_logged_lap(logged_lap_df, outputs=opt.lap_outputs)
    lap_pts = logged_lap_df[list(INPUT_NAMES)].to_numpy(dtype=float)
    idx = [names.index(c) for c in opt.lap_outputs]
    li = interpolate_map(map_axes, map_tables, lap_pts, names=opt.lap_outputs)
    ln = network.evaluate(lap_pts)[:, idx]
    logged = logged_lap_df[list(opt.lap_outputs)].to_numpy(dtype=float)
    r = value_range[idx]
    metrics: dict = {}
    metrics["lap"] = {
        "network_vs_interpolation": _per_coef(error_stats(ln, li, r), opt.lap_outputs),
        "network_vs_logged": _per_coef(error_stats(ln, logged, r), opt.lap_outputs),
        "interpolation_vs_logged": _per_coef(error_stats(li, logged, r), opt.lap_outputs),
    }
    metrics["n_lap_points"] = int(len(lap_pts))
    lap_lo, lap_hi = lap_pts.min(axis=0), lap_pts.max(axis=0)
    metrics["lap_box"] = {n: [float(a), float(b)] for n, a, b in zip(INPUT_NAMES, lap_lo, lap_hi)}
    # off-grid points in the lap's bounding box (inside the map: the lap's points are)
    box_pts = lap_lo + (lap_hi - lap_lo) * np.random.default_rng(opt.seed + 1).random(
        (opt.n_offgrid_points, len(lap_lo))
    )
    metrics["offgrid_lap_box"] = _per_coef(
        error_stats(
            network.evaluate(box_pts), interpolate_map(map_axes, map_tables, box_pts, names=names), value_range
        ),
        names,
    )
    metrics["lap_box_inside_training_box"] = bool(np.all(lap_lo >= lo - 1e-12) and np.all(lap_hi <= hi + 1e-12))
    metrics["lap_points_outside_training_domain"] = int(np.sum(~network.inside_domain(lap_pts)))
    cols = {"time": logged_lap_df["time"].to_numpy(dtype=float)}
    for j, c in enumerate(opt.lap_outputs):
        cols[f"{c}_logged"] = logged[:, j]
        cols[f"{c}_interpolation"] = li[:, j]
        cols[f"{c}_network"] = ln[:, j]
    return metrics, pd.DataFrame(cols)
