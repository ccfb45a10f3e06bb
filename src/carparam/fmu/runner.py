"""Run FMI 2.0 co-simulation FMUs: one ``simulate_fmu``-shaped entry point and a batch runner.

Design (measured in ``../shared/notes/STACK_FINDINGS.md``): extract each FMU once per process and
read its model description once, keep one instance alive and ``reset()`` it between runs, step in a
lean loop recording only the requested outputs, feed inputs as time series, and fan chunks of runs
out over processes (joblib) or a Dask cluster. FMU instances cannot be pickled: workers receive the
FMU path and open it themselves.
"""

from __future__ import annotations

import difflib
import hashlib
import os
import shutil
import tempfile
import threading
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from carparam.car import sha256_file as _sha256_file
from carparam.errors import FmuError

__all__ = ["BatchCase", "simulate_fmu", "run_batch", "check_variables", "model_variables",
           "read_fmu_description"]

_CACHE: dict[tuple[str, str, int], "_OpenFmu"] = {}
_LOCK = threading.Lock()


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
    """

    start_values: dict | None = None
    inputs: np.ndarray | None = None
    stop_time: float | None = None


def read_fmu_description(path: str | os.PathLike):
    """Read an FMU's model description, raising :class:`FmuError` if it is not an FMU."""
    import fmpy

    path = Path(path)
    if not path.exists():
        raise FmuError(f"{path}: FMU not found")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path}: not an FMU (not a zip archive); expected an FMI 2.0 co-simulation .fmu")
    with zipfile.ZipFile(path) as z:
        if "modelDescription.xml" not in z.namelist():
            raise FmuError(f"{path}: not an FMU (no modelDescription.xml inside)")
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain exceptions on malformed XML
        raise FmuError(f"{path}: unreadable modelDescription.xml: {exc}") from None
    if md.fmiVersion != "2.0":
        raise FmuError(f"{path}: FMI version {md.fmiVersion}; expected 2.0")
    if md.coSimulation is None:
        raise FmuError(f"{path}: no CoSimulation interface; expected an FMI 2.0 co-simulation FMU")
    return md


def model_variables(path: str | os.PathLike) -> dict:
    """Map variable name -> fmpy ScalarVariable for an FMU."""
    return {v.name: v for v in read_fmu_description(path).modelVariables}


def check_variables(path: str | os.PathLike, names: Iterable[str], *, what: str = "mapped variable",
                    mapping_file: str | None = None) -> None:
    """Check that every name exists in the FMU, else raise one :class:`FmuError` listing them all.

    Each missing name is given with the closest existing names, so a typo or a renamed Dymola
    variable is found at a glance.
    """
    variables = model_variables(path)
    missing = [n for n in names if n not in variables]
    if not missing:
        return
    lines = []
    for n in missing:
        close = difflib.get_close_matches(n, variables.keys(), n=3, cutoff=0.5)
        hint = f" (closest: {', '.join(close)})" if close else ""
        lines.append(f"'{n}'{hint}")
    src = f" (mapping {mapping_file})" if mapping_file else ""
    raise FmuError(f"{path}: {len(missing)} {what}(s){src} not in the FMU: " + "; ".join(lines))


class _OpenFmu:
    """An extracted FMU with one live instance, reused across runs in this process."""

    def __init__(self, path: Path):
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from ctypes import CDLL
        import ctypes.util

        self.path = path
        self.md = read_fmu_description(path)
        self.dir = tempfile.mkdtemp(prefix="carparam-fmu-")
        extract(str(path), self.dir)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[str] = []

        def _log(component, instance, status, category, message):
            text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
            if status >= 2:  # discard, error, fatal
                self.messages.append(text)

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_log)
        libc = CDLL(ctypes.util.find_library("c"))
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
        try:
            from fmpy.logging import addLoggerProxy
            from ctypes import byref
            addLoggerProxy(byref(callbacks))
        except Exception:  # pragma: no cover - proxy only formats varargs
            pass
        self._keep = (callbacks, _log, libc)
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName="carparam")
        try:
            self.slave.instantiate(callbacks=callbacks)
        except Exception as exc:
            raise FmuError(f"{path}: cannot instantiate: {exc}; {' '.join(self.messages)}") from None
        self.fresh = True

    def close(self):
        try:
            self.slave.terminate()
        except Exception:
            pass
        try:
            self.slave.freeInstance()
        except Exception:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)


