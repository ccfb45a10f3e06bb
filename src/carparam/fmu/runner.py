"""Run FMUs of every kind (FMI 2.0 / 3.0, co-simulation / model exchange): one entry point and a batch runner.

Design (measured in ``../shared/notes/STACK_FINDINGS.md``): extract each FMU once per process and
read its model description once, keep one instance alive and reset it between runs, step in a lean
loop that calls the FMU's C functions directly with preallocated buffers, recording only the
requested outputs, feed inputs as time series, and fan chunks of runs out over worker processes
(:class:`carparam.fmu.pool.FmuPool`, killed and reported on a hang or a crash) or a Dask cluster.
Model exchange is integrated with FMPy's CVode (BDF, dense direct linear solver), state and time
events handled as FMPy's own loop handles them. FMU instances cannot be pickled: workers receive the
FMU path and open it themselves.
"""

from __future__ import annotations

import atexit
import difflib
import hashlib
import os
import shutil
import tempfile
import threading
import zipfile
from collections.abc import Callable, Iterable, Sequence
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_uint
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from carparam.errors import FmuError
from carparam.io.car import sha256_file as _sha256_file

__all__ = [
    "BatchCase",
    "simulate_fmu",
    "run_batch",
    "check_variables",
    "model_variables",
    "read_fmu_description",
    "fmu_kind",
    "default_timeout_s",
]

_CACHE: dict[tuple, _OpenFmu] = {}
_LOCK = threading.Lock()

#: Binary folder of this platform, per FMI major version.
_PLATFORM_DIRS = {"2": "linux64", "3": "x86_64-linux"}
#: Defaults of the runner (one place): model-exchange relative tolerance (FMPy's), per-run timeout.
#: The timeout of a run is ``timeout_start_s + timeout_factor x wall_s_per_simulated_s x span``: a
#: start allowance (worker start, extraction, instantiation, initialisation on a loaded machine)
#: plus a margin over the FMU's stated cost per simulated second (an experiment mapping may state
#: its own, ``[experiment] wall_s_per_simulated_s``; without it, real time).
DEFAULTS: dict[str, Any] = {
    "relative_tolerance": 1e-5,
    "timeout_start_s": 10.0,
    "timeout_factor": 10.0,
    "wall_s_per_simulated_s": 1.0,
    # auto_workers fans out only above this estimated serial time [s]: below it, fan-out of the
    # reference car's light runs lost on the shared 2-core machine (bench/bench_fmu_kinds.py)
    "fanout_min_serial_s": 1.0,
    # run_batch's isolate=None: single runs in a guarded worker process (False: in this process, unguarded)
    "isolate": True,
}

#: Progress of the run in progress in this process, when it runs in a pool worker: a shared
#: ``[simulated time [s], case index, wall-clock start of the case [s]]`` the parent reads.
_PROGRESS: np.ndarray | None = None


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


def default_timeout_s(simulated_span_s: float, wall_s_per_simulated_s: float | None = None) -> float:
    """Default wall-clock limit of one run [s], from the run's simulated span and the FMU's cost.

    ``DEFAULTS["timeout_start_s"] + DEFAULTS["timeout_factor"] * wall_s_per_simulated_s *
    simulated_span_s``; ``wall_s_per_simulated_s`` [s/s] ``None`` = ``DEFAULTS["wall_s_per_simulated_s"]``
    (real time). A 3 s static settle: 10 + 10 x 1 x 3 = 40 s.
    """
    cost = DEFAULTS["wall_s_per_simulated_s"] if wall_s_per_simulated_s is None else float(wall_s_per_simulated_s)
    return DEFAULTS["timeout_start_s"] + DEFAULTS["timeout_factor"] * cost * float(simulated_span_s)


def _check_archive(path: Path, z: zipfile.ZipFile) -> None:
    for name in z.namelist():
        parts = name.replace("\\", "/").split("/")
        if name.startswith(("/", "\\")) or ".." in parts or (len(name) > 1 and name[1] == ":"):
            raise FmuError(
                f"{path}: archive entry {name!r} escapes the extraction folder; refused (expected paths inside the FMU)"
            )


def read_fmu_description(path: str | os.PathLike):
    """Read an FMU's model description (FMI 2.0 or 3.0), raising :class:`FmuError` if it is not a usable FMU.

    Refused with a message naming what was found: not a zip, no ``modelDescription.xml``, malformed
    XML, an archive entry that escapes the extraction folder (``../``), FMI 1.0, or no interface.
    """
    import fmpy

    path = Path(path)
    if not path.exists():
        raise FmuError(f"{path}: FMU not found")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path}: not an FMU (not a zip archive); expected an FMI 2.0 or 3.0 .fmu")
    with zipfile.ZipFile(path) as z:
        if "modelDescription.xml" not in z.namelist():
            raise FmuError(f"{path}: not an FMU (no modelDescription.xml inside)")
        _check_archive(path, z)
        version = _declared_version(z.read("modelDescription.xml"))
    if version is not None and not (version == "2.0" or version.startswith("3.")):
        raise FmuError(f"{path}: FMI version {version}; expected 2.0 or 3.0 (FMI 1.0 is not supported)")
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain exceptions on malformed XML
        raise FmuError(f"{path}: unreadable modelDescription.xml: {exc}") from None
    version = str(md.fmiVersion)
    if not (version == "2.0" or version.startswith("3.")):
        raise FmuError(f"{path}: FMI version {version}; expected 2.0 or 3.0 (FMI 1.0 is not supported)")
    if md.coSimulation is None and md.modelExchange is None:
        raise FmuError(f"{path}: neither a CoSimulation nor a ModelExchange interface in modelDescription.xml")
    return md


