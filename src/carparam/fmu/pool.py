"""Worker processes for FMU batches: started once, reused by every batch, killed on a hang or a crash.

``FmuPool`` holds ``n_workers`` processes, forked from a ``forkserver`` that has imported the runner
and FMPy once (safe beside the threads of a Prefect flow, which the fork server does not have; a
worker then starts in milliseconds, and the import cost is paid once per flow process).
Each worker opens FMUs by path and keeps them open (the runner's per-process cache), so the second
batch on the same FMU pays neither process start nor extraction. A worker publishes the simulated
time and the case it runs in shared memory; the parent kills a worker whose case runs longer than
its timeout and reports the FMU, the case's start values and the simulated time reached. A worker
that dies (segfault, abort) is reported the same way and replaced; the pool stays usable.

Use from a flow (one pool per flow run)::

    with FmuPool(2) as pool, use_pool(pool):
        ...   # every run_batch(..., n_jobs > 1) of every stage runs on these workers

or pass it explicitly: ``run_batch(fmu, cases, output=..., pool=pool)``.
"""

from __future__ import annotations

import atexit
import contextlib
import glob
import multiprocessing as mp
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import wait
from typing import Any

import numpy as np

from carparam.errors import FmuError

__all__ = [
    "FmuPool",
    "worker_start_estimate_s",
    "use_pool",
    "current_pool",
    "single_worker",
    "run_pool",
    "keep_run_pools",
]

_DEFAULT: list = []  # the pools of enclosing use_pool() blocks, innermost last
_DEFAULT_LOCK = threading.Lock()


@contextlib.contextmanager
def use_pool(pool: FmuPool):
    """Within the block, every ``run_batch(..., n_jobs > 1)`` without ``pool`` or ``dask_address`` uses ``pool``.

    Process-wide (every thread: Prefect runs tasks in threads), so a flow wires its stages to one set
    of workers with one line.
    """
    with _DEFAULT_LOCK:
        _DEFAULT.append(pool)
    try:
        yield pool
    finally:
        with _DEFAULT_LOCK:
            _DEFAULT.remove(pool)


def current_pool() -> FmuPool | None:
    """The pool of the innermost :func:`use_pool` block, if any."""
    with _DEFAULT_LOCK:
        return _DEFAULT[-1] if _DEFAULT else None


_SPARE: list = []  # started one-worker pools of single_worker(), idle


@contextlib.contextmanager
def single_worker():
    """A started one-worker pool for runs that would otherwise run unguarded in this process.

    Borrowed for the block and kept afterwards (with the FMUs it has opened) for the next caller;
    concurrent callers (Prefect's task threads) each get their own. Closed when this process exits.
    """
    with _DEFAULT_LOCK:
        pool = _SPARE.pop() if _SPARE else None
    if pool is None:
        pool = FmuPool(1)
    try:
        yield pool
    finally:
        with _DEFAULT_LOCK:
            _SPARE.append(pool)


_KEPT: dict[int, list] = {}  # n_workers -> idle pools of run_pool(), kept between runs (keep_run_pools)
_KEEP = [False]


def keep_run_pools(keep: bool = True) -> None:
    """Keep the pools of :func:`run_pool` between runs in this process (a long-lived process runs many).

    Their workers stay started and keep the FMUs they have opened (extracted, instantiated; reset
    before each run as between the runs of one batch), so the next run pays neither. Off by
    default: a process that runs one flow run closes its pool with it. ``keep=False`` closes the
    idle kept pools.
    """
    _KEEP[0] = bool(keep)
    if not keep:
        with _DEFAULT_LOCK:
            idle = [p for pools in _KEPT.values() for p in pools]
            _KEPT.clear()
        for pool in idle:
            pool.close()


@contextlib.contextmanager
def run_pool(n_workers: int):
    """The FMU pool of one run: ``n_workers`` workers started on first use.

    With :func:`keep_run_pools`, an idle pool of the same size left by an earlier run in this
    process is borrowed (concurrent runs each get their own) and kept afterwards; else the pool is
    closed when the block ends. Kept pools are closed when this process exits.
    """
    pool = None
    if _KEEP[0]:
        with _DEFAULT_LOCK:
            idle = _KEPT.get(n_workers)
            pool = idle.pop() if idle else None
    if pool is None:
        pool = FmuPool(n_workers, start=False)
    try:
        yield pool
    finally:
        if _KEEP[0]:
            with _DEFAULT_LOCK:
                _KEPT.setdefault(n_workers, []).append(pool)
        else:
            pool.close()


