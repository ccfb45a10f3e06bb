"""Lap outputs beside the workbook: traces (CSV), summary (JSON), speed trace, g-g-v and track maps (PNG).

Everything goes to ``<out>/<car>/laptime/<track>/`` and is written atomically. Every number of the
summary is finite (checked before writing: a non-finite one is an error naming its entry, and the
JSON is written with ``allow_nan=False``).
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from carparam.errors import StageError
from carparam.io.atomic import atomic_path, atomic_write_text
from carparam.laptime.compare import OtherLap, time_delta
from carparam.laptime.energy import LapEnergy
from carparam.laptime.qss import LapResult
from carparam.laptime.track import Track
from carparam.model.solvers import GGVEnvelope

__all__ = [
    "lap_summary",
    "write_lap_outputs",
    "plot_speed_trace",
    "plot_ggv",
    "plot_track_map",
    "plot_compare",
    "check_finite",
]


def check_finite(doc, where: str = "summary") -> None:
    """Raise if any number in ``doc`` (nested dicts/lists) is NaN or infinite, naming its entry."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            check_finite(v, f"{where}.{k}")
    elif isinstance(doc, (list, tuple)):
        for i, v in enumerate(doc):
            check_finite(v, f"{where}[{i}]")
    elif isinstance(doc, (float, np.floating)) and not np.isfinite(doc):
        raise StageError(f"{where} = {doc}; expected a finite number (nothing is published with inf or NaN)")


def _energy_summary(energy: LapEnergy | None) -> dict:
    if energy is None:
        return {}
    return {
        "energy": {
            "traction_work": energy.traction_work_j,
            "driveline_work": energy.driveline_work_j,
            "engine_energy": energy.engine_energy_j,
            "braking_work": energy.braking_work_j,
            "drivetrain_efficiency": energy.drivetrain_efficiency,
            "fuel": None,
            "fuel_note": energy.fuel_note,
            "units": {k: "J" for k in ("traction_work", "driveline_work", "engine_energy", "braking_work")},
            **_motor_summary(energy),
        }
    }


def _motor_summary(energy: LapEnergy) -> dict:
    """A hybrid motor's energy on the lap (nothing without a motor)."""
    if energy.motor_energy_max_j is None:
        return {}
    return {
        "motor_energy": energy.motor_energy_j,
        "motor_energy_max": energy.motor_energy_max_j,
        "motor_spent_at": energy.motor_spent_at_m,
        "motor_units": {"motor_energy": "J", "motor_energy_max": "J", "motor_spent_at": "m"},
    }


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


def _lap_summary_with(lap, track, envelope, *, assumptions, extra, energy, other) -> dict:
    doc = lap_summary(lap, track, envelope, assumptions=assumptions, extra=extra)
    doc.update(_energy_summary(energy))
    if other is not None:
        delta, _ = time_delta(lap, other, track.length_m)
        doc["compare"] = {
            "other": other.label,
            "other_lap_time": other.lap_time_s,
            "lap_time_delta": lap.lap_time_s - other.lap_time_s,
            "largest_gain": float(delta.min()),
            "largest_loss": float(delta.max()),
        }
    check_finite(doc)
    return doc


def _traces_csv(lap: LapResult, track: Track) -> str:
    cols = {
        "time": lap.time_s,
        "speed": lap.speed_m_s,
        "ax": lap.ax_m_s2,
        "ay": lap.ay_m_s2,
        "curvature": track.kappa_1pm,
        "speed limit": lap.speed_limit_m_s,
    }
    for name, values in cols.items():
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise StageError(f"{lap.track}: {name} at s = {lap.s_m[i]:.1f} m is {values[i]}; expected a finite number")
    buf = io.StringIO()
    road = {}  # the road's shape, where the track file gives it
    if track.elevation_m is not None:
        road["z_m"], road["slope_rad"] = track.elevation_m, track.slope_rad
    if track.banking_rad is not None:
        road["banking_rad"] = track.banking_rad
    extra = "".join("," + k for k in road)
    buf.write(f"s_m,time_s,speed_m_s,ax_m_s2,ay_m_s2,gear,kappa_1pm,speed_limit_m_s,x_m,y_m{extra}\n")
    fmt = "{:.3f},{:.6f},{:.4f},{:.4f},{:.4f},{:d},{:.6e},{:.4f},{:.3f},{:.3f}" + ",{:.5f}" * len(road) + "\n"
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
        *road.values(),
    ):
        buf.write(fmt.format(*row[:5], int(row[5]), *row[6:]))
    return buf.getvalue()