def _declared_version(xml: bytes) -> str | None:
    """The ``fmiVersion`` of the root element, read before the full parse (None if unreadable)."""
    import re

    m = re.search(rb"<fmiModelDescription[^>]*?\sfmiVersion\s*=\s*[\"']([^\"']*)[\"']", xml[:4096])
    return m.group(1).decode("ascii", "replace") if m else None


def fmu_kind(path: str | os.PathLike, interface: str = "auto") -> str:
    """The kind a run of this FMU uses: ``cs2``, ``me2``, ``cs3`` or ``me3``.

    Parameters
    ----------
    path : path
        The ``.fmu``.
    interface : {"auto", "cs", "me"}
        ``auto``: co-simulation where the FMU has it, else model exchange.
    """
    md = read_fmu_description(path)
    return _pick_interface(Path(path), md, interface) + ("2" if md.fmiVersion == "2.0" else "3")


def _pick_interface(path: Path, md, interface: str) -> str:
    if interface not in ("auto", "cs", "me"):
        raise FmuError(f"{path}: interface = {interface!r}; expected 'auto', 'cs' or 'me'")
    has = {"cs": md.coSimulation is not None, "me": md.modelExchange is not None}
    if interface == "auto":
        return "cs" if has["cs"] else "me"
    if not has[interface]:
        name = {"cs": "CoSimulation", "me": "ModelExchange"}[interface]
        other = [k for k, v in has.items() if v]
        raise FmuError(
            f"{path}: interface = {interface!r} asked but the FMU has no {name} interface (it has: {', '.join(other)})"
        )
    return interface


def model_variables(path: str | os.PathLike) -> dict:
    """Map variable name -> fmpy ScalarVariable for an FMU."""
    return {v.name: v for v in read_fmu_description(path).modelVariables}


def check_variables(
    path: str | os.PathLike, names: Iterable[str], *, what: str = "mapped variable", mapping_file: str | None = None
) -> None:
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


#: folders extracted by this process; whatever is left of them is removed at exit (an FMU kept open
#: for reuse is never closed explicitly). A process killed outright skips this: the flow command's
#: supervisor (flows/terminal.py) removes the run's whole temporary folder then.
EXTRACT_PREFIX = "carparam-fmu-"  # + the extracting process's pid: a killed worker's folders are found by it
_EXTRACTED: dict[str, int] = {}  # folder -> pid of the process that extracted it (a forked child keeps its hands off)


@atexit.register
def _remove_extracted() -> None:
    for folder, pid in list(_EXTRACTED.items()):
        if pid == os.getpid():
            shutil.rmtree(folder, ignore_errors=True)
            _EXTRACTED.pop(folder, None)


def _extract(path: Path, md, interface: str) -> str:
    """Extract the FMU into a fresh folder, after checking every entry and this platform's binary."""
    version = "2" if md.fmiVersion == "2.0" else "3"
    ident = (md.coSimulation if interface == "cs" else md.modelExchange).modelIdentifier
    platform_dir = _PLATFORM_DIRS[version]
    with zipfile.ZipFile(path) as z:
        _check_archive(path, z)
        names = z.namelist()
        binary = f"binaries/{platform_dir}/{ident}.so"
        if binary not in names:
            have = sorted(
                {n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1]}
            )
            src = (
                " (it carries C sources: build a binary with `fmpy compile`)"
                if any(n.startswith("sources/") and n.endswith(".c") for n in names)
                else ""
            )
            raise FmuError(
                f"{path}: no binary for this platform ({binary}); the FMU has binaries for: "
                f"{', '.join(have) if have else 'none'}{src}"
            )
        folder = tempfile.mkdtemp(prefix=f"{EXTRACT_PREFIX}{os.getpid()}-")
        _EXTRACTED[folder] = os.getpid()
        root = os.path.realpath(folder)
        for info in z.infolist():
            target = os.path.realpath(os.path.join(root, info.filename))
            if not target.startswith(root + os.sep) and target != root:  # pragma: no cover - checked above
                shutil.rmtree(folder, ignore_errors=True)
                raise FmuError(f"{path}: archive entry {info.filename!r} escapes the extraction folder; refused")
        z.extractall(folder)
    return folder


