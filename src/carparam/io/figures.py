"""One way to save a figure: PNG, fixed dpi, no timestamp metadata (same data -> same bytes)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DEFAULTS", "new_figure", "save_figure"]

#: figure settings (one place)
DEFAULTS = {"dpi": 110}


def new_figure(*, figsize=(8, 6)):
    """A matplotlib Figure on the Agg canvas (no pyplot state: safe beside other threads)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path: str | os.PathLike, *, dpi: int | None = None) -> Path:
    """Write ``fig`` as PNG to ``path`` (folders created) and close it if it is a pyplot figure.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : path
        PNG to write.
    dpi : int, optional
        Resolution; default ``DEFAULTS["dpi"]``.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi or DEFAULTS["dpi"], bbox_inches="tight", metadata={"Software": None})
    try:
        import matplotlib.pyplot as plt

        if plt.fignum_exists(fig.number):
            plt.close(fig)
    except AttributeError:  # a Figure not managed by pyplot has no number
        pass
    return path
