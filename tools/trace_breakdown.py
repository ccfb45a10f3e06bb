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


def main(argv=None) -> int:
    from carparam.model import DoubleTrackModel, ModelOptions, read_model_parameters, solve_acceleration, top_speed

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workbook", required=True, help="the flow's output folder of the car")
    ap.add_argument("--kmh", type=float, nargs="+", default=list(KMH))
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
