"""Fixtures of the flow tests: the shared runs (tests/flows/shared_run.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.flows.shared_run import (
    FlowRun,
    build_once,
    copy_run,
    load_task_states,
    save_task_states,
    session_folder,
    short_training,
    task_states,
)

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def short_run(prefect_server, reference_car_built, tmp_path_factory) -> FlowRun:
    """One cold full-car run (every stage computed) of the reference car with a short training, shared
    by every pytest-xdist worker of the session (:func:`~tests.flows.shared_run.build_once`)."""
    from carparam.registry import STAGES
    from flows.full_car import full_car

    car_name = reference_car_built.name

    def build(base: Path) -> None:
        car = base / car_name
        shutil.copytree(reference_car_built, car)
        short_training(car)
        state = full_car(car=str(car), out=str(base / "out"), return_state=True)
        assert state.is_completed(), state
        expected = [s.name for s in STAGES] + ["write-outputs"]
        save_task_states(base, task_states(state.state_details.flow_run_id, expected))

    base = build_once(session_folder(tmp_path_factory) / "short-run", build)
    return FlowRun(base / car_name, base / "out", load_task_states(base))


@pytest.fixture
def short_run_copy(short_run, tmp_path) -> FlowRun:
    """This test's own copy of :func:`short_run`'s car and output root, to edit and rerun."""
    return copy_run(short_run, tmp_path)


@pytest.fixture(scope="session")
def reference_run(prefect_server, reference_car_built, tmp_path_factory) -> Path:
    """The reference car's run folder (``parameters.json``, ``aero_nn.json``), full training, as a user
    runs it (``carparam run``, exit status 0 or 3), shared by every pytest-xdist worker of the session
    (:func:`~tests.flows.shared_run.build_once`); tests only read it. ``CARPARAM_REFERENCE_RUN=out/f3-ref``
    takes an existing reference run instead of running one."""
    given = os.environ.get("CARPARAM_REFERENCE_RUN")
    if given:
        return Path(given)

    def build(out: Path) -> None:
        res = subprocess.run(
            [sys.executable, "-m", "flows.cli", "run", "--car", str(reference_car_built), "--out", str(out)],
            cwd=REPO,
            env=dict(os.environ, PYTHONPATH=f"{REPO / 'src'}{os.pathsep}{REPO}"),
            capture_output=True,
            text=True,
            timeout=1800,
        )
        assert res.returncode in (0, 3), res.stderr[-3000:]

    return build_once(session_folder(tmp_path_factory) / "reference-out", build) / reference_car_built.name
