"""A training killed (SIGKILL) right after a checkpoint resumes from it to the same aero_nn.json bytes.

The kill is real: a child process trains with checkpoints and is killed by SIGKILL just after its
N-th checkpoint is written (in the Adam phase, then in the L-BFGS phase); a second training in this
process resumes from the file and must export exactly the bytes of an uninterrupted training.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from carparam.aero import TrainingOptions, train_network
from carparam.aero.defaults import INPUT_NAMES

pytestmark = pytest.mark.slow  # three child processes that import torch

REPO = Path(__file__).resolve().parents[2]
#: small and quick, with checkpoints in both phases: 12 Adam epochs (a checkpoint every 3: 4), then
#: L-BFGS checks every 5 iterations (one checkpoint each)
OPTIONS: dict[str, Any] = dict(
    hidden_layers=(12, 12),
    output_names=("a", "b"),
    max_iterations=12,
    patience=50,
    lbfgs_iterations=40,
    check_every=5,
    lbfgs_patience=50,
    first_layer_init="random",
)
EVERY = 3

# the child: train with checkpoints; SIGKILL itself right after the KILL_AFTER-th checkpoint is written
CHILD = """
import json, os, signal, sys
import pandas as pd
from carparam.aero import TrainingOptions, train_network
from carparam.aero import checkpoint as ck
table_csv, folder, every, kill_after, options = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
save, count = ck.TrainingCheckpoint.save, [0]
def save_then_die(self, state):
    save(self, state)
    count[0] += 1
    if count[0] == kill_after:
        os.kill(os.getpid(), signal.SIGKILL)
ck.TrainingCheckpoint.save = save_then_die
opts = {k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(options).items()}
train_network(pd.read_csv(table_csv), TrainingOptions(**opts), checkpoint_dir=folder, checkpoint_every=every)
"""


def _table(n=400, seed=0) -> pd.DataFrame:
    x = np.random.default_rng(seed).uniform(-1, 1, (n, 5))
    df = pd.DataFrame(x, columns=list(INPUT_NAMES))
    df["a"] = np.sin(1.5 * x[:, 0]) * (1 + 0.3 * x[:, 1])
    df["b"] = x[:, 2] ** 2 - 0.5 * x[:, 3] * x[:, 4]
    return df


@pytest.fixture(scope="module")
def table_csv(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ckpt") / "table.csv"
    _table().to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def uninterrupted(table_csv, tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("clean")
    train_network(pd.read_csv(table_csv), TrainingOptions(**OPTIONS), out_dir=out)
    return (out / "aero_nn.json").read_bytes()


def _killed_after(table_csv: Path, folder: Path, kill_after: int) -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
    args = [str(table_csv), str(folder), str(EVERY), str(kill_after), json.dumps(OPTIONS)]
    proc = subprocess.run([sys.executable, "-c", CHILD, *args], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-3000:]
    assert len(list(folder.glob("aero_training-*.pt"))) == 1, list(folder.iterdir())


# the 2nd checkpoint: Adam epoch 6 of 12; the 6th: the 2nd L-BFGS check (Adam's 4 checkpoints + 2)
@pytest.mark.parametrize(("kill_after", "resumed_at"), [(2, 6), (6, 12 + 10)])
def test_killed_training_resumes_to_the_same_bytes(table_csv, uninterrupted, tmp_path, kill_after, resumed_at):
    folder = tmp_path / "chunks"
    _killed_after(table_csv, folder, kill_after)
    out = tmp_path / "resumed"
    res = train_network(
        pd.read_csv(table_csv), TrainingOptions(**OPTIONS), out_dir=out, checkpoint_dir=folder, checkpoint_every=EVERY
    )
    assert res.resumed_at_step == resumed_at  # it went on from the checkpoint, not from the start
    assert (out / "aero_nn.json").read_bytes() == uninterrupted
    assert not list(folder.glob("aero_training-*.pt"))  # removed once the training finished


def test_checkpoint_of_another_training_is_not_resumed(table_csv, uninterrupted, tmp_path):
    folder = tmp_path / "chunks"
    _killed_after(table_csv, folder, 2)
    other = _table(seed=1)  # other data: another fingerprint, so the training starts afresh
    res = train_network(other, TrainingOptions(**OPTIONS), checkpoint_dir=folder, checkpoint_every=EVERY)
    assert res.resumed_at_step is None
    assert len(list(folder.glob("aero_training-*.pt"))) == 1  # the first training's checkpoint is kept