@atexit.register
def _close_spares() -> None:
    with _DEFAULT_LOCK:
        spares = list(_SPARE) + [p for idle in _KEPT.values() for p in idle]
        _SPARE.clear()
        _KEPT.clear()
    for pool in spares:
        pool.close()


#: Modules the fork server imports once, so that every worker forked from it has them.
PRELOAD = ["carparam.fmu.batch", "fmpy", "fmpy.fmi2", "fmpy.fmi3", "fmpy.sundials", "fmpy.simulation"]
_SERVER_STARTED = False
#: Cost of starting workers [s]: the fork server's imports the first time, a fork afterwards.
START_COST_S = {"first": 0.6, "later": 0.05}


def worker_start_estimate_s() -> float:
    """Estimated wall time to start a pool's workers now [s] (the fork server, if not yet running)."""
    return START_COST_S["later"] if _SERVER_STARTED else START_COST_S["first"]


def _context():
    global _SERVER_STARTED
    try:
        ctx = mp.get_context("forkserver")
        if not _SERVER_STARTED:
            ctx.set_forkserver_preload(PRELOAD)
    except ValueError:  # pragma: no cover - platforms without fork
        ctx = mp.get_context("spawn")
    return ctx


#: first element of a run_calls message (a chunk message starts with its integer task id)
_CALL = "call"


def _worker_main(conn, progress_raw):
    from carparam.fmu.batch import _run_chunk
    from carparam.fmu.instance import _remove_extracted, set_run_progress

    set_run_progress(np.frombuffer(progress_raw, dtype=np.float64))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            _remove_extracted()  # a worker ends with os._exit: atexit handlers do not run
            return
        if msg[0] == _CALL:  # a whole run in one call (run_calls): the function, its arguments
            _, task_id, fn, args, kwargs = msg
            try:
                reply = ("ok", task_id, fn(*args, **kwargs))
            except Exception as exc:  # noqa: BLE001 - sent back to the parent as text
                reply = ("err", task_id, f"{type(exc).__name__}: {exc}")
            try:
                conn.send(reply)
            except OSError:
                _remove_extracted()
                return
            continue
        task_id, path, cases, output, options, first_index = msg
        try:
            reply = ("ok", task_id, _run_chunk(path, cases, output, options, first_index=first_index))
        except Exception as exc:  # noqa: BLE001 - sent back to the parent as text
            reply = ("err", task_id, f"{type(exc).__name__}: {exc}" if not isinstance(exc, FmuError) else str(exc))
        try:
            conn.send(reply)
        except OSError:  # the parent is gone (killed, crashed): nobody waits for the result; end quietly
            _remove_extracted()
            return


@contextlib.contextmanager
def _main_hidden():
    """Start a worker without it importing this process's ``__main__`` again.

    The worker needs nothing from it, and the import would cost a flow module's imports (Prefect)
    in every worker, or fail for a script without a ``__main__`` guard.
    """
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if main is not None and k in main.__dict__}
    try:
        if "__spec__" in saved:
            main.__spec__ = None
        if "__file__" in saved:
            del main.__file__
        yield
    finally:
        if main is not None:
            main.__dict__.update(saved)


class _Worker:
    def __init__(self, ctx):
        self.progress_raw = ctx.RawArray("d", 3)
        self.progress = np.frombuffer(self.progress_raw, dtype=np.float64)
        self.progress[:] = (np.nan, -1.0, 0.0)
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, self.progress_raw), daemon=True)
        with _main_hidden():
            self.proc.start()
        child.close()
        self.task = None  # (task_id, chunk range, cases)

    def alive(self) -> bool:
        return self.proc.is_alive()

    def kill(self):
        try:
            self.proc.kill()
        except Exception:  # pragma: no cover
            pass
        self.proc.join(5)
        self.conn.close()
        from carparam.fmu.instance import EXTRACT_PREFIX

        # the FMUs the killed worker had extracted (its folders carry its pid)
        for folder in glob.glob(os.path.join(tempfile.gettempdir(), f"{EXTRACT_PREFIX}{self.proc.pid}-*")):
            shutil.rmtree(folder, ignore_errors=True)