def _logger_proxy(folder: str):
    """fmpy's native logger proxy (it formats an FMU's printf-style message), loaded for one instance.

    The proxy library keeps the Python logger it forwards to in a global: shared by every instance of
    the process, an FMU's error messages would reach the last instance created (an FMU reused after
    another was opened reported a bare status). Each instance loads its own copy from its extraction
    folder. None where fmpy ships no proxy for this platform (messages then arrive unformatted).
    """
    import ctypes

    import fmpy

    src = Path(fmpy.__file__).parent / "logging" / fmpy.platform / ("logging" + fmpy.sharedLibraryExtension)
    if not src.is_file():  # pragma: no cover - fmpy ships it for linux64
        return None
    dst = Path(folder) / ("carparam-logger-proxy" + fmpy.sharedLibraryExtension)
    shutil.copyfile(src, dst)
    lib = ctypes.CDLL(str(dst))
    lib.addLoggerProxy.argtypes = [ctypes.c_void_p]
    lib.addLoggerProxy.restype = None
    return lib


class _OpenFmu:
    """An extracted FMU with one live instance of one interface, reused across runs in this process."""

    def __init__(self, path: Path, interface: str = "auto"):
        self.path = path
        self.md = read_fmu_description(path)
        self.version = 2 if self.md.fmiVersion == "2.0" else 3
        self.interface = _pick_interface(path, self.md, interface)
        self.kind = f"{self.interface}{self.version}"
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[str] = []
        self.dir = _extract(path, self.md, self.interface)
        try:
            self._instantiate()
        except BaseException:
            shutil.rmtree(self.dir, ignore_errors=True)
            raise
        self.fresh = True
        if self.interface == "me":
            # the state variables, in the order of the derivatives (FMI 2.0 ModelStructure / FMI 3.0)
            derivs = [u.variable for u in self.md.derivatives] or [
                v for v in self.md.modelVariables if getattr(v, "derivative", None) is not None
            ]
            self.states = [d.derivative for d in derivs if getattr(d, "derivative", None) is not None]
            self.nx = int(self.md.numberOfContinuousStates)
            self.nz = int(self.md.numberOfEventIndicators or 0)

    def _instantiate(self):
        md, path = self.md, self.path
        unit = md.coSimulation if self.interface == "cs" else md.modelExchange

        def _text(message):
            return message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)

        if self.version == 2:
            import ctypes.util
            from ctypes import CDLL

            from fmpy.fmi2 import (
                FMU2Model,
                FMU2Slave,
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )

            def _log(component, instance, status, category, message):
                if status >= 2:  # discard, error, fatal
                    self.messages.append(_text(message))

            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(_log)
            libc = CDLL(ctypes.util.find_library("c"))
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
            proxy = _logger_proxy(self.dir)
            if proxy is not None:
                proxy.addLoggerProxy(byref(callbacks))
            self._keep = (callbacks, _log, libc, proxy)
            cls = FMU2Slave if self.interface == "cs" else FMU2Model
            self.fmu = cls(
                guid=md.guid, unzipDirectory=self.dir, modelIdentifier=unit.modelIdentifier, instanceName="carparam"
            )
            try:
                self.fmu.instantiate(callbacks=callbacks)
            except Exception as exc:
                raise FmuError(f"{path}: cannot instantiate: {exc}; {' '.join(self.messages)}") from None
            f = self.fmu._functions
            self.c_get, self.c_set = f["fmi2GetReal"], f["fmi2SetReal"]
            if self.interface == "cs":
                self.c_step = f["fmi2DoStep"]
        else:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            def _log3(env, status, category, message):
                if status >= 2:
                    self.messages.append(_text(message))

            self._keep = (_log3,)
            cls = FMU3Slave if self.interface == "cs" else FMU3Model
            self.fmu = cls(
                guid=md.guid, unzipDirectory=self.dir, modelIdentifier=unit.modelIdentifier, instanceName="carparam"
            )
            try:
                self.fmu.instantiate(logMessage=_log3)
            except Exception as exc:
                raise FmuError(f"{path}: cannot instantiate: {exc}; {' '.join(self.messages)}") from None
            f = self.fmu._functions
            self.c_get, self.c_set = f["fmi3GetFloat64"], f["fmi3SetFloat64"]
            if self.interface == "cs":
                self.c_step = f["fmi3DoStep"]

    # --- fast access to Float64 / Real variables through preallocated buffers ---------------------
    def getter(self, vrs: list[int]):
        """A function returning the values of ``vrs`` as a numpy view (valid until its next call)."""
        n = len(vrs)
        vr_arr = (c_uint * max(n, 1))(*vrs)
        buf = (c_double * max(n, 1))()
        view = np.ctypeslib.as_array(buf)[:n]
        comp, fn, version = self.fmu.component, self.c_get, self.version

        def get():
            status = fn(comp, vr_arr, n, buf) if version == 2 else fn(comp, vr_arr, n, buf, n)
            if status > 1:
                raise FmuError(f"get{'Real' if version == 2 else 'Float64'} returned status {status}")
            return view

        return get

    def row_getter(self, vrs: list[int], n_rows: int):
        """``(data, get_row)``: ``get_row(k)`` writes the values of ``vrs`` straight into row k of ``data``."""
        n = len(vrs)
        vr_arr = (c_uint * max(n, 1))(*vrs)
        buf = (c_double * max(n * n_rows, 1))()
        data = np.ctypeslib.as_array(buf)[: n * n_rows].reshape(n_rows, n)
        comp, fn, version, row_bytes = self.fmu.component, self.c_get, self.version, 8 * n
        first = c_double.from_buffer(buf)  # byref(first, offset): a double* into the buffer

        if version == 2:

            def get_row(k):
                if fn(comp, vr_arr, n, byref(first, k * row_bytes)) > 1:
                    raise FmuError("getReal failed")
        else:

            def get_row(k):
                if fn(comp, vr_arr, n, byref(first, k * row_bytes), n) > 1:
                    raise FmuError("getFloat64 failed")

        return data, get_row

    def setter(self, vrs: list[int]):
        n = len(vrs)
        vr_arr = (c_uint * max(n, 1))(*vrs)
        buf = (c_double * max(n, 1))()
        view = np.ctypeslib.as_array(buf)[:n]
        comp, fn, version = self.fmu.component, self.c_set, self.version

        def set_(values):
            view[:] = values
            status = fn(comp, vr_arr, n, buf) if version == 2 else fn(comp, vr_arr, n, buf, n)
            if status > 1:
                raise FmuError(f"set{'Real' if version == 2 else 'Float64'} returned status {status}")

        return set_

    def set_start_values(self, start_values: dict) -> None:
        """Set start values of any type (Real/Float64 fast; Integer, Boolean, String, other FMI 3.0 types)."""
        reals: dict[str, Any] = {}
        others: dict[str, Any] = {}
        for name, value in start_values.items():
            t = self.vars[name].type
            (reals if t in ("Real", "Float64") else others)[name] = value
        if reals:
            vrs = [self.vars[n].valueReference for n in reals]
            try:
                values = [float(v) for v in reals.values()]
            except (TypeError, ValueError):
                bad = next(n for n, v in reals.items() if not isinstance(v, (int, float, np.floating, np.integer)))
                raise FmuError(f"{self.path}: start value of '{bad}' = {reals[bad]!r}; expected a number") from None
            self.setter(vrs)(values)
        if others:
            from fmpy.simulation import apply_start_values

            others = {n: coerce_start_value(self.path, n, self.vars[n].type, v) for n, v in others.items()}
            try:
                left = apply_start_values(self.fmu, self.md, dict(others))
            except Exception as exc:  # fmpy raises plain exceptions on a refused value
                raise FmuError(f"{self.path}: start values {sorted(others)}: {exc}") from None
            if left:
                raise FmuError(f"{self.path}: start values could not be set: {', '.join(left)}")

    def close(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass
        try:
            self.fmu.freeInstance()
        except Exception:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)


