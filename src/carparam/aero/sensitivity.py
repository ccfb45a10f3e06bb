"""Sensitivity study: nodes per hidden layer vs validation accuracy vs training time."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from carparam.aero.defaults import DEFAULTS
from carparam.aero.training import TrainingOptions, train_network


@dataclass(frozen=True)
class SensitivityResult:
    """Outcome of :func:`run_sensitivity_study`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per network size: ``nodes``, ``training_time_s`` [s], ``validation_accuracy_pct``
        (100 - mean abs validation error in % of range, averaged over outputs) [%],
        ``validation_rms_pct`` (mean over outputs) [%], ``validation_p99_pct`` (max over outputs of
        the p99 abs validation error) [%], ``iterations``, ``stop_reason``.
    results : list of TrainingResult
        The trainings, in row order.
    """

    table: object
    results: list


def run_sensitivity_study(table, nodes=DEFAULTS["sensitivity_nodes"], options: TrainingOptions | None = None,
                          *, n_hidden_layers: int = 2, progress=None) -> SensitivityResult:
    """Train one network per size and tabulate accuracy and training time.

    Parameters
    ----------
    table : pandas.DataFrame
        Training data (see :func:`train_network`).
    nodes : sequence of int
        Nodes of each hidden layer, one network per entry.
    options : TrainingOptions, optional
        Everything but ``hidden_layers`` (same seed and split for every size).
    n_hidden_layers : int
        Hidden layers of each network.
    progress : callable, optional
        ``progress(done_networks, total_networks)`` after each training.

    Returns
    -------
    SensitivityResult
    """
    import pandas as pd

    base = options or TrainingOptions()
    nodes = list(nodes)
    rows, results = [], []
    for n in nodes:
        opt = dataclasses.replace(base, hidden_layers=(int(n),) * n_hidden_layers)
        res = train_network(table, opt)
        x = table[list(opt.input_names)].to_numpy(float)
        y = table[list(opt.output_names)].to_numpy(float)
        from carparam.aero.training import _split
        _, i_val = _split(len(x), opt.validation_fraction, opt.seed)
        rng = np.asarray(res.network.output_max) - np.asarray(res.network.output_min)
        e = np.abs(res.network.evaluate(x[i_val]) - y[i_val]) / np.where(rng > 0, rng, 1.0) * 100
        rows.append({"nodes": int(n), "training_time_s": res.training_time_s,
                     "validation_accuracy_pct": res.validation_accuracy_pct,
                     "validation_rms_pct": float(np.mean(list(res.validation_rms_pct.values()))),
                     "validation_p99_pct": float(np.max(np.percentile(e, 99, axis=0))),
                     "iterations": int(res.iterations[-1]), "stop_reason": res.stop_reason})
        results.append(res)
        if progress is not None:
            progress(len(results), len(nodes))
    return SensitivityResult(table=pd.DataFrame(rows), results=results)
