"""Sensitivity study (thesis section 7.2.2): network size and training-set size vs error and time.

Two sweeps on one training table, every other option equal (seed, split rule, optimiser):

- ``neurons``: one network per entry of ``nodes`` (nodes of each hidden layer), trained on the
  whole table;
- ``training_size``: the default network trained on the map nodes plus the first ``size``
  interior points of the table (the table's interior points are a Sobol sequence in sequence
  order, so each prefix of ``2**k`` points is itself a balanced space-filling set).

Each row reports the training time, the held-out error and, with the map given, the off-grid
error against multilinear interpolation over the training box (mean / p99 / max, the largest
over the coefficients, % of range), and the network's parameter count (its evaluation cost).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from carparam.aero.defaults import DEFAULTS
from carparam.aero.training import MAP_NODE_COLUMN, TrainingOptions, train_network
from carparam.errors import StageError

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class SensitivityResult:
    """Outcome of :func:`run_sensitivity_study`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per training: ``study`` (``"neurons"`` or ``"training_size"``), ``nodes`` (per
        hidden layer), ``n_interior_points``, ``n_points`` (rows trained on, held-out ones
        included), ``n_parameters``, ``training_time_s`` [s], ``validation_accuracy_pct`` (100 -
        mean abs held-out error in % of range, averaged over outputs) [%],
        ``validation_rms_pct`` (mean over outputs) [%], ``validation_p99_pct`` and
        ``validation_max_pct`` (largest over outputs) [%], with the map ``offgrid_mean_pct``,
        ``offgrid_p99_pct``, ``offgrid_max_pct`` (largest over outputs, training box) [%],
        ``iterations``, ``stop_reason``.
    results : list of TrainingResult
        The trainings, in row order.
    """

    table: pd.DataFrame
    results: list


def _n_parameters(layer_sizes) -> int:
    return int(sum((a + 1) * b for a, b in zip(layer_sizes[:-1], layer_sizes[1:])))


def run_sensitivity_study(
    table,
    nodes=DEFAULTS["sensitivity_nodes"],
    options: TrainingOptions | None = None,
    *,
    sizes=None,
    map_axes: dict | None = None,
    map_tables: dict | None = None,
    n_hidden_layers: int = 2,
    n_offgrid_points: int = DEFAULTS["n_offgrid_points"],
    progress=None,
) -> SensitivityResult:
    """Train one network per size and per training-set size; tabulate error and training time.

    Parameters
    ----------
    table : pandas.DataFrame
        Training data (see :func:`train_network`); for ``sizes``, with the ``map_node`` column
        and the interior points in sequence order (as :func:`generate_training_data` writes it).
    nodes : sequence of int
        Nodes of each hidden layer, one network per entry (the ``neurons`` sweep).
    options : TrainingOptions, optional
        Everything but ``hidden_layers`` in the ``neurons`` sweep; the ``training_size`` sweep
        uses these options as they are.
    sizes : sequence of int, optional
        Interior points of the ``training_size`` sweep (none when omitted).
    map_axes, map_tables : dict, optional
        The map [SI]: with it, each network's off-grid error over its training box is measured.
    n_hidden_layers : int
        Hidden layers of each network of the ``neurons`` sweep.
    n_offgrid_points : int
        Random points of the off-grid measurement.
    progress : callable, optional
        ``progress(done_networks, total_networks)`` after each training.

    Returns
    -------
    SensitivityResult

    Raises
    ------
    StageError
        A size larger than the table's interior points, or a table without ``map_node`` for
        ``sizes``.
    """
    import pandas as pd

    base = options or TrainingOptions()
    nodes, sizes = [int(n) for n in nodes], [int(n) for n in (sizes or ())]
    runs = [("neurons", dataclasses.replace(base, hidden_layers=(n,) * n_hidden_layers), table) for n in nodes]
    runs += [("training_size", base, tab) for tab in _training_size_tables(table, sizes)]
    rows, results = [], []
    for study, opt, tab in runs:
        res = train_network(tab, opt)
        row = _study_row(study, opt, tab, res)
        if map_axes is not None and map_tables is not None:
            row.update(_offgrid_errors(res.network, map_axes, map_tables, n_offgrid_points))
        row.update({"iterations": int(res.iterations[-1]), "stop_reason": res.stop_reason})
        rows.append(row)
        results.append(res)
        if progress is not None:
            progress(len(results), len(runs))
    return SensitivityResult(table=pd.DataFrame(rows), results=results)


def _training_size_tables(table, sizes: list[int]) -> list:
    """One table per size: every map node plus the first ``size`` interior points (in sequence order).

    Raises StageError for a table without the ``map_node`` column or a size above its interior points.
    """
    if not sizes:
        return []
    if MAP_NODE_COLUMN not in table.columns:
        raise StageError(
            f"training-set sizes need the table's {MAP_NODE_COLUMN!r} column; expected a table "
            "from generate_training_data"
        )
    interior = np.flatnonzero(table[MAP_NODE_COLUMN].to_numpy() != 1.0)
    too_big = [s for s in sizes if s > len(interior)]
    if too_big:
        raise StageError(
            f"training-set sizes {too_big} exceed the table's {len(interior)} interior points; "
            f"expected sizes <= {len(interior)} (or more n_interior_points)"
        )
    keep_always = np.flatnonzero(table[MAP_NODE_COLUMN].to_numpy() == 1.0)
    return [table.iloc[np.sort(np.concatenate([keep_always, interior[:s]]))].reset_index(drop=True) for s in sizes]


def _study_row(study: str, opt: TrainingOptions, tab, res) -> dict:
    """The study table's row of one trained network: its size, its data, its time and validation errors."""
    n_interior = int((tab[MAP_NODE_COLUMN] != 1.0).sum()) if MAP_NODE_COLUMN in tab.columns else len(tab)
    return {
        "study": study,
        "nodes": int(opt.hidden_layers[0]),
        "n_interior_points": n_interior,
        "n_points": int(len(tab)),
        "n_parameters": _n_parameters(res.network.layer_sizes),
        "training_time_s": res.training_time_s,
        "validation_accuracy_pct": res.validation_accuracy_pct,
        "validation_rms_pct": float(np.mean(list(res.validation_rms_pct.values()))),
        "validation_p99_pct": float(max(res.validation_p99_pct.values())),
        "validation_max_pct": float(max(res.validation_max_pct.values())),
    }


def _offgrid_errors(net, map_axes: dict, map_tables: dict, n_offgrid_points: int) -> dict:
    """The network's off-grid errors against the map: the largest mean, p99 and max over the coefficients [%]."""
    from carparam.aero.validation import ValidationOptions, validate_network

    val = validate_network(net, map_axes, map_tables, None, ValidationOptions(n_offgrid_points=n_offgrid_points))
    off = val.metrics["offgrid"]
    return {f"offgrid_{key}": float(max(v[key] for v in off.values())) for key in ("mean_pct", "p99_pct", "max_pct")}