def _envelope_csv(env: GGVEnvelope) -> str:
    buf = io.StringIO()
    buf.write("speed_m_s,direction_rad,ax_m_s2,ay_m_s2\n")
    for i, v in enumerate(env.speed_m_s):
        for j, d in enumerate(env.direction_rad):
            buf.write(f"{v:.4f},{d:.6f},{env.ax_m_s2[i, j]:.5f},{env.ay_m_s2[i, j]:.5f}\n")
    return buf.getvalue()


_MAP_SEGMENTS = 1500  # most segments a track map draws


def _figure(nrows: int = 1, ncols: int = 1, **kw):
    """A figure and its axes on the Agg canvas, without pyplot (its import and backend set-up cost)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=kw.pop("figsize", None))
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kw)


def _cmap(name: str, n: int | None = None):
    import matplotlib

    cmap = matplotlib.colormaps[name]
    return cmap if n is None else cmap.resampled(n)


def _layout(fig) -> None:
    """Fixed margins (a tight layout costs a second draw per figure)."""
    fig.subplots_adjust(left=0.09, right=0.97, bottom=0.09, top=0.93, hspace=0.1)


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, pil_kwargs={"compress_level": 1})  # fast to encode
    return path


def plot_speed_trace(lap: LapResult, path: str | os.PathLike) -> Path:
    """Speed and gear over distance, sector boundaries marked (PNG)."""

    fig, (a1, a2) = _figure(2, 1, figsize=(10, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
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
    _layout(fig)
    out = _save(fig, Path(path))
    return out


def plot_ggv(env: GGVEnvelope, path: str | os.PathLike, lap: LapResult | None = None) -> Path:
    """The g-g diagram at each envelope speed (and the lap's points) (PNG)."""

    fig, ax = _figure(figsize=(7, 7))
    cmap = _cmap("viridis")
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
    _layout(fig)
    out = _save(fig, Path(path))
    return out


def plot_track_map(lap: LapResult, track: Track, path: str | os.PathLike, *, by: str = "speed") -> Path:
    """The track's line coloured by the lap's speed [km/h] (``by="speed"``) or gear (``by="gear"``) (PNG)."""
    from matplotlib.collections import LineCollection

    step = max(1, len(track.s_m) // _MAP_SEGMENTS)  # a map of a few thousand pixels: fewer segments
    x, y = np.append(track.x_m[::step], track.x_m[0]), np.append(track.y_m[::step], track.y_m[0])
    seg = np.stack([np.column_stack([x[:-1], y[:-1]]), np.column_stack([x[1:], y[1:]])], axis=1)
    speed, gear = lap.speed_m_s[::step], lap.gear[::step]
    fig, ax = _figure(figsize=(8, 7))
    if by == "gear":
        gears = np.unique(lap.gear)
        cmap = _cmap("tab10", max(1, len(gears)))
        lc = LineCollection(list(seg), cmap=cmap, linewidths=3)
        lc.set_array(gear.astype(float))
        lc.set_clim(gears.min() - 0.5, gears.max() + 0.5)
        label = "gear"
    else:
        lc = LineCollection(list(seg), cmap="plasma", linewidths=3)
        lc.set_array(speed * 3.6)
        label = "speed [km/h]"
    ax.add_collection(lc)
    cb = fig.colorbar(lc, ax=ax, label=label)
    if by == "gear":
        cb.set_ticks(np.unique(lap.gear).tolist())
    ax.plot(x[0], y[0], "ks", ms=6, label="start/finish")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{lap.track}: lap {lap.lap_time_s:.3f} s, coloured by {by}")
    _layout(fig)
    out = _save(fig, Path(path))
    return out


def plot_compare(lap: LapResult, other: OtherLap, length_m: float, path: str | os.PathLike) -> Path:
    """Speed of both laps and the time delta (this lap minus the other) over distance (PNG)."""

    delta, v_other = time_delta(lap, other, length_m)
    fig, (a1, a2) = _figure(2, 1, figsize=(10, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    a1.plot(lap.s_m, lap.speed_m_s * 3.6, label=f"this lap {lap.lap_time_s:.3f} s")
    a1.plot(lap.s_m, v_other * 3.6, label=f"{other.label} {other.lap_time_s:.3f} s", alpha=0.8)
    a1.set_ylabel("speed [km/h]")
    a1.legend(loc="lower right", fontsize=8)
    a1.set_title(f"{lap.track}: delta {lap.lap_time_s - other.lap_time_s:+.3f} s")
    a2.plot(lap.s_m, delta, color="k")
    a2.axhline(0.0, lw=0.6, color="grey")
    a2.set_ylabel("time delta [s]\n(> 0: this lap behind)")
    a2.set_xlabel("distance [m]")
    _layout(fig)
    out = _save(fig, Path(path))
    return out


def _compare_csv(lap: LapResult, other: OtherLap, length_m: float) -> str:
    delta, v_other = time_delta(lap, other, length_m)
    buf = io.StringIO()
    buf.write("s_m,speed_m_s,other_speed_m_s,time_delta_s\n")
    for row in zip(lap.s_m, lap.speed_m_s, v_other, delta):
        buf.write("{:.3f},{:.4f},{:.4f},{:.4f}\n".format(*row))
    return buf.getvalue()


def write_lap_outputs(
    lap: LapResult,
    track: Track,
    envelope: GGVEnvelope,
    out_dir: str | os.PathLike,
    *,
    assumptions=(),
    extra=None,
    energy: LapEnergy | None = None,
    other: OtherLap | None = None,
) -> dict:
    """Write ``lap.csv``, ``envelope.csv``, ``summary.json``, speed trace, g-g-v and track maps (PNG).

    With ``other``: ``compare.csv`` and ``compare.png`` (both laps' speeds, the time delta).

    Parameters
    ----------
    out_dir : path
        The car's output folder (beside ``parameters.json``); files go to ``laptime/<track>/``.
    energy : LapEnergy, optional
        Energy per lap, in the summary.
    other : OtherLap, optional
        A lap to compare with.

    Returns
    -------
    dict
        Name -> path.
    """
    folder = Path(out_dir) / "laptime" / track.name
    folder.mkdir(parents=True, exist_ok=True)
    doc = _lap_summary_with(lap, track, envelope, assumptions=assumptions, extra=extra, energy=energy, other=other)
    paths = {
        "lap": atomic_write_text(folder / "lap.csv", _traces_csv(lap, track)),
        "envelope": atomic_write_text(folder / "envelope.csv", _envelope_csv(envelope)),
        "summary": atomic_write_text(folder / "summary.json", json.dumps(doc, indent=2, allow_nan=False)),
        "speed_trace": plot_speed_trace(lap, folder / "speed_trace.png"),
        "ggv": plot_ggv(envelope, folder / "ggv.png", lap),
        "track_map_speed": plot_track_map(lap, track, folder / "track_map_speed.png", by="speed"),
        "track_map_gear": plot_track_map(lap, track, folder / "track_map_gear.png", by="gear"),
    }
    if other is not None:
        paths["compare_csv"] = atomic_write_text(folder / "compare.csv", _compare_csv(lap, other, track.length_m))
        paths["compare"] = plot_compare(lap, other, track.length_m, folder / "compare.png")
    return {k: str(v) for k, v in paths.items()}
