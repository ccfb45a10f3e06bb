"""Lap outputs beside the workbook: traces (CSV), summary (JSON), speed trace and g-g-v plots (PNG).

Everything goes to ``<out>/<car>/laptime/<track>/`` and is written atomically.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from carparam.atomic import atomic_path, atomic_write_text
from carparam.laptime.qss import LapResult
from carparam.laptime.track import Track
from carparam.model.solvers import GGVEnvelope

__all__ = ["lap_summary", "write_lap_outputs", "plot_speed_trace", "plot_ggv"]


def lap_summary(lap: LapResult, track: Track, envelope: GGVEnvelope, *, assumptions=(), extra=None) -> dict:
    """The lap's JSON summary (SI, units in the ``units`` entry)."""
    return {
        "track": track.name,
        "length": track.length_m,
        "spacing": track.spacing_m,
        "smoothing": track.smoothing_m,
        "lap_time": lap.lap_time_s,
        "sector_boundaries": list(lap.sector_boundaries_m),
        "sector_times": list(lap.sector_times_s),
        "speed_min": float(lap.speed_m_s.min()),
        "speed_max": float(lap.speed_m_s.max()),
        "envelope": {
            "speeds": int(len(envelope.speed_m_s)),
            "directions": int(len(envelope.direction_rad)),
            "top_speed": envelope.top_speed_m_s,
            "aero_outside_domain_fraction": envelope.aero_outside_fraction,
        },
        "units": {
            "length": "m",
            "spacing": "m",
            "smoothing": "m",
            "lap_time": "s",
            "sector_boundaries": "m",
            "sector_times": "s",
            "speed_min": "m/s",
            "speed_max": "m/s",
            "top_speed": "m/s",
        },
        "assumptions": list(assumptions),
        **(extra or {}),
    }


def _traces_csv(lap: LapResult, track: Track) -> str:
    buf = io.StringIO()
    buf.write("s_m,time_s,speed_m_s,ax_m_s2,ay_m_s2,gear,kappa_1pm,speed_limit_m_s,x_m,y_m\n")
    for row in zip(
        lap.s_m,
        lap.time_s,
        lap.speed_m_s,
        lap.ax_m_s2,
        lap.ay_m_s2,
        lap.gear,
        track.kappa_1pm,
        lap.speed_limit_m_s,
        track.x_m,
        track.y_m,
    ):
        buf.write(
            "{:.3f},{:.4f},{:.4f},{:.4f},{:.4f},{:d},{:.6e},{:.4f},{:.3f},{:.3f}\n".format(
                *row[:5], int(row[5]), *row[6:]
            )
        )
    return buf.getvalue()


def _envelope_csv(env: GGVEnvelope) -> str:
    buf = io.StringIO()
    buf.write("speed_m_s,direction_rad,ax_m_s2,ay_m_s2\n")
    for i, v in enumerate(env.speed_m_s):
        for j, d in enumerate(env.direction_rad):
            buf.write(f"{v:.4f},{d:.6f},{env.ax_m_s2[i, j]:.5f},{env.ay_m_s2[i, j]:.5f}\n")
    return buf.getvalue()


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path


def plot_speed_trace(lap: LapResult, path: str | os.PathLike) -> Path:
    """Speed and gear over distance, sector boundaries marked (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    a1.plot(lap.s_m, lap.speed_m_s * 3.6, label="speed")
    a1.plot(
        lap.s_m,
        np.minimum(lap.speed_limit_m_s, lap.speed_m_s.max() * 1.05) * 3.6,
        lw=0.6,
        alpha=0.5,
        label="corner speed limit",
    )
    for b in lap.sector_boundaries_m:
        a1.axvline(b, color="k", lw=0.6, ls="--")
    a1.set_ylabel("speed [km/h]")
    a1.set_title(
        f"{lap.track}: lap {lap.lap_time_s:.3f} s, sectors " + " / ".join(f"{t:.3f}" for t in lap.sector_times_s) + " s"
    )
    a1.legend(loc="lower right")
    a2.step(lap.s_m, lap.gear, where="post")
    a2.set_ylabel("gear")
    a2.set_xlabel("distance [m]")
    fig.tight_layout()
    out = _save(fig, Path(path))
    plt.close(fig)
    return out


def plot_ggv(env: GGVEnvelope, path: str | os.PathLike, lap: LapResult | None = None) -> Path:
    """The g-g diagram at each envelope speed (and the lap's points) (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 7))
    cmap = plt.get_cmap("viridis")
    for i, v in enumerate(env.speed_m_s):
        c = cmap(i / max(1, len(env.speed_m_s) - 1))
        ax.plot(
            np.append(env.ay_m_s2[i], env.ay_m_s2[i, 0]),
            np.append(env.ax_m_s2[i], env.ax_m_s2[i, 0]),
            color=c,
            lw=0.9,
            label=f"{v * 3.6:.0f} km/h" if i % 4 == 0 or i == len(env.speed_m_s) - 1 else None,
        )
    if lap is not None:
        ax.plot(lap.ay_m_s2, lap.ax_m_s2, ".", ms=1, color="k", alpha=0.3, label="lap")
    ax.set_xlabel("ay [m/s2]")
    ax.set_ylabel("ax [m/s2]")
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7)
    ax.set_title("g-g-v envelope")
    fig.tight_layout()
    out = _save(fig, Path(path))
    plt.close(fig)
    return out


def write_lap_outputs(
    lap: LapResult, track: Track, envelope: GGVEnvelope, out_dir: str | os.PathLike, *, assumptions=(), extra=None
) -> dict:
    """Write ``lap.csv``, ``envelope.csv``, ``summary.json``, ``speed_trace.png``, ``ggv.png``.

    Parameters
    ----------
    out_dir : path
        The car's output folder (beside ``parameters.json``); files go to ``laptime/<track>/``.

    Returns
    -------
    dict
        Name -> path.
    """
    folder = Path(out_dir) / "laptime" / track.name
    folder.mkdir(parents=True, exist_ok=True)
    paths = {
        "lap": atomic_write_text(folder / "lap.csv", _traces_csv(lap, track)),
        "envelope": atomic_write_text(folder / "envelope.csv", _envelope_csv(envelope)),
        "summary": atomic_write_text(
            folder / "summary.json",
            json.dumps(lap_summary(lap, track, envelope, assumptions=assumptions, extra=extra), indent=2),
        ),
        "speed_trace": plot_speed_trace(lap, folder / "speed_trace.png"),
        "ggv": plot_ggv(envelope, folder / "ggv.png", lap),
    }
    return {k: str(v) for k, v in paths.items()}