_INTEGER_TYPES = {"Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"}


def coerce_start_value(path, name: str, type_name: str, value):
    """A start value as the variable's type wants it; a number that does not fit is refused, never rounded.

    Mapping files give numbers (floats): an Integer / Enumeration / IntN variable takes a whole
    number (``6.0`` -> ``6``; ``6.5`` is an error), a Boolean takes 0 / 1 or true / false, a String
    takes a string. Other values pass through unchanged.
    """
    if type_name in _INTEGER_TYPES and not isinstance(value, (bool, np.bool_)):
        if isinstance(value, (int, np.integer)):
            return int(value)
        if isinstance(value, (float, np.floating)) and np.isfinite(value) and float(value).is_integer():
            return int(value)
        raise FmuError(f"{path}: start value of '{name}' = {value!r}; expected a whole number ({type_name} variable)")
    if type_name == "Boolean":
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        if isinstance(value, (int, float, np.integer, np.floating)) and value in (0, 1):
            return bool(value)
        raise FmuError(f"{path}: start value of '{name}' = {value!r}; expected 0, 1, true or false (Boolean variable)")
    if type_name == "String" and not isinstance(value, str):
        raise FmuError(f"{path}: start value of '{name}' = {value!r}; expected a string (String variable)")
    return value


def _stat_key(path: Path) -> tuple:
    st = path.stat()
    return (st.st_mtime_ns, st.st_size, st.st_ino)


def _open(path: Path, interface: str = "auto") -> _OpenFmu:
    if not path.is_file():
        raise FmuError(f"{path}: FMU not found")
    # one instance per (file, content, thread, interface): Dask workers run tasks in threads. The
    # content is known by the file's stat (mtime, size, inode): no re-hashing on every call.
    resolved = str(path.resolve())
    key = (resolved, _stat_key(path), threading.get_ident(), interface)
    with _LOCK:
        fmu = _CACHE.get(key)
        if fmu is None:
            for old_key in [k for k in _CACHE if k[0] == key[0] and k[2] == key[2] and k[3] == key[3]]:
                _CACHE.pop(old_key).close()
            fmu = _OpenFmu(path, interface)
            _CACHE[key] = fmu
        return fmu


def _drop(path: Path, interface: str) -> None:
    resolved = str(path.resolve())
    with _LOCK:
        for k in [k for k in _CACHE if k[0] == resolved and k[2] == threading.get_ident() and k[3] == interface]:
            _CACHE.pop(k).close()


def _vr(fmu: _OpenFmu, names: Sequence[str], what: str) -> list[int]:
    missing = [n for n in names if n not in fmu.vars]
    if missing:
        check_variables(fmu.path, names, what=what)
    return [fmu.vars[n].valueReference for n in names]


