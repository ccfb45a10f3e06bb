"""Simulate an FMU (FMI 2.0 / 3.0, co-simulation or model exchange): the one entry point, shaped like FMPy's.

Design (measured in ``../shared/notes/STACK_FINDINGS.md``): one extracted FMU and one live
instance per process (:mod:`carparam.fmu.instance`), reset between runs; co-simulation steps in a
lean loop that calls the FMU's C functions directly with preallocated buffers, recording only the
requested outputs, inputs fed as time series; model exchange is integrated by
:mod:`carparam.fmu.model_exchange`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from ctypes import byref, c_bool, c_double
from pathlib import Path

import numpy as np

from carparam.errors import FmuError
from carparam.fmu.defaults import DEFAULTS
from carparam.fmu.instance import _fail, _open, _OpenFmu, _vr, run_progress
from carparam.fmu.model_exchange import _run_me

#: Default interval of simulated time between two questions to a run's ``stop_when`` [s].
STOP_CHECK_S = 0.1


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
    stop_when: Callable[[Mapping[str, np.ndarray]], bool] | None = None,
    stop_check_s: float = STOP_CHECK_S,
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
    stop_when : callable, optional
        ``stop_when(rows) -> bool``, ``rows`` ``{"time": ..., variable: ...}`` the samples recorded so
        far (FMU units), asked after every ``stop_check_s`` of simulated time [s]: True ends the run
        there, and the result holds the samples recorded up to that point. The run is otherwise the
        same (the FMU is set up with ``stop_time``), so a condition on simulated signals gives the
        same samples on every machine, and the leading samples of the run without it.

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
    sample_s = output_interval or step_size  # simulated time between two recorded samples [s]
    stop = _StopCheck(stop_when, output, max(1, int(round(stop_check_s / sample_s)))) if stop_when else None
    if fmu.interface == "cs":
        times, rec_idx, data, t = _run_cs(
            fmu, t0, t1, step_size, output_interval, start_values, inputs, in_names, in_vrs, out_vrs, stop
        )
    else:
        tol, max_h = _me_tolerances(de, relative_tolerance, max_step, t1 - t0)
        _, grid, rec_idx = _grid(t0, t1, output_interval or step_size, None)
        times, rec_idx, data, t = _run_me(
            fmu, t0, t1, grid, rec_idx, start_values, inputs, in_names, in_vrs, out_vrs, tol, max_h, stop
        )
    return _result_array(path, output, times, rec_idx, data, check_finite)


def _me_tolerances(de, relative_tolerance: float | None, max_step: float | None, span_s: float) -> tuple:
    """Model exchange: CVode's relative tolerance [-] and largest step [s] (see :func:`simulate_fmu`)."""
    if relative_tolerance is not None:
        tol = relative_tolerance
    else:
        tol = float(de.tolerance) if de is not None and de.tolerance else DEFAULTS["relative_tolerance"]
    return tol, (max_step if max_step else span_s / 50.0)


class _StopCheck:
    """A run's ``stop_when``, asked every ``every`` recorded samples with the samples so far."""

    def __init__(self, stop_when: Callable[[Mapping[str, np.ndarray]], bool], output: list[str], every: int):
        self.stop_when, self.output, self.every = stop_when, output, every

    def __call__(self, rec_times: np.ndarray, data: np.ndarray, k: int) -> bool:
        """Whether the run ends after its first ``k`` recorded samples (asked after every ``every`` samples after the first)."""
        if (k - 1) % self.every:
            return False
        rows = {"time": rec_times[:k], **{n: data[:k, j] for j, n in enumerate(self.output)}}
        return bool(self.stop_when(rows))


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


def _run_cs(fmu, t0, t1, step_size, output_interval, start_values, inputs, in_names, in_vrs, out_vrs, stop=None):
    n_steps, times, rec_idx = _grid(t0, t1, step_size, output_interval)
    rec_times = times[rec_idx]
    in_values = None
    if inputs is not None and in_names:
        tin = np.asarray(inputs["time"], dtype=float)
        in_values = np.column_stack([np.interp(times, tin, np.asarray(inputs[n], dtype=float)) for n in in_names])
    f = fmu.fmu
    fmu.messages.clear()
    progress = run_progress()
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
                if stop is not None and stop(rec_times, data, k):
                    break
    except Exception as exc:
        raise _fail(fmu, t, exc) from None
    return times, rec_idx[:k], data[:k], t
