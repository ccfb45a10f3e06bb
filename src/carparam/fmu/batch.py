"""Batches of FMU runs: many cases of one FMU, in chunks over worker processes or a Dask cluster, cached per chunk.

Chunks of runs fan out over worker processes (:class:`carparam.fmu.pool.FmuPool`, killed and
reported on a hang or a crash) or a Dask cluster; FMU instances cannot be pickled: workers receive
the FMU path and open it themselves.

Where the runs of :func:`run_batch` go: a given ``pool`` (the chunks to at most as many workers as
there are chunks); else with ``n_jobs`` > 1 the pool of an enclosing
:func:`carparam.fmu.pool.use_pool` block (one pool per flow run, shared by the stages); else, with
``auto_workers``, the first case runs alone and more workers start only when the batch's estimated
serial time exceeds what starting them costs (:func:`carparam.fmu.pool.worker_start_estimate_s`)
and ``DEFAULTS["fanout_min_serial_s"]``; a single run goes to a guarded worker kept for the next
call (``isolate``, :func:`carparam.fmu.pool.single_worker`), so a hang is killed after its timeout
and a crash (segfault, abort) is reported instead of taking this process down (``isolate=False``
runs in this process, unguarded). A run's timeout is ``timeout_s`` where given, else
:func:`~carparam.fmu.defaults.default_timeout_s` of its simulated span and the FMU's stated cost;
a run past it is killed and reported with the FMU, its case, start values, the simulated time
reached and ``timeout_option``. Runs on a Dask cluster are not timed out.

The chunk cache (``chunk_cache``): every finished chunk is stored as ``<sha256>.npz`` (written
atomically), keyed by the FMU's content, the chunk's cases, the outputs and the options; a rerun
after a crash (or of an unchanged sweep) loads the finished chunks and runs only the others.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from carparam.errors import FmuError
from carparam.fmu.defaults import DEFAULTS, default_timeout_s
from carparam.fmu.description import check_variables, read_fmu_description
from carparam.fmu.instance import run_progress
from carparam.fmu.simulate import simulate_fmu
from carparam.io.car import sha256_file as _sha256_file


@dataclass(frozen=True)
class BatchCase:
    """One run of a batch.

    Parameters
    ----------
    start_values : dict, optional
        Start values by FMU variable name (parameters and inputs).
    inputs : numpy structured array, optional
        Field ``time`` [s] plus one field per input variable, linearly interpolated.
    stop_time : float, optional
        Stop time [s]; ``None`` = the FMU's default experiment.
    stop_when : callable, optional
        Ends the run early on its own simulated signals (:func:`~carparam.fmu.simulate.simulate_fmu`'s
        ``stop_when``). Pickled to the workers and part of the chunk cache's key through its
        ``repr``: a module-level frozen dataclass (its repr names its class and fields).
    """

    start_values: dict | None = None
    inputs: np.ndarray | None = None
    stop_time: float | None = None
    stop_when: Callable[[Mapping[str, np.ndarray]], bool] | None = None


def _run_chunk(
    path: str, cases: list[BatchCase], output: list[str], options: dict, *, first_index: int = 0
) -> list[np.ndarray]:
    import time as _time

    out = []
    progress = run_progress()
    for j, c in enumerate(cases):
        if progress is not None:
            progress[:] = (np.nan, first_index + j, _time.time())
        out.append(
            simulate_fmu(
                path,
                start_values=c.start_values,
                inputs=c.inputs,
                output=output,
                stop_time=c.stop_time if c.stop_time is not None else options.get("stop_time"),
                stop_when=c.stop_when,
                **{k: v for k, v in options.items() if k != "stop_time"},
            )
        )
    return out


def _chunks(n: int, chunk_size: int) -> list[range]:
    return [range(i, min(n, i + chunk_size)) for i in range(0, n, chunk_size)]


def _chunk_key(fmu_sha: str, cases: list[BatchCase], output: list[str], options: dict) -> str:
    h = hashlib.sha256()
    h.update(fmu_sha.encode())
    h.update(repr((output, sorted(options.items()))).encode())
    for c in cases:
        h.update(repr(sorted((c.start_values or {}).items())).encode())
        h.update(repr(c.stop_time).encode())
        if c.stop_when is not None:
            h.update(repr(c.stop_when).encode())
        if c.inputs is not None:
            h.update(repr(c.inputs.dtype.descr).encode())
            h.update(np.ascontiguousarray(c.inputs).tobytes())
    return h.hexdigest()


def _load_chunk(path: Path, n: int) -> list[np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            res = [z[f"r{i}"] for i in range(n)]
        return res
    except (OSError, KeyError, ValueError):
        return None


def _save_chunk(path: Path, results: list[np.ndarray]) -> None:
    from carparam.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            arrays: dict[str, Any] = {f"r{i}": r for i, r in enumerate(results)}
            np.savez(f, **arrays)


def run_batch(
    filename: str | os.PathLike,
    cases: Sequence[BatchCase],
    *,
    output: Sequence[str],
    n_jobs: int = 1,
    chunk_size: int | None = None,
    dask_address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    dask_timeout_s: float = 10.0,
    chunk_cache: str | os.PathLike | None = None,
    pool=None,
    timeout_s: float | None = None,
    wall_s_per_simulated_s: float | None = None,
    timeout_option: str | None = None,
    isolate: bool | None = None,
    auto_workers: bool = True,
    **options,
) -> list[np.ndarray]:
    """Run many cases of one FMU, fanned out in chunks (where they run, timeouts, cache: module docstring).

    Parameters
    ----------
    filename : path
        The ``.fmu`` (workers open it by path: it must be reachable from them).
    cases, output : sequence of BatchCase, sequence of str
        The runs, in order, and the variables to record in every run.
    n_jobs : int
        Local worker processes at most; 1 runs in this process (see ``auto_workers``).
    chunk_size : int, optional
        Cases per chunk (one task per chunk); default about 4 chunks per worker.
    dask_address, dask_timeout_s : str, float
        ``tcp://host:port`` of a standing Dask scheduler, and how long to wait for it [s].
    progress : callable, optional
        Called as ``progress(done_cases, total_cases)`` after each finished chunk.
    chunk_cache : path, optional
        Folder of finished chunks (``<sha256>.npz``, written atomically): a rerun runs only the others.
    pool : carparam.fmu.pool.FmuPool, optional
        Started workers to run on (overrides ``n_jobs``); default with ``n_jobs`` > 1: the pool of an
        enclosing :func:`carparam.fmu.pool.use_pool` block, if any.
    timeout_s, wall_s_per_simulated_s : float, optional
        Wall-clock limit of one run [s] (``None``: :func:`~carparam.fmu.defaults.default_timeout_s`
        of its span), and the FMU's stated cost [s of wall time per simulated s] for that default.
    timeout_option : str, optional
        Where a user raises the limit (named in a hang's message), e.g. the mapping's key.
    isolate : bool, optional
        Single runs in a guarded worker process (``None``: ``DEFAULTS["isolate"]``); False: in this process.
    auto_workers : bool
        With ``n_jobs`` > 1 and no pool: start workers only where the first case's time says they pay.
    **options
        Passed to :func:`~carparam.fmu.simulate.simulate_fmu` (``stop_time``, ``step_size``, ``interface``, ...).

    Returns
    -------
    list of numpy structured arrays
        One per case, in case order.

    Raises
    ------
    FmuError
        A bad FMU or name, a failed run, a run that hung or crashed in a worker (finished chunks stay cached).
    """
    path = str(Path(filename).resolve())
    md = read_fmu_description(path)
    pool = _enclosing_pool(pool, n_jobs, dask_address)
    output, cases = list(output), list(cases)
    if not cases:
        return []
    _check_batch_names(path, output, cases)
    workers = pool.n_workers if pool is not None else max(1, n_jobs)
    batch = _BatchResults(len(cases), progress)
    chunks = batch.plan(path, cases, output, options, chunk_size=chunk_size, workers=workers, chunk_cache=chunk_cache)
    timeout = _case_timeout(md, options, timeout_s, wall_s_per_simulated_s)
    if dask_address:
        _run_on_dask(dask_address, path, cases, chunks, output, options, batch, dask_timeout_s)
    elif chunks:
        _run_batch_chunks(
            path, cases, chunks, output, options, batch, pool, timeout, timeout_option, auto_workers, isolate
        )
    return batch.results  # type: ignore[return-value]


def _enclosing_pool(pool, n_jobs: int, dask_address: str | None):
    """``pool``, else for a fanned-out local batch the pool of an enclosing ``use_pool`` block (or None)."""
    if pool is None and n_jobs > 1 and not dask_address:
        from carparam.fmu.pool import current_pool

        return current_pool()
    return pool


def _run_on_dask(address: str, path: str, cases, chunks, output, options, batch: _BatchResults, timeout_s: float):
    """Run the chunks on the Dask cluster at ``address``, storing each as it finishes."""
    from carparam.fmu.dask_runner import run_chunks_on_dask

    for rng, res in run_chunks_on_dask(address, _run_chunk, path, cases, chunks, output, options, timeout_s=timeout_s):
        batch.store(rng, res)


def _check_batch_names(path: str, output: list[str], cases: list[BatchCase]) -> None:
    """Check every output, start-value and input name of a batch once, before any worker starts.

    Raises FmuError for inputs that are not a structured array, or a name the FMU does not have.
    """
    names = set(output)
    for c in cases:
        names.update((c.start_values or {}).keys())
        if c.inputs is not None:
            fields = c.inputs.dtype.names
            if fields is None:  # the error simulate_fmu gives, before any worker starts
                raise FmuError(f"{path}: inputs must be a structured array with a 'time' field")
            names.update(x for x in fields if x != "time")
    check_variables(path, sorted(names))


class _BatchResults:
    """A batch's results as its chunks finish: kept in case order, saved to the chunk cache, progress reported.

    ``keys`` maps a chunk's first case index to its file in the chunk cache (chunks not cached: absent).
    """

    def __init__(self, n: int, progress: Callable[[int, int], None] | None):
        self.results: list[np.ndarray | None] = [None] * n
        self.keys: dict[int, Path] = {}
        self.done = 0
        #: the worker processes the batch may use (:meth:`plan`)
        self.workers = 1
        self._n = n
        self._progress = progress

    def store(self, rng: range, res: list[np.ndarray], save: bool = True) -> None:
        """Keep the results ``res`` of the cases ``rng`` (and save them to their cache file unless ``save`` is False)."""
        for i, r in zip(rng, res):
            self.results[i] = r
        self.done += len(rng)
        if save and rng.start in self.keys:
            _save_chunk(self.keys[rng.start], res)
        if self._progress is not None:
            self._progress(self.done, self._n)

    def plan(
        self, path: str, cases: list[BatchCase], output, options, *, chunk_size, workers: int, chunk_cache
    ) -> list[range]:
        """The batch's chunks left to run: ``chunk_size`` cases each (default: about 4 per worker),
        those finished in ``chunk_cache`` loaded (:meth:`load_cached`); ``workers`` is kept as the batch's width."""
        self.workers = workers
        size = chunk_size if chunk_size is not None else max(1, -(-len(cases) // (4 * workers)))
        chunks = _chunks(len(cases), size)
        return chunks if chunk_cache is None else self.load_cached(chunk_cache, path, cases, chunks, output, options)

    def load_cached(
        self, chunk_cache, path: str, cases: list[BatchCase], chunks: list[range], output, options
    ) -> list[range]:
        """Load the chunks finished in the ``chunk_cache`` folder; the chunks left to run.

        A chunk's file is keyed by the FMU's content, the chunk's cases, ``output`` and ``options``.
        """
        cache_dir = Path(chunk_cache)
        cache_dir.mkdir(parents=True, exist_ok=True)
        fmu_sha = _sha256_file(Path(path))
        left = []
        for rng in chunks:
            key = cache_dir / (_chunk_key(fmu_sha, [cases[i] for i in rng], output, options) + ".npz")
            self.keys[rng.start] = key
            cached = _load_chunk(key, len(rng)) if key.exists() else None
            if cached is not None:
                self.store(rng, cached, save=False)
            else:
                left.append(rng)
        return left


def _case_timeout(md, options: dict, timeout_s: float | None, wall_s_per_simulated_s: float | None):
    """The wall-clock limit [s] of one case, as a function of the case.

    ``timeout_s`` when given; else :func:`default_timeout_s` of the case's simulated span (its own
    stop time, else the options', else the FMU's default experiment, else 1 s).
    """
    de = md.defaultExperiment
    start_time = options.get("start_time")
    t_start = float(start_time if start_time is not None else (de.startTime if de and de.startTime else 0.0))

    def timeout(case: BatchCase) -> float:
        if timeout_s is not None:
            return float(timeout_s)
        stop = case.stop_time if case.stop_time is not None else options.get("stop_time")
        if stop is None:
            stop = de.stopTime if de and de.stopTime else t_start + 1.0
        return default_timeout_s(float(stop) - t_start, wall_s_per_simulated_s)

    return timeout


def _run_batch_chunks(
    path, cases, chunks, output, options, batch: _BatchResults, pool, timeout, timeout_option, auto_workers, isolate
) -> None:
    """Run the chunks on a started ``pool`` when given, else on this machine (:func:`_run_local`)."""
    hint = timeout_option or "the timeout_s argument of run_batch"
    workers = batch.workers
    fan_out_test = workers > 1 and len(chunks) > 1 and auto_workers
    isolate = bool(DEFAULTS["isolate"]) if isolate is None else isolate
    if pool is not None:
        pool.run_chunks(
            path,
            cases,
            chunks,
            output,
            options,
            store=batch.store,
            timeout_s=timeout,
            timeout_option=hint,
            n_workers=min(pool.n_workers, len(chunks)),
        )
        return
    _run_local(
        path,
        cases,
        chunks,
        output,
        options,
        results=batch.results,
        keys=batch.keys,
        store=batch.store,
        timeout=timeout,
        hint=hint,
        workers=workers,
        fan_out_test=fan_out_test,
        isolate=isolate,
    )


def _fan_out_width(per_case_s: float, rest_cases: int, workers: int) -> int:
    """How many workers pay for themselves on ``rest_cases`` runs of ``per_case_s`` [s] each (1 = none)."""
    from carparam.fmu.pool import worker_start_estimate_s

    serial = per_case_s * rest_cases
    start_s = worker_start_estimate_s()
    w = workers
    while w > 1 and not (serial / w + start_s < serial and serial > DEFAULTS["fanout_min_serial_s"]):
        w -= 1
    return w


def _run_local(
    path, cases, chunks, output, options, *, results, keys, store, timeout, hint, workers, fan_out_test, isolate
):
    """Run the chunks on this machine: one guarded worker (``isolate``) or this process, or fanned out.

    With ``fan_out_test``, the first case runs alone and its time decides whether starting
    ``workers`` processes pays (:func:`_fan_out_width`); the first chunk is then stored whole once complete.
    """
    import contextlib
    import time as _time

    from carparam.fmu.pool import FmuPool, single_worker

    with contextlib.ExitStack() as stack:
        if isolate:
            one = stack.enter_context(single_worker())

            def run_here(rngs, store_fn):
                one.run_chunks(
                    path, cases, rngs, output, options, store=store_fn, timeout_s=timeout, timeout_option=hint
                )
        else:

            def run_here(rngs, store_fn):
                for rng in rngs:
                    store_fn(rng, _run_chunk(path, [cases[i] for i in rng], output, options, first_index=rng.start))

        first, first_key = chunks[0], None
        try:
            if fan_out_test:
                t0 = _time.perf_counter()
                run_here([range(first.start, first.start + 1)], lambda rng, res: store(rng, res, save=False))
                workers = _fan_out_width(_time.perf_counter() - t0, sum(len(r) for r in chunks) - 1, workers)
                first_key = keys.pop(first.start, None)  # the first chunk is split: stored whole once complete
                rest = range(first.start + 1, first.stop)
                chunks = ([rest] if len(rest) else []) + list(chunks[1:])
            if not chunks:
                return
            if workers == 1:
                run_here(chunks, store)
            else:
                with FmuPool(min(workers, len(chunks))) as tmp_pool:
                    tmp_pool.run_chunks(
                        path, cases, chunks, output, options, store=store, timeout_s=timeout, timeout_option=hint
                    )
        finally:
            if first_key is not None and all(results[i] is not None for i in first):
                _save_chunk(first_key, cast("list[np.ndarray]", [results[i] for i in first]))
