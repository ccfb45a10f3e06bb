"""The model-exchange integrator: an FMU's continuous states integrated with FMPy's CVode.

CVode (BDF, dense direct linear solver), state and time events handled as FMPy's own loop handles
them, inputs interpolated at the output points. A failure names the solver's message, the time and
the states reached.
"""

from __future__ import annotations

from ctypes import POINTER, byref, c_double, c_int

import numpy as np

from carparam.errors import FmuError
from carparam.fmu.instance import _fail, _OpenFmu, run_progress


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


def _run_me(fmu, t0, t1, times, rec_idx, start_values, inputs, in_names, in_vrs, out_vrs, rtol, max_step, stop=None):
    """Integrate one run from ``t0`` to ``t1`` [s], recording ``out_vrs`` at ``times[rec_idx]``.

    Returns ``(times, rec_idx, data, t)``: ``data`` one row per recorded time, ``t`` the time reached
    [s]; ``stop(recorded times, data, k)`` True ends the run after its first k samples. Raises FmuError naming the time and the states reached (a solver failure: CVode's own time).
    """
    run = _MeRun(fmu, t0)
    data = np.empty((len(rec_idx), len(out_vrs)))
    try:
        inp = _Inputs(fmu, inputs, in_names, in_vrs)  # buffers only: no call into the FMU
        run.initialise(t1, start_values, inp)
        get = fmu.getter(out_vrs)
        data[0] = get()
        run.start_solver(inp, max_step, rtol)
        k = run.integrate(times, rec_idx, t1, inp, get, data, stop)
    except Exception as exc:
        raise run.failure(exc) from None
    finally:
        run.solver = None
    return times, rec_idx[:k], data[:k], run.t


class _MeRun:
    """One model-exchange run of an open FMU: its modes, its CVode solver and the time reached ``t`` [s]."""

    def __init__(self, fmu: _OpenFmu, t0: float):
        self.fmu, self.f = fmu, fmu.fmu
        self.v2 = fmu.version == 2
        self.t0 = self.t = t0
        self.solver = None
        self.event_defined, self.next_event = False, 0.0
        fmu.messages.clear()

    def update_discrete(self) -> None:
        """Event iteration until no new discrete states are needed; keeps the next time event."""
        while True:
            res = self.f.newDiscreteStates() if self.v2 else self.f.updateDiscreteStates()
            need, terminate, _, _, defined, next_time = res
            if terminate:
                raise FmuError(f"the FMU asked to terminate at t = {self.t:g} s")
            if not need:
                self.event_defined, self.next_event = defined, next_time
                return

    def initialise(self, t1: float, start_values: dict, inp: _Inputs) -> None:
        """Reset (unless fresh), set start values and inputs at ``t0``, initialise, enter continuous time."""
        fmu, f, t0 = self.fmu, self.f, self.t0
        if not fmu.fresh:
            f.reset()
        fmu.fresh = False
        if self.v2:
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
        self.update_discrete()
        f.enterContinuousTimeMode()

    def start_solver(self, inp: _Inputs, max_step: float, rtol: float) -> None:
        """FMPy's CVode on the FMU's continuous states, from ``t0``."""
        from fmpy.sundials import CVodeSolver

        f, fmu = self.f, self.fmu
        self.solver = CVodeSolver(
            nx=fmu.nx,
            nz=fmu.nz,
            get_x=f.getContinuousStates,
            set_x=f.setContinuousStates,
            get_dx=f.getDerivatives if self.v2 else f.getContinuousStateDerivatives,
            get_z=f.getEventIndicators,
            get_nominals=f.getNominalsOfContinuousStates,
            set_time=f.setTime,
            input=inp,
            startTime=self.t0,
            maxStep=max_step,
            relativeTolerance=rtol,
            maxNumSteps=100000,
        )

    def integrate(self, times, rec_idx, t1: float, inp: _Inputs, get, data: np.ndarray, stop=None) -> int:
        """Step to each recorded time (stopping at time events), handling events; rows into ``data``.

        Returns the number of rows recorded (fewer than ``len(rec_idx)`` where ``stop`` ended the run).
        """
        f, solver, progress = self.f, self.solver, run_progress()
        assert solver is not None
        needs_completed = bool(self.fmu.md.modelExchange.needsCompletedIntegratorStep)
        k = 1
        rec_times = np.asarray(times)[rec_idx]
        eps = 1e-12 * max(1.0, abs(t1))
        while k < len(rec_idx):
            target = times[rec_idx[k]]
            t_next = target
            if self.event_defined and self.next_event < t_next - eps:
                t_next = self.next_event
            if progress is not None:
                progress[0] = self.t
            state_event, _, self.t = solver.step(self.t, t_next)
            t = self.t
            f.setTime(t)
            inp.apply(t)
            step_event = False
            if needs_completed:
                step_event, terminate = f.completedIntegratorStep()
                if terminate:
                    raise FmuError(f"the FMU asked to terminate at t = {t:g} s")
            time_event = self.event_defined and abs(t - self.next_event) <= eps + 1e-9 * abs(self.next_event)
            if state_event or time_event or step_event:
                f.enterEventMode()
                self.update_discrete()
                f.enterContinuousTimeMode()
                solver.reset(t)
            if abs(t - target) <= eps:
                data[k] = get()
                k += 1
                if stop is not None and stop(rec_times, data, k):
                    break
        return k

    def failure(self, exc: BaseException) -> FmuError:
        """The run's error: what failed, at which time (a solver failure: CVode's own), the states reached."""
        fmu, t = self.fmu, self.t
        state = ""
        try:
            x = np.zeros(max(fmu.nx, 1))
            self.f.getContinuousStates(x.ctypes.data_as(POINTER(c_double)), fmu.nx)
            names = [v.name for v in fmu.states] if len(fmu.states) == fmu.nx else [f"x{i}" for i in range(fmu.nx)]
            state = "; states: " + ", ".join(f"{n} = {x[i]:.6g}" for i, n in enumerate(names[:12]))
            if fmu.nx > 12:
                state += f" (+{fmu.nx - 12} more)"
        except Exception:
            pass
        solver_failed = isinstance(exc, RuntimeError) and "CVode" in str(exc)
        what = "model-exchange solver failed" if solver_failed else "simulation failed"
        if solver_failed and self.solver is not None:
            t = _cvode_time(self.solver, t)
        err = _fail(fmu, t, exc, what)
        return FmuError(str(err) + state)