def simulate_fmu(
    filename: str | os.PathLike,
    *,
    start_values: dict | None = None,
    inputs: np.ndarray | None = None,
    output: Sequence[str] | None = None,
    start_time: float | None = None,
    stop_time: float | None = None,
    step_size: float | None = None,
    output_interval: float | None = None,
    check_finite: bool = True,
    interface: str = "auto",
    relative_tolerance: float | None = None,
    max_step: float | None = None,
) -> np.ndarray:
    """Simulate an FMU: FMI 2.0 or 3.0, co-simulation or model exchange.

    Shaped like ``fmpy.simulate_fmu``, but reuses one extracted FMU and one instance per process.

    Parameters
    ----------
    filename : path
        The ``.fmu``.
    start_values : dict, optional
        Start values by variable name (parameters, inputs). Values in SI / the FMU's units;
        Integer / Boolean / String (and FMI 3.0's other types) variables take values of their type.
    inputs : numpy structured array, optional
        Field ``time`` [s] and one field per input variable; linearly interpolated at each
        communication (model exchange: output) point, held constant outside the given times.
    output : sequence of str, optional
        Variables to record; ``None`` = every output of the FMU.
    start_time, stop_time, step_size : float, optional
        ``None`` = the FMU's default experiment (step size: its ``stepSize``, else 1/500 of the span).
        Co-simulation: the communication step [s]. Model exchange: the default output interval.
    output_interval : float, optional
        Record every this many seconds (co-simulation: a multiple of the step size); ``None`` = every
        step (co-simulation), every ``step_size`` (model exchange).
    check_finite : bool
        Raise :class:`FmuError` when a recorded output is NaN or infinite.
    interface : {"auto", "cs", "me"}
        Which interface runs: ``auto`` = co-simulation where the FMU has it, else model exchange.
    relative_tolerance : float, optional
        Model exchange: CVode's relative tolerance [-] (absolute: this times each state's nominal);
        ``None`` = the default experiment's tolerance, else 1e-5.
    max_step : float, optional
        Model exchange: the largest step CVode may take [s]; ``None`` = 1/50 of the span (FMPy's).

    Returns
    -------
    numpy structured array
        Field ``time`` [s] then one field per recorded variable.

    Raises
    ------
    FmuError
        Not a usable FMU, a missing variable (with the closest names), or a failed / non-finite run
        (model exchange: the solver's message with the time and the states reached).
    """
    path = Path(filename)
    fmu = _open(path, interface)
    de = fmu.md.defaultExperiment
    t0, t1, step_size = _experiment_times(path, de, start_time, stop_time, step_size)
    output, out_vrs, start_values, in_names, in_vrs = _check_io(fmu, path, output, start_values, inputs)
    if fmu.interface == "cs":
        times, rec_idx, data, t = _run_cs(
            fmu, t0, t1, step_size, output_interval, start_values, inputs, in_names, in_vrs, out_vrs
        )
    else:
        tol = (
            relative_tolerance
            if relative_tolerance is not None
            else (float(de.tolerance) if de is not None and de.tolerance else DEFAULTS["relative_tolerance"])
        )
        max_h = max_step if max_step else (t1 - t0) / 50.0
        times, rec_idx, data, t = _run_me(
            fmu, t0, t1, output_interval or step_size, start_values, inputs, in_names, in_vrs, out_vrs, tol, max_h
        )
    return _result_array(path, output, times, rec_idx, data, check_finite)


def _experiment_times(path: Path, de, start_time, stop_time, step_size) -> tuple[float, float, float]:
    """``(start, stop, step)`` [s] of a run: the arguments, else the FMU's default experiment ``de``.

    Defaults without either: start 0, stop start + 1 s, step a 500th of the span. Raises FmuError
    unless stop > start and step > 0.
    """
    t0 = float(start_time if start_time is not None else (de.startTime if de and de.startTime else 0.0))
    t1 = float(stop_time if stop_time is not None else (de.stopTime if de and de.stopTime else t0 + 1.0))
    if step_size is None:
        step_size = float(de.stepSize) if de and de.stepSize else (t1 - t0) / 500.0
    if not (t1 > t0 and step_size > 0):
        raise FmuError(f"{path}: bad experiment: start {t0} s, stop {t1} s, step {step_size} s")
    return t0, t1, step_size


