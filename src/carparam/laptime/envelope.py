"""The lap's g-g-v envelope: tyre-grip scaling and a content-addressed cache in the car's output folder.

Grip scale: every tyre's friction is multiplied by the factor (the simple Magic Formula's peak
factors ``D0``, ``D1`` of both axles, Fx and Fy: ``mu(Fz) = |D(Fz)|`` scales by it), and the envelope
is rebuilt from the scaled model. The traction curve (engine and gears) and the brake torques are
not scaled, so only the tyre-limited part of the envelope moves: a power-limited straight stays as
fast, a corner or a grip-limited braking zone slows.

Cache: an envelope is stored as ``<car output folder>/laptime/envelope-cache/<key>.npz``, written
atomically; ``key`` is the sha256 (first 24 hex) of the workbook files the model reads
(``parameters.json``, ``aero_nn.json``, ``parameters.xlsx``: their bytes, not their paths), the
envelope grid (uniform speeds, speeds towards the top speed, directions), the grip scale, the model options and brake pressure, and carparam's code version.
A second lap of the same car reads it instead of rebuilding it; any change of those inputs is a new
key (a new build). The newest ``ENVELOPE_DEFAULTS["keep_entries"]`` entries are kept.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from carparam.errors import StageError
from carparam.io.atomic import atomic_path
from carparam.model.solvers import DEFAULTS as SOLVER_DEFAULTS
from carparam.model.solvers import GGVEnvelope, build_envelope
from carparam.model.vehicle import DoubleTrackModel

__all__ = ["ENVELOPE_DEFAULTS", "CachedEnvelope", "grip_scaled_model", "envelope_key", "cached_envelope"]

ENVELOPE_DEFAULTS: dict[str, Any] = {
    "n_speeds": 20,
    "n_directions": 36,
    "cache_folder": "laptime/envelope-cache",  # under the car's output folder
    "workbook_files": ("parameters.json", "aero_nn.json", "parameters.xlsx"),
    "keep_entries": 16,  # newest cache entries kept per car (older ones removed when one is written)
}


def grip_scaled_model(model: DoubleTrackModel, scale: float) -> DoubleTrackModel:
    """The same car with every tyre's friction (``D0``, ``D1`` of Fx and Fy, both axles) times ``scale``.

    Raises
    ------
    StageError
        ``scale`` not a finite number in (0, 3].
    """
    scale = float(scale)
    if not (np.isfinite(scale) and 0.0 < scale <= 3.0):
        raise StageError(f"grip scale {scale}; expected a factor in (0, 3] on the tyres' friction")
    if scale == 1.0:
        return model
    p = model.params

    def scaled(t):
        return replace(t, fx_D0=t.fx_D0 * scale, fx_D1=t.fx_D1 * scale, fy_D0=t.fy_D0 * scale, fy_D1=t.fy_D1 * scale)

    params = replace(p, tyre_front=scaled(p.tyre_front), tyre_rear=scaled(p.tyre_rear))
    return DoubleTrackModel(params, model.options, brake_pressure_pa=model.brake_pressure_pa)


def envelope_key(
    folder: str | os.PathLike, model: DoubleTrackModel, *, n_speeds: int, n_directions: int, grip_scale: float
) -> str:
    """Content key of the envelope of ``model`` read from the workbook in ``folder`` (24 hex)."""
    from carparam.runs.artefacts import code_version

    h = hashlib.sha256()
    for name in ENVELOPE_DEFAULTS["workbook_files"]:
        f = Path(folder) / name
        h.update(name.encode())
        h.update(f.read_bytes() if f.is_file() else b"(absent)")
    opts = {f.name: repr(getattr(model.options, f.name)) for f in fields(model.options)}
    h.update(
        json.dumps(
            {
                "n_speeds": int(n_speeds),
                "n_directions": int(n_directions),
                "top_nodes": int(SOLVER_DEFAULTS["envelope_top_nodes"]),
                "grip_scale": float(grip_scale),
                "brake_pressure_pa": repr(model.brake_pressure_pa),
                "options": opts,
                "code": code_version(),
            },
            sort_keys=True,
        ).encode()
    )
    return h.hexdigest()[:24]


@dataclass(frozen=True)
class CachedEnvelope:
    """An envelope and where it came from.

    Attributes
    ----------
    envelope : GGVEnvelope
    path : Path
        Its cache file.
    hit : bool
        Read from the cache (True) or built and stored (False).
    """

    envelope: GGVEnvelope
    path: Path
    hit: bool


def _save(env: GGVEnvelope, path: Path) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(
            f,
            speed_m_s=env.speed_m_s,
            direction_rad=env.direction_rad,
            ax_m_s2=env.ax_m_s2,
            ay_m_s2=env.ay_m_s2,
            scalars=np.array([env.top_speed_m_s, env.aero_outside_fraction]),
        )


def _load(path: Path) -> GGVEnvelope | None:
    try:
        with np.load(path) as z:
            top, outside = (float(x) for x in z["scalars"])
            return GGVEnvelope(z["speed_m_s"], z["direction_rad"], z["ax_m_s2"], z["ay_m_s2"], top, outside)
    except (OSError, KeyError, ValueError):
        return None  # unreadable entry: rebuilt and replaced


def cached_envelope(
    model: DoubleTrackModel,
    folder: str | os.PathLike,
    *,
    n_speeds: int = ENVELOPE_DEFAULTS["n_speeds"],
    n_directions: int = ENVELOPE_DEFAULTS["n_directions"],
    grip_scale: float = 1.0,
) -> CachedEnvelope:
    """The envelope of ``model`` (grip scaled by ``grip_scale``) from the cache, else built and stored.

    Parameters
    ----------
    model : DoubleTrackModel
        The car read from the workbook in ``folder``.
    folder : path
        The car's output folder (``parameters.json``); the cache lives under it.
    n_speeds, n_directions : int
        Envelope grid (``build_envelope``).
    grip_scale : float
        Tyre friction factor (:func:`grip_scaled_model`).
    """
    key = envelope_key(folder, model, n_speeds=n_speeds, n_directions=n_directions, grip_scale=grip_scale)
    path = Path(folder) / ENVELOPE_DEFAULTS["cache_folder"] / f"{key}.npz"
    if path.is_file():
        env = _load(path)
        if env is not None:
            return CachedEnvelope(env, path, True)
    env = build_envelope(grip_scaled_model(model, grip_scale), n_speeds=n_speeds, n_directions=n_directions)
    _save(env, path)
    _prune(path.parent, keep=ENVELOPE_DEFAULTS["keep_entries"])
    return CachedEnvelope(env, path, False)


def _prune(folder: Path, *, keep: int) -> None:
    """Remove all but the ``keep`` newest entries (by modification time) of the cache folder."""
    entries = sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime_ns, reverse=True)
    for old in entries[keep:]:
        old.unlink(missing_ok=True)
