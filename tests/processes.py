"""Processes the tests start (Prefect servers, Dask schedulers and workers) never outlive the tests.

A fixture that starts a process in its own session (``start_new_session=True``: a signal to pytest
does not reach it) passes it to :func:`track`. :func:`install` (called by ``tests/conftest.py``)
makes SIGTERM and SIGINT stop every tracked process group first: SIGINT then goes on as pytest's
KeyboardInterrupt (fixtures torn down), SIGTERM ends pytest as the signal would. A normal end
stops them through the fixtures' own teardown; :func:`untrack` forgets a process stopped there.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

_TRACKED: dict[int, str] = {}  # process group id -> what it is
_LOCK = threading.Lock()


def track(proc: subprocess.Popen, what: str) -> subprocess.Popen:
    """Stop ``proc``'s process group (its pid: started with ``start_new_session=True``) on SIGTERM / SIGINT."""
    track_group(proc.pid, what)
    return proc


def track_group(pgid: int, what: str) -> None:
    """Stop the process group ``pgid`` (e.g. a server another command started) on SIGTERM / SIGINT."""
    with _LOCK:
        _TRACKED[pgid] = what


def untrack(proc: subprocess.Popen | int) -> None:
    with _LOCK:
        _TRACKED.pop(proc if isinstance(proc, int) else proc.pid, None)


def stop_tracked(grace_s: float = 10.0) -> list[str]:
    """SIGTERM every tracked process group, SIGKILL what is left after ``grace_s``; what was stopped."""
    with _LOCK:
        groups = dict(_TRACKED)
        _TRACKED.clear()
    for pgid in groups:
        try:
            os.killpg(pgid, signal.SIGTERM)
        except (ProcessLookupError, PermissionError):
            pass
    deadline = time.monotonic() + grace_s
    alive = set(groups)
    while alive and time.monotonic() < deadline:
        for pgid in list(alive):
            try:
                os.waitpid(pgid, os.WNOHANG)  # reap a child of this process; others just end
            except ChildProcessError:
                pass
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                alive.discard(pgid)
        time.sleep(0.1)
    for pgid in alive:
        try:
            os.killpg(pgid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return list(groups.values())


def _on_signal(signum, frame) -> None:
    stop_tracked()
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def install() -> None:
    """Stop the tracked processes on SIGTERM and SIGINT (in the main thread; a no-op elsewhere)."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
