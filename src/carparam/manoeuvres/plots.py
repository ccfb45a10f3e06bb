"""Plots of the reference manoeuvres (matplotlib Figures, Agg backend): standing start, braking, cornering, g-g."""

from __future__ import annotations

import numpy as np

from carparam.manoeuvres.analysis import ReferenceManoeuvres
from carparam.manoeuvres.cases import G


def _fig(n=1):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(1, n, figsize=(5.0 * n, 3.8), constrained_layout=True)


def plot_acceleration(res: ReferenceManoeuvres):
    """Speed and distance vs time of the standing start (matplotlib Figure)."""
    fig, (ax1, ax2) = _fig(2)
    a = res.acceleration
    ax1.plot(a.time_s, a.speed_m_s * 3.6)
    ax1.set(
        xlabel="time [s]", ylabel="speed [km/h]", title=f"standing start, top speed {a.top_speed_m_s * 3.6:.1f} km/h"
    )
    ax2.plot(a.time_s, a.distance_m)
    ax2.set(xlabel="time [s]", ylabel="distance [m]")
    return fig


def plot_braking(res: ReferenceManoeuvres):
    """Speed and distance vs time of the braking run (matplotlib Figure)."""
    fig, (ax1, ax2) = _fig(2)
    b = res.braking
    ax1.plot(b.time_s, b.speed_m_s * 3.6)
    ax1.set(xlabel="time [s]", ylabel="speed [km/h]", title=f"braking at {b.pressure_pa / 1e5:.1f} bar")
    ax2.plot(b.distance_m, b.speed_m_s * 3.6)
    ax2.set(xlabel="distance from brake onset [m]", ylabel="speed [km/h]")
    return fig


def plot_cornering(res: ReferenceManoeuvres):
    """Limit lateral acceleration vs speed; steer and body slip vs ay per speed (Figure)."""
    fig, (ax1, ax2, ax3) = _fig(3)
    cs = res.cornering
    ax1.plot([c.speed_m_s * 3.6 for c in cs], [c.ay_max_m_s2 / G for c in cs], "o-")
    ax1.set(xlabel="speed [km/h]", ylabel="max steady ay [g]", title="steady-state cornering limit")
    for c in cs:
        ax2.plot(c.ay_m_s2 / G, np.degrees(c.steer_rad), label=f"{c.speed_m_s * 3.6:.0f}")
        ax3.plot(c.ay_m_s2 / G, np.degrees(c.body_slip_rad))
    ax2.set(xlabel="ay [g]", ylabel="mean front steer [deg]")
    ax2.legend(title="km/h", fontsize=6)
    ax3.set(xlabel="ay [g]", ylabel="body slip [deg]")
    return fig


def plot_gg(res: ReferenceManoeuvres):
    """g-g points per speed (matplotlib Figure)."""
    fig, ax = _fig(1)
    for sp in sorted({g.target_speed_m_s for g in res.gg}):
        pts = sorted((g for g in res.gg if g.target_speed_m_s == sp), key=lambda g: (g.ax_m_s2 > 0, g.ay_m_s2))
        ax.plot([g.ay_m_s2 / G for g in pts], [g.ax_m_s2 / G for g in pts], "o-", label=f"{sp * 3.6:.0f} km/h")
    ax.set(xlabel="lateral (path-normal) [g]", ylabel="longitudinal [g]", title="g-g")
    ax.legend(fontsize=7)
    return fig