def _check_io(fmu: _OpenFmu, path: Path, output, start_values, inputs) -> tuple[list[str], list, dict, list[str], list]:
    """The run's outputs, start values and inputs checked against the FMU, with their value references.

    Returns ``(output, output vrs, start values, input names, input vrs)``; ``output`` None = the
    FMU's outputs. Raises FmuError for an unknown name, inputs without a ``time`` field, an input
    whose causality is not ``input`` or an output that is not Real / Float64.
    """
    if output is None:
        output = [v.name for v in fmu.md.modelVariables if v.causality == "output"]
    output = list(output)
    out_vrs = _vr(fmu, output, "output variable")
    start_values = dict(start_values or {})
    _vr(fmu, list(start_values), "start-value variable")
    in_names: list[str] = []
    if inputs is not None:
        if inputs.dtype.names is None or "time" not in inputs.dtype.names:
            raise FmuError(f"{path}: inputs must be a structured array with a 'time' field")
        in_names = [n for n in inputs.dtype.names if n != "time"]
    in_vrs = _vr(fmu, in_names, "input variable")
    for n in in_names:
        if fmu.vars[n].causality != "input":
            raise FmuError(f"{path}: '{n}' is given as an input but its causality is {fmu.vars[n].causality}")
    for n in output:
        if fmu.vars[n].type not in ("Real", "Float64"):
            raise FmuError(
                f"{path}: output '{n}' is of type {fmu.vars[n].type}; recorded outputs must be "
                "Real (FMI 2.0) or Float64 (FMI 3.0)"
            )
    return output, out_vrs, start_values, in_names, in_vrs


def _result_array(path: Path, output: list[str], times, rec_idx, data, check_finite: bool) -> np.ndarray:
    """The recorded samples as a structured array (``time`` [s] and one field per output).

    With ``check_finite``, raises FmuError naming the first non-finite output, its value and time.
    """
    result = np.empty(len(rec_idx), dtype=[("time", float)] + [(n, float) for n in output])
    result["time"] = times[rec_idx]
    for j, n in enumerate(output):
        result[n] = data[:, j]
    if check_finite:
        bad = [n for n in output if not np.all(np.isfinite(result[n]))]
        if bad:
            first = int(np.argmax(~np.isfinite(result[bad[0]])))
            raise FmuError(
                f"{path}: output '{bad[0]}' is {result[bad[0]][first]} at t = {result['time'][first]:g} s"
                + (f" (also non-finite: {', '.join(bad[1:])})" if len(bad) > 1 else "")
            )
    return result


def _grid(t0: float, t1: float, step: float, output_interval: float | None):
    n_steps = max(1, int(np.ceil((t1 - t0) / step - 1e-9)))
    times = np.minimum(t0 + step * np.arange(n_steps + 1), t1)
    times[-1] = t1  # the last step is shortened so the run ends exactly at stop_time
    every = 1 if output_interval is None else max(1, int(round(output_interval / step)))
    rec_idx = list(range(0, n_steps + 1, every))
    if rec_idx[-1] != n_steps:
        rec_idx.append(n_steps)
    return n_steps, times, rec_idx


def _fail(fmu: _OpenFmu, t: float, exc: BaseException, what: str = "simulation failed") -> FmuError:
    detail = "; ".join(fmu.messages) or str(exc)
    fmu.fresh = True
    try:
        fmu.fmu.reset()
    except Exception:
        _drop(fmu.path, fmu.interface)
    return FmuError(f"{fmu.path}: {what} at t = {t:g} s: {detail}")


def _run_cs(fmu, t0, t1, step_size, output_interval, start_values, inputs, in_names, in_vrs, out_vrs):
    n_steps, times, rec_idx = _grid(t0, t1, step_size, output_interval)
    in_values = None
    if inputs is not None and in_names:
        tin = np.asarray(inputs["time"], dtype=float)
        in_values = np.column_stack([np.interp(times, tin, np.asarray(inputs[n], dtype=float)) for n in in_names])
    f = fmu.fmu
    fmu.messages.clear()
    progress = _PROGRESS
    k = 0
    t = t0
    ts = times.tolist()
    hs = np.diff(times).tolist()
    rec = [False] * (n_steps + 1)
    for j in rec_idx:
        rec[j] = True
    try:
        if not fmu.fresh:
            f.reset()
        fmu.fresh = False
        if fmu.version == 2:
            f.setupExperiment(startTime=t0, stopTime=t1)
            fmu.set_start_values(start_values)
            set_in = fmu.setter(in_vrs) if in_values is not None else None
            if set_in:
                set_in(in_values[0])
            f.enterInitializationMode()
            f.exitInitializationMode()
        else:
            fmu.set_start_values(start_values)
            set_in = fmu.setter(in_vrs) if in_values is not None else None
            if set_in:
                set_in(in_values[0])
            f.enterInitializationMode(startTime=t0, stopTime=t1)
            f.exitInitializationMode()
        data, get_row = fmu.row_getter(out_vrs, len(rec_idx))
        comp, c_step = f.component, fmu.c_step
        v2 = fmu.version == 2
        if not v2:
            ev, term, early, last = c_bool(), c_bool(), c_bool(), c_double()
            refs = (byref(ev), byref(term), byref(early), byref(last))
        get_row(0)
        k = 1
        for i in range(1, n_steps + 1):
            t = ts[i - 1]
            if progress is not None:
                progress[0] = t
            if set_in is not None:
                set_in(in_values[i - 1])
            if v2:
                status = c_step(comp, t, hs[i - 1], 1)
            else:
                status = c_step(comp, t, hs[i - 1], True, *refs)
                if status <= 1 and term.value:
                    raise FmuError(f"the FMU asked to terminate at t = {last.value:g} s")
            if status > 1:
                raise FmuError(f"doStep returned status {status}")
            if rec[i]:
                get_row(k)
                k += 1
    except Exception as exc:
        raise _fail(fmu, t, exc) from None
    return times, rec_idx, data, t


