"""Full-car runs shared by the flow tests that only start from them (fixtures in tests/flows/conftest.py).

``short_run`` is one cold run of a reference-car copy with a short aero training (the flow's behaviour
is tested, not the network), made once per test session, that is once per pytest-xdist worker that runs
one of its tests (``make test`` sends each test file to one worker, ``--dist loadfile``). A test never
edits it: it takes its own copy (the ``short_run_copy`` fixture, or :func:`copy_run` in a module
fixture). The stage cache is keyed on content, not on paths, so a copy reruns nothing until the test
edits it, as the original would.

``reference_run`` is the reference car run as a user runs it (full training, ``carparam run``), read
by the own-car walkthrough and the model test.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any


def short_training(car: Path) -> None:
    """Keep the aero training of the test car short (the flow's behaviour, not the net, is tested)."""
    toml = car / "car.toml"
    text = toml.read_text()
    assert "max_iterations = 100" in text
    toml.write_text(text.replace("max_iterations = 100", "max_iterations = 3"))


@dataclass(frozen=True)
class FlowRun:
    """A car folder, the output root a full-car run of it wrote and the run's final Prefect state."""

    car: Path
    out: Path
    state: Any


def copy_run(run: FlowRun, dest: Path) -> FlowRun:
    """A private copy of ``run``'s car and output root under ``dest`` (mtimes and relative links kept)."""
    car, out = dest / run.car.name, dest / "out"
    shutil.copytree(run.car, car, symlinks=True)
    shutil.copytree(run.out, out, symlinks=True)
    return FlowRun(car, out, run.state)
