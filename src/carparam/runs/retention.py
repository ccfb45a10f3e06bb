"""Retention of a car's output folder: prune old history, unused artefacts and cache entries, safely.

An output folder ``out/<car>/`` grows with every edit: ``history/`` keeps every run's document,
``artefacts/<stage>/`` every content version of every table and figure, ``.cache/`` every stage result.
:func:`plan_gc` decides what can go; :func:`collect_garbage` removes it:

* ``history/``: the newest ``keep`` archived runs stay (by file time), older ones go;
* ``runs/``: the newest ``keep`` committed run folders stay, and the current one always; older go
  (with their report, workbook and JSON);
* ``artefacts/``: a file stays when the latest outputs (``parameters.json``), a kept committed run
  folder (``runs/<id>/``, :mod:`carparam.runs.commit`) or a kept archived run reference it (the record's path),
  or when it is the JSON sidecar of such a file; others go;
* ``.cache/``: an entry (a stage result) stays when every artefact it references stays, so a cache hit
  never hands out a record of a deleted file; others go. Entries that reference no artefact stay.

Nothing the latest outputs reference is ever removed. A run holds :func:`run_lock` on the folder for its
whole duration; the collector takes the same lock, so it refuses (or waits, ``wait_s``) while a run is in
progress, and a run that starts meanwhile waits until the collector is done.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from carparam.errors import CarparamError

__all__ = ["DEFAULTS", "RunInProgress", "GcPlan", "run_lock", "plan_gc", "collect_garbage"]

#: retention settings (one place)
DEFAULTS: dict[str, Any] = {
    "keep": 20,  # archived runs kept by default [-]
    "lock_name": ".run.lock",  # in out/<car>/
    "lock_poll_s": 0.2,  # how often a waiting collector retries the lock [s]
}


class RunInProgress(CarparamError, RuntimeError):
    """A run holds the output folder's lock."""


@contextmanager
def run_lock(out_dir: str | os.PathLike, *, wait_s: float | None = None, what: str = "run", on_wait=None):
    """Hold the exclusive lock of a car output folder (``fcntl.flock`` on ``out/<car>/.run.lock``).

    Parameters
    ----------
    out_dir : path
        The car's output folder (created if absent).
    wait_s : float or None
        ``None``: wait as long as it takes (a run waits for a collector). ``0``: do not wait. ``> 0``:
        wait at most that long [s].
    what : str
        Who holds it (``run``, ``gc``): written into the lock file, shown in the refusal message.
    on_wait : callable, optional
        Called once, ``on_wait(message)``, when the lock is held by someone else and this call
        waits: the message names the folder and the holder (e.g. for the run's log).

    Raises
    ------
    RunInProgress
        The lock is held by someone else and ``wait_s`` ran out; the message names the holder.

    Notes
    -----
    The operating system releases the lock when the holder's process ends, also by a crash: a stale
    lock file never blocks anyone.
    """
    path = Path(out_dir) / DEFAULTS["lock_name"]
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = None if wait_s is None else time.monotonic() + wait_s
        said = on_wait is None
        while True:
            try:
                blocking = deadline is None and said
                fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
                break
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                if not said:
                    holder = path.read_text().strip() or "unknown"
                    on_wait(f"waiting for {path.parent}: a {holder} holds it; this run starts when it has finished")
                    said = True
                if deadline is None:
                    continue  # now blocking
                if time.monotonic() >= deadline:
                    holder = path.read_text().strip() or "unknown"
                    raise RunInProgress(
                        f"{path.parent}: a {holder} holds this output folder; waited "
                        f"{wait_s:g} s. Try again when it has finished (or wait longer)"
                    ) from None
                time.sleep(DEFAULTS["lock_poll_s"])
        os.ftruncate(fd, 0)
        os.write(fd, f"{what} (pid {os.getpid()}, since {time.strftime('%Y-%m-%dT%H:%M:%S%z')})".encode())
        try:
            yield path
        finally:
            os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _artefact_paths(obj, out: set) -> set:
    """Every ``artefacts/...`` record path inside a JSON value (recursively)."""
    if isinstance(obj, dict):
        p = obj.get("path")
        if isinstance(p, str) and p.startswith("artefacts/"):
            out.add(p)
        for v in obj.values():
            _artefact_paths(v, out)
    elif isinstance(obj, list):
        for v in obj:
            _artefact_paths(v, out)
    elif isinstance(obj, str):
        if obj.startswith("artefacts/"):  # a path given as a parameter value
            out.add(obj)
        elif obj[:1] in "{[" and "artefacts/" in obj:  # a serialized result inside a cache record
            try:
                _artefact_paths(json.loads(obj), out)
            except ValueError:
                pass
    return out


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None