def _open(path: Path) -> _OpenFmu:
    if not path.is_file():
        raise FmuError(f"{path}: FMU not found")
    # one instance per (file, content, thread): Dask workers run tasks in threads
    key = (str(path.resolve()), _sha256_file(path), threading.get_ident())
    with _LOCK:
        fmu = _CACHE.get(key)
        if fmu is None:
            for old_key in [k for k in _CACHE if k[0] == key[0] and k[2] == key[2]]:
                _CACHE.pop(old_key).close()
            fmu = _OpenFmu(path)
            _CACHE[key] = fmu
        return fmu


def _vr(fmu: _OpenFmu, names: Sequence[str], what: str) -> list[int]:
    missing = [n for n in names if n not in fmu.vars]
    if missing:
        check_variables(fmu.path, names, what=what)
    return [fmu.vars[n].valueReference for n in names]


def simulate_fmu(filename: str | os.PathLike, *, start_values: dict | None = None,
                 inputs: np.ndarray | None = None, output: Sequence[str] | None = None,
                 start_time: float | None = None, stop_time: float | None = None,
                 step_size: float | None = None, output_interval: float | None = None,
                 check_finite: bool = True) -> np.ndarray:
    """Simulate an FMI 2.0 co-simulation FMU.

    Shaped like ``fmpy.simulate_fmu``, but reuses one extracted FMU and one instance per process.

    Parameters
    ----------
    filename : path
        The ``.fmu``.
    start_values : dict, optional
        Start values by variable name (parameters, inputs). Values in SI / the FMU's units.
    inputs : numpy structured array, optional
        Field ``time`` [s] and one field per input variable; linearly interpolated at each
        communication point (held constant outside the given times).
    output : sequence of str, optional
        Variables to record; ``None`` = every output of the FMU.
    start_time, stop_time, step_size : float, optional
        ``None`` = the FMU's default experiment (step size: its ``stepSize``, else 1/500 of the span).
    output_interval : float, optional
        Record every this many seconds (a multiple of the step size); ``None`` = every step.
    check_finite : bool
        Raise :class:`FmuError` when a recorded output is NaN or infinite.

    Returns
    -------
    numpy structured array
        Field ``time`` [s] then one field per recorded variable.

    Raises
    ------
    FmuError
        Not an FMU, a missing variable (with the closest names), or a failed / non-finite run.
    """
    path = Path(filename)
    fmu = _open(path)
    md = fmu.md
    de = md.defaultExperiment
    t0 = float(start_time if start_time is not None else (de.startTime if de and de.startTime else 0.0))
    t1 = float(stop_time if stop_time is not None else (de.stopTime if de and de.stopTime else t0 + 1.0))
    if step_size is None:
        step_size = float(de.stepSize) if de and de.stepSize else (t1 - t0) / 500.0
    if not (t1 > t0 and step_size > 0):
        raise FmuError(f"{path}: bad experiment: start {t0} s, stop {t1} s, step {step_size} s")
    if output is None:
        output = [v.name for v in md.modelVariables if v.causality == "output"]
    output = list(output)
    out_vrs = _vr(fmu, output, "output variable")
    start_values = dict(start_values or {})
    sv_names = list(start_values)
    sv_vrs = _vr(fmu, sv_names, "start-value variable")
    in_names: list[str] = []
    if inputs is not None:
        if inputs.dtype.names is None or "time" not in inputs.dtype.names:
            raise FmuError(f"{path}: inputs must be a structured array with a 'time' field")
        in_names = [n for n in inputs.dtype.names if n != "time"]
    in_vrs = _vr(fmu, in_names, "input variable")
    for n in in_names:
        if fmu.vars[n].causality != "input":
            raise FmuError(f"{path}: '{n}' is given as an input but its causality is {fmu.vars[n].causality}")

    n_steps = max(1, int(np.ceil((t1 - t0) / step_size - 1e-9)))
    times = np.minimum(t0 + step_size * np.arange(n_steps + 1), t1)
    times[-1] = t1  # the last step is shortened so the run ends exactly at stop_time
    every = 1 if output_interval is None else max(1, int(round(output_interval / step_size)))
    if inputs is not None and in_names:
        tin = np.asarray(inputs["time"], dtype=float)
        in_values = np.column_stack([np.interp(times, tin, np.asarray(inputs[n], dtype=float)) for n in in_names])
    else:
        in_values = None

    slave = fmu.slave
    fmu.messages.clear()
    rec_idx = list(range(0, n_steps + 1, every))
    if rec_idx[-1] != n_steps:
        rec_idx.append(n_steps)
    data = np.empty((len(rec_idx), len(output)))
    k = 0
    t = t0
    try:
        if not fmu.fresh:
            slave.reset()
        fmu.fresh = False
        slave.setupExperiment(startTime=t0, stopTime=t1)
        if sv_vrs:
            slave.setReal(sv_vrs, [float(start_values[n]) for n in sv_names])
        if in_values is not None:
            slave.setReal(in_vrs, in_values[0].tolist())
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        get, step, set_real = slave.getReal, slave.doStep, slave.setReal
        if rec_idx[0] == 0:
            data[0] = get(out_vrs)
            k = 1
        next_rec = rec_idx[k] if k < len(rec_idx) else -1
        for i in range(1, n_steps + 1):
            t = times[i - 1]
            if in_values is not None:
                set_real(in_vrs, in_values[i - 1].tolist())
            step(currentCommunicationPoint=t, communicationStepSize=times[i] - t)
            if i == next_rec:
                data[k] = get(out_vrs)
                k += 1
                next_rec = rec_idx[k] if k < len(rec_idx) else -1
    except FmuError:
        raise
    except Exception as exc:
        detail = "; ".join(fmu.messages) or str(exc)
        fmu.fresh = True
        try:
            slave.reset()
        except Exception:
            with _LOCK:
                _CACHE.pop((str(path.resolve()), _sha256_file(path), threading.get_ident()), None)
        raise FmuError(f"{path}: simulation failed at t = {t:g} s: {detail}") from None
    result = np.empty(len(rec_idx), dtype=[("time", float)] + [(n, float) for n in output])
    result["time"] = times[rec_idx]
    for j, n in enumerate(output):
        result[n] = data[:, j]
    if check_finite:
        bad = [n for n in output if not np.all(np.isfinite(result[n]))]
        if bad:
            first = int(np.argmax(~np.isfinite(result[bad[0]])))
            raise FmuError(f"{path}: output '{bad[0]}' is {result[bad[0]][first]} at t = {result['time'][first]:g} s"
                           + (f" (also non-finite: {', '.join(bad[1:])})" if len(bad) > 1 else ""))
    return result


