"""Plots of the aero module, written as PNGs into a given folder (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

from carparam.io.figures import save_figure


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_training_curve(result, folder, *, name: str = "training_curve.png") -> Path:
    """Training and validation loss against iteration (log scale); returns the PNG path."""
    plt = _plt()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.semilogy(result.iterations, result.train_losses, label="training")
    ax.semilogy(result.iterations, result.validation_losses, label="validation")
    ax.axvline(result.best_iteration, color="0.5", ls=":", label=f"kept (step {result.best_iteration})")
    phases = list(getattr(result, "phases", []) or [])
    if "adam" in phases and "lbfgs" in phases:
        switch = result.iterations[phases.index("lbfgs") - 1]
        ax.axvline(switch, color="0.3", ls="--", lw=0.8, label="Adam -> L-BFGS")
    ax.set_xlabel("step (Adam epochs, then L-BFGS iterations)")
    ax.set_ylabel("MSE of outputs scaled to [-1, 1] [1]")
    ax.set_title(
        f"Aero network {'-'.join(str(n) for n in result.network.layer_sizes)}: "
        f"{result.iterations[-1] if len(result.iterations) else 0} steps, kept step {result.best_iteration}",
        fontsize=10,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = folder / name
    save_figure(fig, path, dpi=110)
    return path


def plot_lap_comparison(validation, folder, *, prefix: str = "lap_") -> list[Path]:
    """One time-trace PNG per lap coefficient: network vs interpolation vs logged (like the seed)."""
    plt = _plt()
    if validation.lap is None:
        return []
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lap = validation.lap
    paths = []
    coefs = [c[: -len("_logged")] for c in lap.columns if c.endswith("_logged")]
    for c in coefs:
        fig, ax = plt.subplots(figsize=(9.0, 3.6))
        ax.plot(lap["time"], lap[f"{c}_logged"], color="0.6", lw=0.8, label="logged")
        ax.plot(lap["time"], lap[f"{c}_interpolation"], color="C0", lw=1.2, label="interpolation")
        ax.plot(lap["time"], lap[f"{c}_network"], color="C3", lw=1.0, ls="--", label="neural network")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{c} [m2]")
        m = validation.metrics["lap"]["network_vs_interpolation"][c]
        ax.set_title(f"{c}: network vs interpolation, mean {m['mean_pct']:.2f} %, max {m['max_pct']:.2f} % of range")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        path = folder / f"{prefix}{c}.png"
        save_figure(fig, path, dpi=110)
        paths.append(path)
    return paths


def plot_offgrid_errors(validation, folder, *, name: str = "offgrid_errors.png") -> Path:
    """Bar chart of mean / p99 / max off-grid error per coefficient [% of range]."""
    import numpy as np

    plt = _plt()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    m = validation.metrics["offgrid"]
    names = list(m)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for k, (key, label) in enumerate((("mean_pct", "mean"), ("p99_pct", "p99"), ("max_pct", "max"))):
        ax.bar(x + (k - 1) * 0.27, [m[n][key] for n in names], width=0.27, label=label)
    ax.set_xticks(x, names)
    ax.set_ylabel("|network - interpolation| [% of range]")
    ax.set_title(f"Off-grid error, {validation.metrics['n_offgrid_points']} random points")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = folder / name
    save_figure(fig, path, dpi=110)
    return path


def plot_sensitivity(study, folder, *, name: str = "sensitivity.png") -> Path:
    """Error and training time against neurons per layer and against training-set size.

    One panel per sweep of the study (``neurons``, ``training_size``), as the thesis's figure 30:
    the error on the left axis (off-grid p99 and max over the training box when the study had the
    map, else the held-out p99 and max; the largest over the coefficients, % of range), the
    training time on the right axis [s]. Returns the PNG path.
    """
    plt = _plt()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    t = study.table
    if "study" not in t.columns:
        t = t.assign(study="neurons")
    offgrid = "offgrid_p99_pct" in t.columns
    p99, mx = ("offgrid_p99_pct", "offgrid_max_pct") if offgrid else ("validation_p99_pct", "validation_max_pct")
    what = "off-grid, training box" if offgrid else "held-out points"
    sweeps = [
        (s, x, lab)
        for s, x, lab in (
            ("neurons", "nodes", "neurons per hidden layer (2 layers)"),
            ("training_size", "n_interior_points", "interior training points (+ map nodes)"),
        )
        if (t["study"] == s).any()
    ]
    fig, axes = plt.subplots(1, len(sweeps), figsize=(6.0 * len(sweeps), 4.2), squeeze=False)
    for ax, (s, x, label) in zip(axes[0], sweeps):
        r = t[t["study"] == s].sort_values(x)
        ax.plot(r[x], r[p99], "o-", color="C0", label="p99 error")
        ax.plot(r[x], r[mx], "^--", color="C0", alpha=0.6, label="max error")
        ax.set_xscale("log", base=2)
        ax.set_xticks(list(r[x]), [str(int(v)) for v in r[x]])
        ax.set_xlabel(label)
        ax.set_ylabel("error [% of range]", color="C0")
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax2 = ax.twinx()
        ax2.plot(r[x], r["training_time_s"], "s:", color="C1", label="training time")
        ax2.set_ylabel("training time [s]", color="C1")
        ax2.set_ylim(bottom=0)
        lines = ax.get_lines() + ax2.get_lines()
        ax.legend(lines, [ln.get_label() for ln in lines], loc="upper center", fontsize=8)
        ax.set_title(f"{label.split(' (')[0]}: error ({what}) and training time", fontsize=10)
    fig.tight_layout()
    path = folder / name
    save_figure(fig, path, dpi=110)
    return path