class _Inputs:
    """Inputs of a model-exchange run, linearly interpolated and set at the given times (FMPy's ``Input``)."""

    def __init__(self, fmu: _OpenFmu, inputs, in_names, in_vrs):
        self.set = fmu.setter(in_vrs) if in_names else None
        if self.set is not None:
            self.t = np.asarray(inputs["time"], dtype=float)
            self.u = [np.asarray(inputs[n], dtype=float) for n in in_names]

    def apply(self, time, continuous=True, discrete=True, after_event=False):
        if self.set is not None:
            self.set([np.interp(time, self.t, u) for u in self.u])

    def nextEvent(self, time):  # noqa: N802 - FMPy's name
        return float("inf")


def _cvode_time(solver, default: float) -> float:
    """CVode's own current time [s] (where it failed), else ``default``."""
    try:
        from ctypes import c_void_p

        from fmpy.sundials.libraries import sundials_cvode

        fn = sundials_cvode.CVodeGetCurrentTime
        fn.argtypes = [c_void_p, POINTER(c_double)]
        fn.restype = c_int
        tcur = c_double()
        return float(tcur.value) if fn(solver.cvode_mem, byref(tcur)) == 0 else default
    except Exception:  # pragma: no cover - older FMPy / SUNDIALS
        return default


def _run_me(fmu, t0, t1, output_interval, start_values, inputs, in_names, in_vrs, out_vrs, rtol, max_step):
    from fmpy.sundials import CVodeSolver

    n_out, times, rec_idx = _grid(t0, t1, output_interval, None)
    f = fmu.fmu
    fmu.messages.clear()
    data = np.empty((len(rec_idx), len(out_vrs)))
    progress = _PROGRESS
    t = t0
    solver = None
    v2 = fmu.version == 2

    def update_discrete():
        while True:
            res = f.newDiscreteStates() if v2 else f.updateDiscreteStates()
            need, terminate, _, _, defined, next_time = res
            if terminate:
                raise FmuError(f"the FMU asked to terminate at t = {t:g} s")
            if not need:
                return defined, next_time

    try:
        if not fmu.fresh:
            f.reset()
        fmu.fresh = False
        inp = _Inputs(fmu, inputs, in_names, in_vrs)
        if v2:
            f.setupExperiment(startTime=t0, stopTime=t1)
            fmu.set_start_values(start_values)
            f.enterInitializationMode()
            inp.apply(t0)
            f.exitInitializationMode()
        else:
            fmu.set_start_values(start_values)
            f.enterInitializationMode(startTime=t0, stopTime=t1)
            inp.apply(t0)
            f.exitInitializationMode()
        event_defined, next_event = update_discrete()
        f.enterContinuousTimeMode()
        get = fmu.getter(out_vrs)
        data[0] = get()
        solver = CVodeSolver(
            nx=fmu.nx,
            nz=fmu.nz,
            get_x=f.getContinuousStates,
            set_x=f.setContinuousStates,
            get_dx=f.getDerivatives if v2 else f.getContinuousStateDerivatives,
            get_z=f.getEventIndicators,
            get_nominals=f.getNominalsOfContinuousStates,
            set_time=f.setTime,
            input=inp,
            startTime=t0,
            maxStep=max_step,
            relativeTolerance=rtol,
            maxNumSteps=100000,
        )
        needs_completed = bool(fmu.md.modelExchange.needsCompletedIntegratorStep)
        k = 1
        eps = 1e-12 * max(1.0, abs(t1))
        while k < len(rec_idx):
            target = times[rec_idx[k]]
            t_next = target
            if event_defined and next_event < t_next - eps:
                t_next = next_event
            if progress is not None:
                progress[0] = t
            state_event, _, t = solver.step(t, t_next)
            f.setTime(t)
            inp.apply(t)
            step_event = False
            if needs_completed:
                step_event, terminate = f.completedIntegratorStep()
                if terminate:
                    raise FmuError(f"the FMU asked to terminate at t = {t:g} s")
            time_event = event_defined and abs(t - next_event) <= eps + 1e-9 * abs(next_event)
            if state_event or time_event or step_event:
                f.enterEventMode()
                event_defined, next_event = update_discrete()
                f.enterContinuousTimeMode()
                solver.reset(t)
            if abs(t - target) <= eps:
                data[k] = get()
                k += 1
    except Exception as exc:
        state = ""
        try:
            x = np.zeros(max(fmu.nx, 1))
            f.getContinuousStates(x.ctypes.data_as(POINTER(c_double)), fmu.nx)
            names = [v.name for v in fmu.states] if len(fmu.states) == fmu.nx else [f"x{i}" for i in range(fmu.nx)]
            state = "; states: " + ", ".join(f"{n} = {x[i]:.6g}" for i, n in enumerate(names[:12]))
            if fmu.nx > 12:
                state += f" (+{fmu.nx - 12} more)"
        except Exception:
            pass
        solver_failed = isinstance(exc, RuntimeError) and "CVode" in str(exc)
        what = "model-exchange solver failed" if solver_failed else "simulation failed"
        if solver_failed and solver is not None:
            t = _cvode_time(solver, t)
        err = _fail(fmu, t, exc, what)
        raise FmuError(str(err) + state) from None
    finally:
        del solver
    return times, rec_idx, data, t