def _run_chunk(path: str, cases: list[BatchCase], output: list[str], options: dict) -> list[np.ndarray]:
    return [simulate_fmu(path, start_values=c.start_values, inputs=c.inputs, output=output,
                         stop_time=c.stop_time if c.stop_time is not None else options.get("stop_time"),
                         **{k: v for k, v in options.items() if k != "stop_time"})
            for c in cases]


def _chunks(n: int, chunk_size: int) -> list[range]:
    return [range(i, min(n, i + chunk_size)) for i in range(0, n, chunk_size)]


def _chunk_key(fmu_sha: str, cases: list[BatchCase], output: list[str], options: dict) -> str:
    h = hashlib.sha256()
    h.update(fmu_sha.encode())
    h.update(repr((output, sorted(options.items()))).encode())
    for c in cases:
        h.update(repr(sorted((c.start_values or {}).items())).encode())
        h.update(repr(c.stop_time).encode())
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
    from carparam.atomic import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **{f"r{i}": r for i, r in enumerate(results)})


def run_batch(filename: str | os.PathLike, cases: Sequence[BatchCase], *, output: Sequence[str],
              n_jobs: int = 1, chunk_size: int | None = None, dask_address: str | None = None,
              progress: Callable[[int, int], None] | None = None, dask_timeout_s: float = 10.0,
              chunk_cache: str | os.PathLike | None = None, **options) -> list[np.ndarray]:
    """Run many cases of one FMU, fanned out in chunks over processes or a Dask cluster.

    Parameters
    ----------
    filename : path
        The ``.fmu`` (workers open it by path: it must be reachable from them).
    cases : sequence of BatchCase
        The runs, in order.
    output : sequence of str
        Variables to record in every run.
    n_jobs : int
        Local worker processes (joblib/loky); 1 runs in this process.
    chunk_size : int, optional
        Cases per chunk (one task per chunk); default splits the batch into about 4 chunks per worker.
    dask_address : str, optional
        ``tcp://host:port`` of a standing Dask scheduler; chunks run on its workers.
    progress : callable, optional
        Called as ``progress(done_cases, total_cases)`` after each finished chunk.
    dask_timeout_s : float
        How long to wait for the Dask scheduler to answer [s].
    chunk_cache : path, optional
        Folder where every finished chunk is stored (``<sha256>.npz``, written atomically), keyed by
        the FMU's content, the chunk's cases and the options. A rerun after a crash (or of an
        unchanged sweep) loads the finished chunks and runs only the others.
    **options
        Passed to :func:`simulate_fmu` (``start_time``, ``stop_time``, ``step_size``, ``output_interval``).

    Returns
    -------
    list of numpy structured arrays
        One per case, in case order.
    """
    path = str(Path(filename).resolve())
    read_fmu_description(path)
    output = list(output)
    cases = list(cases)
    n = len(cases)
    if n == 0:
        return []
    # check the names once, here, for a clear error before any worker starts
    names = set(output)
    for c in cases:
        names.update((c.start_values or {}).keys())
        if c.inputs is not None:
            names.update(x for x in c.inputs.dtype.names if x != "time")
    check_variables(path, sorted(names))
    workers = max(1, n_jobs)
    if chunk_size is None:
        chunk_size = max(1, -(-n // (4 * workers)))
    all_chunks = _chunks(n, chunk_size)
    results: list[np.ndarray | None] = [None] * n
    done = 0
    keys: dict[int, Path] = {}

    def _store(rng, res, save=True):
        nonlocal done
        for i, r in zip(rng, res):
            results[i] = r
        done += len(rng)
        if save and rng.start in keys:
            _save_chunk(keys[rng.start], res)
        if progress is not None:
            progress(done, n)

    chunks = all_chunks
    if chunk_cache is not None:
        cache_dir = Path(chunk_cache)
        cache_dir.mkdir(parents=True, exist_ok=True)
        fmu_sha = _sha256_file(Path(path))
        chunks = []
        for rng in all_chunks:
            key = cache_dir / (_chunk_key(fmu_sha, [cases[i] for i in rng], output, options) + ".npz")
            keys[rng.start] = key
            cached = _load_chunk(key, len(rng)) if key.exists() else None
            if cached is not None:
                _store(rng, cached, save=False)
            else:
                chunks.append(rng)

    if dask_address:
        from carparam.fmu.dask_runner import run_chunks_on_dask
        for rng, res in run_chunks_on_dask(dask_address, _run_chunk, path, cases, chunks, output, options,
                                           timeout_s=dask_timeout_s):
            _store(rng, res)
    elif not chunks:
        pass
    elif workers == 1 or len(chunks) == 1:
        for rng in chunks:
            _store(rng, _run_chunk(path, [cases[i] for i in rng], output, options))
    else:
        from joblib import Parallel, delayed
        par = Parallel(n_jobs=workers, backend="loky", return_as="generator")
        gen = par(delayed(_run_chunk)(path, [cases[i] for i in rng], output, options) for rng in chunks)
        for rng, res in zip(chunks, gen):
            _store(rng, res)
    return results  # type: ignore[return-value]
