"""Figures of the tyre stage: MF5.2 curves against the fitted simple Magic Formula.

Uses matplotlib's object API with the Agg canvas (no pyplot state, no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_tyre_fits", "plot_curve_fit"]

_TITLES = {"fx": "Longitudinal tyre force", "fy": "Lateral tyre force"}


def plot_curve_fit(curve_fit, path) -> Path:
    """Draw one :class:`~carparam.tyre.fit.TyreCurveFit` into a PNG.

    Shows the MF5.2 axle curve (mean of left and right tyre), the left tyre alone, the odd
    part of the axle curve (the fitted data) and the fitted simple Magic Formula.

    Parameters
    ----------
    curve_fit : TyreCurveFit
        Fit to draw.
    path : str or os.PathLike
        PNG file to write (folders are created).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    sweep, fit = curve_fit.sweep, curve_fit.fit
    x = sweep.slip
    if sweep.channel == "fy":
        xs, xlabel = np.degrees(x), "Slip angle alpha [deg]"
        ylabel = "Lateral force Fy [N] (ISO-W)"
    else:
        xs, xlabel = x, "Longitudinal slip kappa [-]"
        ylabel = "Longitudinal force Fx [N] (ISO-W)"
    x_fine = np.linspace(x.min(), x.max(), 400)
    xs_fine = np.degrees(x_fine) if sweep.channel == "fy" else x_fine

    fig = Figure(figsize=(7.0, 4.5), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(xs, sweep.force_axle_n, color="0.6", lw=2.5, label="MF5.2 axle curve (mean left/right)")
    ax.plot(
        xs,
        sweep.force_left_n,
        "--",
        color="C2",
        lw=1.0,
        label=f"MF5.2 left tyre (inclination {np.degrees(sweep.inclination_left_rad):.2f} deg)",
    )
    ax.plot(xs, sweep.force_odd_n, "o", ms=3.5, color="C0", label="MF5.2 odd part (fitted data)")
    ax.plot(
        xs_fine,
        fit.evaluate(x_fine),
        "-",
        color="C3",
        lw=1.4,
        label=f"simple MF: B={fit.B:.3g} C={fit.C:.3g} D={fit.D:.3g} E={fit.E:.3g}",
    )
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(
        f"{_TITLES[sweep.channel]} {curve_fit.position}: Fz = {sweep.fz_n:.0f} N, "
        f"camber = {np.degrees(sweep.camber_rad):.2f} deg"
    )
    ax.text(
        0.02,
        0.03,
        f"RMS error {fit.rms_error_pct_of_peak:.3g} % of peak, dropped even part <= {sweep.even_part_max_n:.3g} N",
        transform=ax.transAxes,
        fontsize=8,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    from carparam.io.figures import save_figure

    return save_figure(fig, path, dpi=100)


def plot_tyre_fits(result, out_dir) -> list[Path]:
    """Write one PNG per fitted case of a tyre stage result.

    Parameters
    ----------
    result : carparam.stages.tyre.TyreFitDetail
        The ``detail`` of :func:`carparam.stages.tyre.compute_tyre_parameters`.
    out_dir : str or os.PathLike
        Folder for the figures (created if absent).

    Returns
    -------
    list of pathlib.Path
        ``tyre_front_fx.png``, ``tyre_front_fy.png``, ``tyre_rear_fx.png``, ``tyre_rear_fy.png``
        (in the order of ``result.fits``).
    """
    out = Path(out_dir)
    return [plot_curve_fit(cf, out / f"tyre_{pos}_{ch}.png") for (pos, ch), cf in result.fits.items()]