def _run_chunk(
    path: str, cases: list[BatchCase], output: list[str], options: dict, *, first_index: int = 0
) -> list[np.ndarray]:
    import time as _time

    out = []
    for j, c in enumerate(cases):
        if _PROGRESS is not None:
            _PROGRESS[:] = (np.nan, first_index + j, _time.time())
        out.append(
            simulate_fmu(
                path,
                start_values=c.start_values,
                inputs=c.inputs,
                output=output,
                stop_time=c.stop_time if c.stop_time is not None else options.get("stop_time"),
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
    """Run many cases of one FMU, fanned out in chunks over worker processes or a Dask cluster.

    Parameters
    ----------
    filename : path
        The ``.fmu`` (workers open it by path: it must be reachable from them).
    cases : sequence of BatchCase
        The runs, in order.
    output : sequence of str
        Variables to record in every run.
    n_jobs : int
        Local worker processes at most; 1 runs in this process. With ``auto_workers``, a batch too
        light to pay for starting the workers runs in this process.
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
    pool : carparam.fmu.FmuPool, optional
        Started worker processes to run on (one pool per flow run, shared by the stages); overrides
        ``n_jobs``. The chunks go to at most as many workers as there are chunks. Default: with
        ``n_jobs`` > 1, the pool of an enclosing :func:`carparam.fmu.use_pool` block, if any.
    timeout_s : float, optional
        Wall-clock limit of one run [s]: a run past it is killed and reported with the FMU, its
        case, start values, the simulated time reached and ``timeout_option``. ``None`` =
        :func:`default_timeout_s` of the run's simulated span and ``wall_s_per_simulated_s``.
    wall_s_per_simulated_s : float, optional
        The FMU's stated cost [s of wall time per simulated s], for the default timeout.
    timeout_option : str, optional
        Where a user raises the limit (named in a hang's message), e.g. the mapping's key.
    isolate : bool, optional
        Run in worker processes even with ``n_jobs=1`` (``None`` = ``DEFAULTS["isolate"]``, True): a single run goes to a guarded
        worker kept for the next call (:func:`carparam.fmu.pool.single_worker`), so a hang is
        killed after ``timeout_s`` and a crash (segfault, abort) is reported instead of taking this
        process down. ``False`` runs in this process, unguarded.
    auto_workers : bool
        With ``n_jobs`` > 1 and no pool: time the first case alone and start more workers only when
        the batch's estimated serial time exceeds what starting them costs
        (:func:`carparam.fmu.pool.worker_start_estimate_s`) and ``DEFAULTS["fanout_min_serial_s"]``.
    **options
        Passed to :func:`simulate_fmu` (``start_time``, ``stop_time``, ``step_size``, ``output_interval``,
        ``interface``, ``relative_tolerance``, ``max_step``).

    Returns
    -------
    list of numpy structured arrays
        One per case, in case order.

    Raises
    ------
    FmuError
        A bad FMU or name, a failed run, or a run that hung or crashed in a worker (the FMU, the case,
        its start values and the simulated time reached); the chunks finished before are kept in
        ``chunk_cache``.
    """

    path = str(Path(filename).resolve())
    md = read_fmu_description(path)
    if pool is None and n_jobs > 1 and not dask_address:
        from carparam.fmu.pool import current_pool

        pool = current_pool()
    output = list(output)
    cases = list(cases)
    if not cases:
        return []
    _check_batch_names(path, output, cases)
    workers = pool.n_workers if pool is not None else max(1, n_jobs)
    all_chunks = _chunks(len(cases), chunk_size if chunk_size is not None else max(1, -(-len(cases) // (4 * workers))))
    batch = _BatchResults(len(cases), progress)
    chunks = (
        all_chunks if chunk_cache is None else batch.load_cached(chunk_cache, path, cases, all_chunks, output, options)
    )
    timeout = _case_timeout(md, options, timeout_s, wall_s_per_simulated_s)
    if dask_address:
        from carparam.fmu.dask_runner import run_chunks_on_dask

        for rng, res in run_chunks_on_dask(
            dask_address, _run_chunk, path, cases, chunks, output, options, timeout_s=dask_timeout_s
        ):
            batch.store(rng, res)
    elif chunks:
        hint = timeout_option or "the timeout_s argument of run_batch"
        _run_batch_chunks(
            path,
            cases,
            chunks,
            output,
            options,
            batch,
            pool=pool,
            timeout=timeout,
            hint=hint,
            workers=workers,
            fan_out_test=workers > 1 and len(chunks) > 1 and auto_workers,
            isolate=bool(DEFAULTS["isolate"]) if isolate is None else isolate,
        )
    return batch.results  # type: ignore[return-value]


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
    path, cases, chunks, output, options, batch: _BatchResults, *, pool, timeout, hint, workers, fan_out_test, isolate
) -> None:
    """Run the chunks on a started ``pool`` when given, else on this machine (:func:`_run_local`)."""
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
