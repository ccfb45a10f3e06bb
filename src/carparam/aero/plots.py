"""Plots of the aero module, written as PNGs into a given folder (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

from carparam.figures import save_figure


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
    ax.axvline(result.best_iteration, color="0.5", ls=":", label=f"kept (iteration {result.best_iteration})")
    ax.set_xlabel("iteration" if result.options.optimizer == "lbfgs" else "epoch")
    ax.set_ylabel("MSE of standardised outputs [1]")
    ax.set_title(f"Aero network {'-'.join(str(n) for n in result.network.layer_sizes)}: {result.stop_reason}, "
                 f"{result.training_time_s:.1f} s")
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
    coefs = [c[:-len("_logged")] for c in lap.columns if c.endswith("_logged")]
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
    """Validation accuracy and training time against nodes per layer (like the seed's figure)."""
    plt = _plt()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    t = study.table
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(t["nodes"], t["validation_accuracy_pct"], "o-", color="C0")
    ax.set_xlabel("nodes per hidden layer (2 layers)")
    ax.set_ylabel("validation accuracy [%]", color="C0")
    ax2 = ax.twinx()
    ax2.plot(t["nodes"], t["training_time_s"], "s--", color="C1")
    ax2.set_ylabel("training time [s]", color="C1")
    ax.set_title("Aero network sensitivity: size vs accuracy vs training time")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = folder / name
    save_figure(fig, path, dpi=110)
    return path
