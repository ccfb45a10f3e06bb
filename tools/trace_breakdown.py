"""Millisecond breakdown of the time-to-speed trace (docs/consistency.md, "Breakdown: the time-to-speed
trace"): the model's time to each speed minus the reference's, and the split at the launch end.

    PYTHONPATH=$PWD/src:$PWD .venv/bin/python tools/trace_breakdown.py --workbook out/f3-ref

``--workbook`` is the flow's output folder of the car (parameters.json, aero_nn.json). The
reference is the standing start the reference-manoeuvre stage published there
(``acceleration_time``, ``acceleration_speed``); the model is the consistency stage's (the
workbook, the manoeuvres' traction-control slip target as its slip cap, from standstill with the
workbook's measured launch). Prints a Markdown table: speed [km/h], reference time [s], model minus
reference [ms], and the same with the model started at the reference's time at the launch speed
(what the model's quasi-steady run adds after the launch alone).

``--car DIR`` (the car folder) also runs the vehicle FMU's standing start (the reference-manoeuvre
case, :func:`carparam.manoeuvres.cases.acceleration_case`) at its own communication step and prints
the trace metric's largest relative errors against it and against the published samples (50 ms):
a shift's speed plateau read across one published interval moves a time-to-speed by up to it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

KMH = (18, 20, 30, 40, 60, 80, 90, 100, 110, 120, 140, 160, 200, 230)


def _value(entry):
    return entry["value"] if isinstance(entry, dict) and "value" in entry else entry


def first_reach(t, v, target: float) -> float:
    """Time [s] the speed first reaches ``target`` (linear between samples), NaN if never."""
    hit = np.nonzero(np.asarray(v) >= target)[0]
    if hit.size == 0:
        return float("nan")
    k = int(hit[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (target - v[k - 1]) / (v[k] - v[k - 1]) * (t[k] - t[k - 1]))


def fmu_standing_start(car_dir: str) -> tuple[np.ndarray, np.ndarray]:
    """Time [s] from 0 and speed [m/s] of the vehicle FMU's standing start at its communication step."""
    from carparam.fmu.batch import BatchCase, run_batch
    from carparam.io.car import load_car
    from carparam.manoeuvres.cases import SIGNALS, acceleration_case
    from carparam.stages.reference_manoeuvres import manoeuvre_inputs

    mi = manoeuvre_inputs(load_car(car_dir))
    case = acceleration_case(mi.mapping, mi.options)
    sv = {**mi.parameters, **(case.start_values or {})}  # the car's own values, then the manoeuvre's
    (run,) = run_batch(
        mi.fmu_path,
        [BatchCase(start_values=sv, stop_time=case.stop_time)],
        output=mi.mapping.output_variables(SIGNALS),
        n_jobs=1,
        step_size=mi.mapping.step_size or 0.01,
        chunk_size=1,
    )
    sem = mi.mapping.to_semantic(run, SIGNALS)
    t = np.asarray(sem["time"], dtype=float)
    return t - t[0], np.asarray(sem["speed"], dtype=float)


def trace_extremes(t_model, v_model, t_ref, v_ref, v_from: float, v_to: float) -> str:
    """The largest and the smallest ``(t_model - t_ref) / t_ref`` over ``v_from .. v_to`` [m/s] every
    0.5 km/h, with their speeds."""
    grid = np.append(np.arange(v_from, v_to, 0.5 / 3.6), v_to)
    m = np.array([first_reach(t_model, v_model, v) for v in grid])
    r = np.array([first_reach(t_ref, v_ref, v) for v in grid])
    e = (m - r) / r
    hi, lo = int(np.nanargmax(e)), int(np.nanargmin(e))
    return f"{e[hi] * 100:+.3f} % at {grid[hi] * 3.6:.1f} km/h, {e[lo] * 100:+.3f} % at {grid[lo] * 3.6:.1f} km/h"


def main(argv=None) -> int:
    from carparam.model import DoubleTrackModel, ModelOptions, read_model_parameters, solve_acceleration, top_speed

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workbook", required=True, help="the flow's output folder of the car")
    ap.add_argument("--kmh", type=float, nargs="+", default=list(KMH))
    ap.add_argument("--car", help="the car folder: also compare with its vehicle FMU at the FMU's own step")
    a = ap.parse_args(argv)
    stages = json.loads((Path(a.workbook) / "parameters.json").read_text())["stages"]
    ref = {k: _value(v) for k, v in stages["reference_manoeuvres"].items()}
    t_ref, v_ref = np.asarray(ref["acceleration_time"]), np.asarray(ref["acceleration_speed"])
    t_ref = t_ref - t_ref[0]
    launch = {k: _value(v) for k, v in stages["acceleration"].items() if k.startswith("launch_")}
    p = read_model_parameters(a.workbook)
    model = DoubleTrackModel(p, ModelOptions(drive_slip_limit=float(ref["acceleration_tc_slip_target"])))
    v_top = top_speed(model)
    run = solve_acceleration(
        model, start_speed_m_s=0.0, end_speed_m_s=min(v_ref.max(), 0.999 * v_top), top_speed_m_s=v_top
    )
    t_m, v_m = run.time_s - run.time_s[0], run.speed_m_s
    v_l = float(launch.get("launch_speed", 0.0))
    shift = first_reach(t_ref, v_ref, v_l) - first_reach(t_m, v_m, v_l) if v_l > 0 else 0.0
    print(f"launch end: {launch}; reference at the launch speed {first_reach(t_ref, v_ref, v_l):.4f} s")
    print("| km/h | reference [s] | model - reference [ms] | after the launch end only [ms] |\n|---|---|---|---|")
    for kmh in a.kmh:
        r, m = first_reach(t_ref, v_ref, kmh / 3.6), first_reach(t_m, v_m, kmh / 3.6)
        print(f"| {kmh:g} | {r:.4f} | {(m - r) * 1e3:+.1f} | {(m + shift - r) * 1e3:+.1f} |")
    if a.car:
        v_from, v_to = 20.0 / 3.6, 0.95 * float(v_ref.max())
        t_f, v_f = fmu_standing_start(a.car)
        print(f"trace against the published samples: {trace_extremes(t_m, v_m, t_ref, v_ref, v_from, v_to)}")
        print(f"trace against the vehicle FMU's own step: {trace_extremes(t_m, v_m, t_f, v_f, v_from, v_to)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