class FmuPool:
    """Worker processes for :func:`carparam.fmu.batch.run_batch`, started once and reused.

    Parameters
    ----------
    n_workers : int
        Number of worker processes.
    start : bool
        Start the workers now (else on first use).

    Notes
    -----
    Close it (``with`` block or :meth:`close`) when the flow run ends.
    """

    def __init__(self, n_workers: int = 2, *, start: bool = True):
        if not (isinstance(n_workers, int) and n_workers >= 1):
            raise ValueError(f"n_workers = {n_workers!r}; expected an integer >= 1")
        self.n_workers = n_workers
        self._ctx = _context()
        self._workers: list[_Worker] = []
        self._next_id = 0
        self.started_at: float | None = None
        # one batch at a time: stages running concurrently (Prefect's thread pool) share the workers,
        # and a worker's pipe carries one chunk at a time
        self._lock = threading.RLock()
        if start:
            self.start()

    def start(self) -> FmuPool:
        """Start the missing workers (all of them the first time)."""
        global _SERVER_STARTED
        while len(self._workers) < self.n_workers:
            self._workers.append(_Worker(self._ctx))
        _SERVER_STARTED = True
        if self.started_at is None:
            self.started_at = time.perf_counter()
        return self

    @property
    def warm(self) -> bool:
        """Whether every worker is already started."""
        return len(self._workers) == self.n_workers and all(w.alive() for w in self._workers)

    def __enter__(self) -> FmuPool:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop every worker."""
        with self._lock:
            self._close()

    def _close(self) -> None:
        for w in self._workers:
            try:
                w.conn.send(None)
            except Exception:
                pass
        for w in self._workers:
            w.proc.join(2)
            if w.proc.is_alive():
                w.kill()
        self._workers = []

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def run_chunks(
        self,
        path: str,
        cases: list,
        chunks: list[range],
        output: list[str],
        options: dict,
        *,
        store: Callable[[range, list], None],
        timeout_s: Callable[[Any], float],
        timeout_option: str = "the timeout_s argument of run_batch",
        n_workers: int | None = None,
    ) -> None:
        """Run the chunks on the workers; ``store(range, results)`` is called for each finished chunk.

        On a failed, hung or crashed case, the chunks already running finish (and are stored), no new
        chunk starts, and one :class:`FmuError` names the FMU, the case and what happened. Batches of
        several threads take turns (the pool runs one batch at a time). A hang's message names
        ``timeout_option``, where the limit is raised.
        """
        with self._lock:
            self._run_chunks(
                path,
                cases,
                chunks,
                output,
                options,
                store=store,
                timeout_s=timeout_s,
                timeout_option=timeout_option,
                n_workers=n_workers,
            )

    def _run_chunks(self, path, cases, chunks, output, options, *, store, timeout_s, timeout_option, n_workers) -> None:
        self.start()
        for i, w in enumerate(self._workers):  # replace workers that died since the last batch
            if not w.alive():
                w.kill()
                self._workers[i] = _Worker(self._ctx)
        workers = self._workers[: (n_workers or self.n_workers)]
        todo = list(chunks)
        error: str | None = None
        busy: dict[int, _Worker] = {}
        while todo or busy:
            for w in workers:
                if w.task is None and todo and error is None:
                    rng = todo.pop(0)
                    self._next_id += 1
                    chunk_cases = [cases[i] for i in rng]
                    w.progress[:] = (np.nan, -1.0, time.time())
                    w.task = (self._next_id, rng, chunk_cases)
                    w.conn.send((self._next_id, path, chunk_cases, output, options, rng.start))
                    busy[id(w)] = w
            if not busy:
                break
            deadline = None
            for w in busy.values():
                case = int(w.progress[1])
                if case >= 0:
                    limit = w.progress[2] + timeout_s(cases[case])
                    deadline = limit if deadline is None else min(deadline, limit)
            wait_s = 0.5 if deadline is None else max(0.0, min(0.5, deadline - time.time()))
            ready = wait([w.conn for w in busy.values()] + [w.proc.sentinel for w in busy.values()], wait_s)
            for w in list(busy.values()):
                if w.conn in ready:
                    try:
                        status, task_id, payload = w.conn.recv()
                    except (EOFError, OSError):
                        status, payload = "died", None
                    if status == "ok":
                        rng = w.task[1]
                        w.task = None
                        busy.pop(id(w))
                        store(rng, payload)
                        continue
                    if status == "err":
                        w.task = None
                        busy.pop(id(w))
                        error = error or payload
                        continue
                if w.proc.sentinel in ready or not w.alive():
                    w.proc.join(1)
                    error = error or self._describe(path, w, cases, "crashed", self._exit_text(w.proc.exitcode))
                    self._replace(w, workers)
                    busy.pop(id(w))
                    continue
                case = int(w.progress[1])
                if case >= 0 and time.time() - w.progress[2] > timeout_s(cases[case]):
                    limit = timeout_s(cases[case])
                    error = error or self._describe(
                        path,
                        w,
                        cases,
                        "hung",
                        f"no result within the {limit:g} s timeout; worker killed; to allow longer, set {timeout_option}",
                    )
                    self._replace(w, workers)
                    busy.pop(id(w))
        if error is not None:
            raise FmuError(error)

    def run_calls(self, calls: list, *, timeout_s: list, names: list) -> list:
        """Run ``fn(*args, **kwargs)`` for each ``(fn, args, kwargs)`` of ``calls`` on the workers, in parallel.

        For a whole closed-loop run (a driven lap) rather than a batch of cases: ``fn`` is a
        module-level function (it is pickled), its result is returned in the order of ``calls``.
        A call that runs longer than its ``timeout_s`` [s] (wall) has its worker killed; a worker
        that dies is replaced; the calls already running finish, no new one starts, and one
        :class:`FmuError` names the call (``names``) and what happened. A call that raises makes
        the same error with the exception's type and text (return the outcome instead where the
        caller needs the exception's type).
        """
        with self._lock:
            self.start()
            for i, w in enumerate(self._workers):
                if not w.alive():
                    w.kill()
                    self._workers[i] = _Worker(self._ctx)
            return self._run_calls(list(calls), list(timeout_s), list(names))

    def _run_calls(self, calls: list, timeout_s: list, names: list) -> list:
        workers = list(self._workers)
        results: list = [None] * len(calls)
        todo = list(range(len(calls)))
        busy: dict[int, tuple[_Worker, int, float]] = {}  # id(worker) -> worker, call index, start time
        error: str | None = None
        while todo or busy:
            for w in workers:
                if id(w) not in busy and todo and error is None:
                    k = todo.pop(0)
                    fn, args, kwargs = calls[k]
                    self._next_id += 1
                    w.conn.send((_CALL, self._next_id, fn, tuple(args), dict(kwargs)))
                    busy[id(w)] = (w, k, time.time())
            if not busy:
                break
            deadline = min(t0 + timeout_s[k] for _, k, t0 in busy.values())
            ready = wait(
                [w.conn for w, _, _ in busy.values()] + [w.proc.sentinel for w, _, _ in busy.values()],
                max(0.0, min(0.5, deadline - time.time())),
            )
            for key, (w, k, t0) in list(busy.items()):
                if w.conn in ready:
                    try:
                        status, _, payload = w.conn.recv()
                    except (EOFError, OSError):
                        status, payload = "died", None
                    if status in ("ok", "err"):
                        busy.pop(key)
                        if status == "ok":
                            results[k] = payload
                        else:
                            error = error or f"{names[k]}: {payload}"
                        continue
                if w.proc.sentinel in ready or not w.alive():
                    w.proc.join(1)
                    error = error or f"{names[k]}: {self._exit_text(w.proc.exitcode)}"
                elif time.time() - t0 > timeout_s[k]:
                    error = error or f"{names[k]}: no result within the {timeout_s[k]:g} s timeout; worker killed"
                else:
                    continue
                self._replace(w, workers)
                busy.pop(key)
        if error is not None:
            raise FmuError(error)
        return results

    def _replace(self, w: _Worker, workers: list) -> None:
        w.kill()
        new = _Worker(self._ctx)
        self._workers[self._workers.index(w)] = new
        if w in workers:
            workers[workers.index(w)] = new

    @staticmethod
    def _exit_text(code) -> str:
        if code is not None and code < 0:
            try:
                return f"worker died with signal {signal.Signals(-code).name}"
            except ValueError:
                return f"worker died with signal {-code}"
        return f"worker exited with code {code}"

    @staticmethod
    def _describe(path: str, w: _Worker, cases: list, what: str, detail: str) -> str:
        case = int(w.progress[1])
        t = w.progress[0]
        if case < 0:
            return f"{path}: FMU {what} before its first case started: {detail}"
        sv = cases[case].start_values or {}
        shown = ", ".join(f"{k} = {v!r}" for k, v in list(sv.items())[:10]) + (" ..." if len(sv) > 10 else "")
        reached = "before the first step" if np.isnan(t) else f"at simulated t = {t:g} s"
        return f"{path}: FMU {what} in case {case} (start values: {shown or 'the FMU defaults'}) {reached}: {detail}"
