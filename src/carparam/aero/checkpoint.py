"""Checkpoints of the aero training: a killed training resumes where it stopped, to the same bytes.

A checkpoint holds everything the optimisation carries from one step to the next: the network's
weights, the optimiser's state (Adam's moments, or L-BFGS's history and line-search state), the
learning-rate schedule, the mini-batch generator's state, the best weights seen, the loss records
and the phase counters. Restored into the same code, the remaining steps repeat exactly what the
uninterrupted training would have done, so the exported ``aero_nn.json`` has the same bytes
whether or not the training was interrupted (``tests/physics/test_aero_checkpoint.py``).

The file is named by a fingerprint of the training's inputs (the table's inputs and outputs, the
map-node flags, the options, the torch version): a checkpoint of another training is never
resumed. It is written atomically, and removed when the training finishes.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from carparam.io.atomic import atomic_write_bytes

__all__ = ["TrainingCheckpoint", "training_fingerprint"]

#: checkpoint format; a file of another version is ignored (the training starts afresh)
FORMAT = "carparam-aero-checkpoint v1"


def training_fingerprint(x: np.ndarray, y: np.ndarray, is_node: np.ndarray, options: dict, torch_version: str) -> str:
    """sha256 of what determines a training: its data, its options and the torch build."""
    h = hashlib.sha256()
    for a in (x, y, is_node):
        arr = np.ascontiguousarray(a)
        h.update(str((arr.dtype.str, arr.shape)).encode())
        h.update(arr.tobytes())
    h.update(json.dumps(options, sort_keys=True, default=str).encode())
    h.update(torch_version.encode())
    return h.hexdigest()


class TrainingCheckpoint:
    """The checkpoint file of one training in a folder.

    Parameters
    ----------
    folder : path
        Where checkpoints are kept (the car's ``.chunks`` folder in a flow run).
    fingerprint : str
        :func:`training_fingerprint` of the training.
    every : int
        Adam epochs between checkpoints (L-BFGS: every held-out check) [1].
    """

    def __init__(self, folder, fingerprint: str, every: int):
        if int(every) < 1:
            raise ValueError(f"checkpoint every = {every}; expected >= 1 epoch")
        self.path = Path(folder) / f"aero_training-{fingerprint[:16]}.pt"
        self.fingerprint = fingerprint
        self.every = int(every)

    def load(self) -> dict[str, Any] | None:
        """The saved state, or None when there is none (or it belongs to another training / format)."""
        import torch

        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return None
        try:
            state = torch.load(io.BytesIO(data), weights_only=True)
        except Exception:  # noqa: BLE001 - an unreadable checkpoint is no checkpoint: train from the start
            return None
        if not isinstance(state, dict) or state.get("format") != FORMAT or state.get("fingerprint") != self.fingerprint:
            return None
        return state

    def save(self, state: dict[str, Any]) -> None:
        """Write ``state`` atomically (a kill mid-write leaves the previous checkpoint)."""
        import torch

        buf = io.BytesIO()
        torch.save({**state, "format": FORMAT, "fingerprint": self.fingerprint}, buf)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(self.path, buf.getvalue())

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)
