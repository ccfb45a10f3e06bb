"""Figures of the suspension fits: MR data and fitted curve, or contour plots of fitted surfaces."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from carparam.suspension.elements import DEFAULTS, ELEMENT_BY_NAME, SuspensionStageResult

__all__ = ["plot_suspension_fits"]


# --------------------------------------------------------------------------- plots
def plot_suspension_fits(
    result: SuspensionStageResult, out_dir: str | os.PathLike, *, options: dict | None = None
) -> list[Path]:
    """One PNG per fitted element: MR data and fit (curves), or contour plots of surfaces.

    Returns
    -------
    list of pathlib.Path
        The files written (``<parameter>.png``).
    """
    from carparam.io.figures import new_figure, save_figure

    opts = {**DEFAULTS, **(options or {})}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fit in result.fits.items():
        elem, axle = name.rsplit("_", 1)
        df = result.tables[axle]
        col = ELEMENT_BY_NAME[elem].mr_column
        zl, zr = df["z_left"].to_numpy(float), df["z_right"].to_numpy(float)
        data = {
            "z": zl,
            "z_avg": 0.5 * (zl + zr),
            "dz": zl - zr,
            "steer": df["steer"].to_numpy(float) if "steer" in df else np.zeros(len(df)),
        }
        y = df[col].to_numpy(float)
        fig = new_figure(figsize=(6, 4.5))
        ax = fig.subplots()
        v = fit.variables
        if len(v) == 1:
            lo, hi = fit.range[v[0]]
            x = data[v[0]]
            sel = (x >= lo) & (x <= hi)
            if v[0] == "z":
                sel &= np.abs(zr - opts["opposite_wheel_m"]) <= opts["position_tol_m"]
            else:
                sel &= np.abs(zl - zr) <= opts["parallel_tol_m"]
            xs = np.linspace(lo, hi, 200)
            ax.plot(x[sel] * 1e3, y[sel], "o", ms=3, label="data")
            ax.plot(xs * 1e3, fit.evaluate(**{v[0]: xs}), "-", label="cubic fit")
            ax.set_xlabel(f"{v[0]} [mm]")
            ax.set_ylabel(f"MR [{fit.unit}]")
            ax.legend()
        else:
            a, b = v[0], v[-1]
            (a_lo, a_hi), (b_lo, b_hi) = fit.range[a], fit.range[b]
            ga = np.linspace(a_lo, a_hi, 60)
            gb = np.linspace(b_lo, b_hi, 60)
            A, B = np.meshgrid(ga, gb)
            kw = {a: A, b: B}
            for other in v[1:-1]:
                kw[other] = np.zeros_like(A)
            cs = ax.contourf(
                A * 1e3, B * (1e3 if fit.variable_units.get(b) == "m" else 1.0), fit.evaluate(**kw), levels=20
            )
            fig.colorbar(cs, ax=ax, label=f"MR fit [{fit.unit}]")
            ax.scatter(
                data[a] * 1e3,
                data[b] * (1e3 if fit.variable_units.get(b) == "m" else 1.0),
                s=2,
                c="k",
                alpha=0.3,
                label="data points",
            )
            ax.set_xlabel(f"{a} [mm]")
            ax.set_ylabel(f"{b} [{'mm' if fit.variable_units.get(b) == 'm' else fit.variable_units.get(b)}]")
            if len(v) == 3:
                ax.set_title(f"{name} ({', '.join(v[1:-1])} = 0)", fontsize=9)
        ax.set_title(
            (ax.get_title() + "\n" if ax.get_title() else "")
            + f"{name}: R2 {fit.r2:.5f}, RMS {fit.rms:.2g} {fit.unit}",
            fontsize=9,
        )
        fig.tight_layout()
        p = out / f"{name}.png"
        paths.append(save_figure(fig, p, dpi=90))
    return paths
