"""Full-car runs shared by the flow tests that only start from them (fixtures in tests/flows/conftest.py).

``short_run`` is one cold run of a reference-car copy with a short aero training (the flow's behaviour
is tested, not the network), made once per test session: the first pytest-xdist worker that needs it
runs it (:func:`build_once`: a file lock in the session's temporary folder, which every worker sees),
another worker that needs it meanwhile waits for it, later ones take it as built. A test never edits
it: it takes its own copy (the ``short_run_copy`` fixture, or :func:`copy_run` in a module fixture).
The stage cache is keyed on content, not on paths, and lives in the output root (``.cache``), so a
copy reruns nothing until the test edits it, as the original would, whichever worker's Prefect server
it reruns on. The cold run's task-run states are read from the server that ran it and kept beside it
(:attr:`FlowRun.task_states`).

``reference_run`` is the reference car run as a user runs it (full training, ``carparam run``), read
by the own-car walkthrough and the model test; it is shared between the workers the same way.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path


def short_training(car: Path) -> None:
    """Keep the aero training of the test car short (the flow's behaviour, not the net, is tested)."""
    toml = car / "car.toml"
    text = toml.read_text()
    assert "max_iterations = 100" in text
    toml.write_text(text.replace("max_iterations = 100", "max_iterations = 3"))


@dataclass(frozen=True)
class FlowRun:
    """A car folder, the output root a full-car run of it wrote and the run's task-run states
    (stage or task name -> 'Completed', 'Cached', ..., as the Prefect server that ran it recorded them)."""

    car: Path
    out: Path
    task_states: dict[str, str | None]


def copy_run(run: FlowRun, dest: Path) -> FlowRun:
    """A private copy of ``run``'s car and output root under ``dest`` (mtimes and relative links kept)."""
    car, out = dest / run.car.name, dest / "out"
    shutil.copytree(run.car, car, symlinks=True)
    shutil.copytree(run.out, out, symlinks=True)
    return FlowRun(car, out, run.task_states)


def session_folder(tmp_path_factory) -> Path:
    """The temporary folder of this test session that every pytest-xdist worker sees (each worker's
    own base folder is a subfolder ``popen-gw<n>`` of it; without xdist, the base folder itself)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def build_once(folder: Path, build: Callable[[Path], None]) -> Path:
    """``folder``, filled by ``build(folder)`` once per test session.

    The first worker to ask builds it while holding ``<folder>.lock``; a worker asking meanwhile
    waits on the lock; later ones find ``<folder>.done`` and take it as it is. A build that raised
    leaves no ``.done``: the next worker to ask builds it again (and fails the same way, in its test).
    """
    done = folder.with_name(folder.name + ".done")
    with open(folder.with_name(folder.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir(parents=True)
            build(folder)
            done.touch()
    return folder


def task_states(flow_run_id, expected: Iterable[str], timeout_s: float = 60.0) -> dict[str, str | None]:
    """Task name -> state name ('Completed', 'Cached', ...) of one flow run, read from the server.

    Task-run states reach the server as events, a little after the flow returns: poll (bounded, for
    ``timeout_s`` [s]) until every ``expected`` task run is there in a final state.
    """
    import anyio
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    async def read():
        async with get_client() as client:
            runs = await client.read_task_runs(flow_run_filter=FlowRunFilter(id=FlowRunFilterId(any_=[flow_run_id])))
            return {r.name.rsplit("-", 1)[0]: (r.state.name if r.state else None) for r in runs}

    expected = tuple(expected)
    deadline = time.monotonic() + timeout_s
    while True:
        states = anyio.run(read)
        if all(states.get(name) in ("Completed", "Cached") for name in expected) or time.monotonic() > deadline:
            return states
        time.sleep(0.5)


def save_task_states(folder: Path, states: dict[str, str | None]) -> None:
    (folder / "task_states.json").write_text(json.dumps(states, indent=1, sort_keys=True))


def load_task_states(folder: Path) -> dict[str, str | None]:
    return json.loads((folder / "task_states.json").read_text())
