"""An extracted FMU with one live instance, kept per process and reset between runs.

Each FMU is extracted once per process (its archive entries and this platform's binary checked),
instantiated once per (file content, thread, interface) and reused across runs; its Real / Float64
variables are read and written through preallocated ctypes buffers. Folders extracted by a process
are removed when it exits.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import threading
import zipfile
from collections.abc import Sequence
from ctypes import byref, c_double, c_uint
from pathlib import Path
from typing import Any

import numpy as np

from carparam.errors import FmuError
from carparam.fmu.description import _check_archive, _pick_interface, check_variables, read_fmu_description

_CACHE: dict[tuple, _OpenFmu] = {}
_LOCK = threading.Lock()

#: Binary folder of this platform, per FMI major version.
_PLATFORM_DIRS = {"2": "linux64", "3": "x86_64-linux"}


#: Progress of the run in progress in this process, when it runs in a pool worker: a shared
#: ``[simulated time [s], case index, wall-clock start of the case [s]]`` the parent reads.
_PROGRESS: np.ndarray | None = None


def run_progress() -> np.ndarray | None:
    """This process's shared progress record while it is a pool worker (:func:`set_run_progress`), else None."""
    return _PROGRESS


def set_run_progress(progress: np.ndarray | None) -> None:
    """Make ``progress`` the record the runs of this process write their simulated time into."""
    global _PROGRESS
    _PROGRESS = progress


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


def _fail(fmu: _OpenFmu, t: float, exc: BaseException, what: str = "simulation failed") -> FmuError:
    detail = "; ".join(fmu.messages) or str(exc)
    fmu.fresh = True
    try:
        fmu.fmu.reset()
    except Exception:
        _drop(fmu.path, fmu.interface)
    return FmuError(f"{fmu.path}: {what} at t = {t:g} s: {detail}")