@dataclass(frozen=True)
class GcPlan:
    """What :func:`collect_garbage` removes (absolute paths) and what it keeps."""

    out_dir: Path
    history: list = field(default_factory=list)  #: archived runs to remove
    artefacts: list = field(default_factory=list)  #: artefact files (and sidecars) to remove
    cache: list = field(default_factory=list)  #: cache entries to remove
    kept_runs: list = field(default_factory=list)  #: archived runs kept
    referenced: frozenset = frozenset()  #: artefact paths (relative) that stay
    run_folders: list = field(default_factory=list)  #: committed run folders ``runs/<id>`` to remove

    @property
    def files(self) -> list:
        return [*self.history, *self.artefacts, *self.cache]

    def bytes(self) -> int:
        folders = [f for d in self.run_folders for f in d.rglob("*")]
        return sum(f.stat().st_size for f in [*self.files, *folders] if f.is_file() and not f.is_symlink())


def plan_gc(out_dir: str | os.PathLike, keep: int = DEFAULTS["keep"]) -> GcPlan:
    """Decide what to prune in one car output folder (removes nothing; see module docstring).

    Raises
    ------
    ValueError
        ``keep`` is negative.
    CarparamError
        ``out_dir`` has no ``parameters.json`` (nothing tells which artefacts are in use).
    """
    from carparam.errors import InputFileError
    from carparam.runs.diff import list_runs

    if not isinstance(keep, int) or keep < 0:
        raise ValueError(f"keep = {keep!r}; expected an integer >= 0")
    out_dir = Path(out_dir).resolve()
    latest = _read_json(out_dir / "parameters.json")
    if not isinstance(latest, dict):
        raise InputFileError(
            "no readable parameters.json: cannot tell which artefacts are in use; expected a "
            "car output folder of a finished run",
            out_dir,
        )
    runs = list_runs(out_dir)
    kept = runs[len(runs) - keep :] if keep else []
    removed_runs = [r for r in runs if r not in kept]
    referenced = _artefact_paths(latest, set())
    for r in kept:
        referenced |= _artefact_paths(_read_json(r), set())
    from carparam.runs.commit import prunable_run_folders

    run_folders = prunable_run_folders(out_dir, keep)  # the newest `keep` (and the current one) stay
    for r in sorted((out_dir / "runs").glob("*/parameters.json")):  # committed run folders (carparam.runs.commit)
        if r.parent not in run_folders:
            referenced |= _artefact_paths(_read_json(r), set())
    artefacts = []
    root = out_dir / "artefacts"
    for f in sorted(root.rglob("*")) if root.is_dir() else []:
        if not f.is_file():
            continue
        rel = f.relative_to(out_dir).as_posix()
        if rel in referenced or (rel.endswith(".json") and rel[:-5] in referenced):
            continue
        artefacts.append(f)
    gone = {f.relative_to(out_dir).as_posix() for f in artefacts}
    cache = []
    cdir = out_dir / ".cache"
    for f in sorted(cdir.iterdir()) if cdir.is_dir() else []:
        if f.is_file() and _artefact_paths(_read_json(f), set()) & gone:
            cache.append(f)
    return GcPlan(out_dir, removed_runs, artefacts, cache, kept, frozenset(referenced), run_folders)


def collect_garbage(
    out_dir: str | os.PathLike, keep: int = DEFAULTS["keep"], *, wait_s: float = 0.0, dry_run: bool = False
) -> GcPlan:
    """Prune one car output folder under its lock; return the plan carried out.

    Parameters
    ----------
    out_dir : path
        ``out/<car>``.
    keep : int
        Archived runs kept (the newest).
    wait_s : float
        How long to wait for a run in progress to finish [s]; 0 refuses at once.
    dry_run : bool
        Plan only, remove nothing.

    Raises
    ------
    RunInProgress
        A run holds the folder beyond ``wait_s``.
    """
    with run_lock(out_dir, wait_s=wait_s, what="gc"):
        plan = plan_gc(out_dir, keep)
        if not dry_run:
            for f in plan.files:
                f.unlink(missing_ok=True)
            for d in plan.run_folders:
                shutil.rmtree(d, ignore_errors=True)
            for d in sorted((p for p in (Path(out_dir) / "artefacts").glob("*") if p.is_dir()), reverse=True):
                if not any(d.iterdir()):
                    d.rmdir()
    return plan
