"""Test configuration shared by every layer.

* ``shared_dir``: the public sample files in ``../shared`` (tests that need them skip with a reason
  where that folder is absent, as on a user's fresh clone).
* Prefect: every test session gets its own PREFECT_HOME and, for the flow tests, a real
  ``prefect server`` on a free 127.0.0.1 port (set before prefect is first imported).
* Order: test files run slowest first, by their times in ``tests/durations.json`` (a file not in it
  first of all), so that pytest-xdist (``--dist loadfile --no-loadscope-reorder``: the files in
  collection order) starts the long flow files first and ends on the short ones; ``make test``
  refreshes nothing: ``tools/test_timeline.py TIMELINE --write-durations tests/durations.json``
  does, from a timeline of a whole run (below).
* ``CARPARAM_TEST_TIMELINE=FILE``: each test's wall-clock start and end (set-up and teardown
  included) and the pytest-xdist worker that ran it are appended to FILE, one JSON line per test
  (``tools/test_timeline.py FILE`` prints each worker's files in order and its busy time).
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path

import pytest

from tests import processes

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
DURATIONS = REPO / "tests" / "durations.json"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_PREFECT_HOME = tempfile.mkdtemp(prefix="carparam-test-prefect-")
_PREFECT_PORT = _free_port()
os.environ["PREFECT_HOME"] = _PREFECT_HOME
os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
os.environ["PREFECT_API_URL"] = f"http://127.0.0.1:{_PREFECT_PORT}/api"
os.environ.setdefault("MPLBACKEND", "Agg")
processes.install()  # SIGTERM / SIGINT stop the servers and clusters the fixtures started
# the process of the outermost pytest (its xdist workers inherit it): a pytest that a test starts
# in a subprocess writes no timeline
os.environ.setdefault("CARPARAM_TEST_TIMELINE_SESSION", str(os.getpid()))


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` beside the repository, or skip."""
    if not SHARED.is_dir():
        pytest.skip("../shared is absent (a fresh clone without the shared samples); sample-file tests skipped")
    return SHARED


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def prefect_server():
    """A real Prefect server (SQLite) on 127.0.0.1 for this test session; yields the API URL."""
    from deployments.server import start

    proc = processes.track(start(_PREFECT_PORT, wait_s=120.0, log=Path(_PREFECT_HOME) / "server.log"), "prefect server")
    try:
        yield os.environ["PREFECT_API_URL"]
    finally:
        import signal

        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=20)
        except (ProcessLookupError, Exception):
            pass
        processes.untrack(proc)


@pytest.fixture(scope="session")
def reference_car_built(repo_root) -> Path:
    """The reference car folder with its FMUs built.

    ``make check`` and ``make test`` build them first (``make fmus``) and say so
    (``CARPARAM_FMUS_BUILT=1``): the staleness check (about 10 s) is then not repeated per worker.
    """
    import fcntl

    from refcar.build import build_car_fmus

    car = repo_root / "data" / "cars" / "f3-ref"
    if os.environ.get("CARPARAM_FMUS_BUILT") == "1":
        return car
    # one build at a time: pytest-xdist workers each run this session fixture
    (car / "fmus").mkdir(exist_ok=True)
    with open(car / "fmus" / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        build_car_fmus(car)
    return car


@pytest.fixture
def car_copy(reference_car_built, tmp_path) -> Path:
    """A private copy of the reference car folder (built FMUs included) that a test may edit."""
    dst = tmp_path / "f3-ref"
    shutil.copytree(reference_car_built, dst)
    return dst


def pytest_collection_modifyitems(session, config, items) -> None:
    """Test files slowest first (``tests/durations.json`` [s]; a file not there first of all), each
    file's tests in their own order."""
    recorded: dict[str, float] = json.loads(DURATIONS.read_text()) if DURATIONS.exists() else {}
    files: dict[str, list] = {}
    for item in items:
        files.setdefault(item.nodeid.split("::", 1)[0], []).append(item)
    order = sorted(files, key=lambda f: -recorded.get(f, float("inf")))
    items[:] = [item for f in order for item in files[f]]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With ``CARPARAM_TEST_TIMELINE`` set, append this test's worker, start and end [s since the epoch]."""
    timeline = os.environ.get("CARPARAM_TEST_TIMELINE")
    outermost = hasattr(item.config, "workerinput") or os.environ["CARPARAM_TEST_TIMELINE_SESSION"] == str(os.getpid())
    start = time.time()
    yield
    if timeline and outermost:
        worker = getattr(item.config, "workerinput", {}).get("workerid", "main")
        line = json.dumps({"worker": worker, "test": item.nodeid, "start": start, "end": time.time()})
        with open(timeline, "a") as f:  # one short write per line: workers append side by side
            f.write(line + "\n")


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_PREFECT_HOME, ignore_errors=True)
