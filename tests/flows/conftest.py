"""Fixtures of the flow tests: the shared runs (tests/flows/shared_run.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.flows.shared_run import FlowRun, copy_run, short_training

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def short_run(prefect_server, reference_car_built, tmp_path_factory) -> FlowRun:
    """One cold full-car run (every stage computed) of the reference car with a short training."""
    from flows.full_car import full_car

    base = tmp_path_factory.mktemp("short-run")
    car = base / reference_car_built.name
    shutil.copytree(reference_car_built, car)
    short_training(car)
    state = full_car(car=str(car), out=str(base / "out"), return_state=True)
    assert state.is_completed(), state
    return FlowRun(car, base / "out", state)


@pytest.fixture
def short_run_copy(short_run, tmp_path) -> FlowRun:
    """This test's own copy of :func:`short_run`'s car and output root, to edit and rerun."""
    return copy_run(short_run, tmp_path)


@pytest.fixture(scope="session")
def reference_run(prefect_server, reference_car_built, tmp_path_factory) -> Path:
    """The reference car's run folder (``parameters.json``, ``aero_nn.json``), full training, as a user
    runs it (``carparam run``, exit status 0 or 3); tests only read it. ``CARPARAM_REFERENCE_RUN=out/f3-ref``
    takes an existing reference run instead of running one."""
    given = os.environ.get("CARPARAM_REFERENCE_RUN")
    if given:
        return Path(given)
    out = tmp_path_factory.mktemp("reference-out")
    res = subprocess.run(
        [sys.executable, "-m", "flows.cli", "run", "--car", str(reference_car_built), "--out", str(out)],
        cwd=REPO,
        env=dict(os.environ, PYTHONPATH=f"{REPO / 'src'}{os.pathsep}{REPO}"),
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert res.returncode in (0, 3), res.stderr[-3000:]
    return out / reference_car_built.name
