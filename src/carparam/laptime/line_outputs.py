"""A racing line's files beside the lap: ``line.csv`` and ``line_map.png`` (written atomically)."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from carparam.io.atomic import atomic_write_text
from carparam.laptime.racing_line import RacingLine

__all__ = ["line_csv", "plot_line_map", "write_line_outputs"]


def line_csv(racing: RacingLine) -> str:
    """One row per centre-line point: its distance, the centre and line positions, the offset (SI)."""
    centre = racing.centre
    assert centre is not None
    buf = io.StringIO()
    buf.write(f"# line {racing.method}, margin {racing.margin_m:.3f} m, largest offset {racing.max_offset_m:.3f} m\n")
    buf.write("s_m,x_m,y_m,offset_m,centre_x_m,centre_y_m\n")
    for row in zip(centre.s_m, racing.x_m, racing.y_m, racing.offset_m, centre.x_m, centre.y_m):
        buf.write(",".join(f"{v:.4f}" for v in row) + "\n")
    return buf.getvalue()


def plot_line_map(racing: RacingLine, path: str | os.PathLike) -> Path:
    """Track map: the edges, the centre line and the racing line."""
    from carparam.laptime.outputs import _figure, _layout, _save

    centre = racing.centre
    assert centre is not None
    fig, ax = _figure(figsize=(7.5, 6.5))
    if centre.width_left_m is not None and centre.width_right_m is not None:
        dx = np.roll(centre.x_m, -1) - np.roll(centre.x_m, 1)
        dy = np.roll(centre.y_m, -1) - np.roll(centre.y_m, 1)
        norm = np.hypot(dx, dy)
        nx, ny = -dy / norm, dx / norm
        for w, sign in ((centre.width_left_m, 1.0), (centre.width_right_m, -1.0)):
            ax.plot(centre.x_m + sign * w * nx, centre.y_m + sign * w * ny, color="0.6", lw=0.6)
    ax.plot(centre.x_m, centre.y_m, color="0.4", lw=0.6, ls="--", label="centre line")
    ax.plot(racing.x_m, racing.y_m, color="C3", lw=1.0, label=f"{racing.method} line")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{centre.name}: {racing.method} line (largest offset {racing.max_offset_m:.2f} m)")
    ax.legend(loc="best", fontsize=8)
    _layout(fig)
    return _save(fig, Path(path))


def write_line_outputs(racing: RacingLine, folder: str | os.PathLike) -> dict:
    """``line.csv`` and ``line_map.png`` in ``folder`` (the lap's output folder); name -> path."""
    folder = Path(folder)
    return {
        "line": atomic_write_text(folder / "line.csv", line_csv(racing)),
        "line_map": plot_line_map(racing, folder / "line_map.png"),
    }
