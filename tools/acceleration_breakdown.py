"""Breakdown of the acceleration consistency (docs/consistency.md, "Acceleration"): model switches,
then simplifications switched off on the reference side.

    PYTHONPATH=$PWD/src:$PWD .venv/bin/python tools/acceleration_breakdown.py \
        --car data/cars/f3-ref --workbook out/f3-ref

``--workbook`` is the flow's output folder of the car (parameters.json, aero_nn.json). The
reference runs are the standing-start case of :mod:`carparam.stages.reference_manoeuvres` on the car's
vehicle-dynamics FMU with the start values of each row added; the model rows switch the
longitudinal options of :class:`carparam.model.ModelOptions` off and on. Prints a Markdown table of
model / reference times [s] and errors at 0-100, 0-200 and 0-250 km/h.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

KMH = (100, 200, 250)


def reference_times(car_dir: str, overrides: list[dict], n_jobs: int = 2) -> list[list[float]]:
    """0-100/200/250 km/h times [s] of the standing start with each set of FMU start values added."""
    from carparam.fmu.batch import BatchCase, run_batch
    from carparam.io.car import load_car
    from carparam.stages.reference_manoeuvres import SIGNALS, acceleration_case, manoeuvre_inputs

    mi = manoeuvre_inputs(load_car(car_dir))
    base = acceleration_case(mi.mapping, mi.options)
    sv = {**mi.parameters, **(base.start_values or {})}  # the car's own values, then the manoeuvre's
    cases = [BatchCase(start_values={**sv, **o}, stop_time=base.stop_time) for o in overrides]
    runs = run_batch(
        mi.fmu_path,
        cases,
        output=mi.mapping.output_variables(SIGNALS),
        n_jobs=n_jobs,
        step_size=mi.mapping.step_size or 0.01,
        chunk_size=1,
    )
    out = []
    for r in runs:
        sem = mi.mapping.to_semantic(r, SIGNALS)
        out.append([_first_crossing(sem["time"], sem["speed"], k / 3.6) for k in KMH])
    return out


def _first_crossing(t, v, target) -> float:
    """Time [s] the speed first reaches ``target`` (linear between samples; the speed dips at shifts)."""
    k = int(np.nonzero(v >= target)[0][0])
    return float(t[k - 1] + (target - v[k - 1]) / (v[k] - v[k - 1]) * (t[k] - t[k - 1]))


def model_times(params, **options) -> list[float]:
    """0-100/200/250 km/h times [s] of the simplified model with ``options`` (ModelOptions fields)."""
    from carparam.model import DoubleTrackModel, ModelOptions, solve_acceleration

    run = solve_acceleration(DoubleTrackModel(params, ModelOptions(**options)))
    return [run.time_to_speed(k / 3.6) for k in KMH]


def _row(name, model, reference) -> str:
    cells = [f"{m:.3f} / {r:.3f} ({(m / r - 1) * 100:+.1f} %)" for m, r in zip(model, reference)]
    return f"| {name} | " + " | ".join(cells) + " |"


def main(argv=None) -> int:
    from carparam.model import read_model_parameters

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--car", required=True, help="car folder (its vehicle-dynamics FMU)")
    ap.add_argument("--workbook", required=True, help="the flow's output folder of the car")
    ap.add_argument("--tc-slip", type=float, default=0.08, help="the reference's traction-control slip target")
    ap.add_argument("--xml-shift-time", type=float, default=0.06, help="the XML's drivetrain.shift_time [s]")
    a = ap.parse_args(argv)
    p = read_model_parameters(a.workbook)
    peak = round(p.tyre_rear.peak_slip_ratio(), 4)
    ref = dict(
        zip(
            ("old", "now", "launch", "gain", "peak"),
            reference_times(
                a.car,
                [
                    {"launch_tc_bumpless": 0.0},
                    {},
                    {"launch_clutch_time": 0.01},
                    {"launch_clutch_time": 0.01, "tc_gain": 200.0},
                    {"launch_clutch_time": 0.01, "tc_slip_target": peak},
                ],
            ),
        )
    )
    xml = replace(p, shift_time_s=a.xml_shift_time)
    cap = dict(drive_slip_limit=a.tc_slip)
    print("| change | 0-100 km/h | 0-200 km/h | 0-250 km/h |\n|---|---|---|---|")
    rigid = dict(wheel_slip=False, loaded_radius=False)
    print(
        _row(
            "model without slip and deflection, XML shift time; reference's old launch handover",
            model_times(xml, **rigid),
            ref["old"],
        )
    )
    print(_row("reference: bumpless launch handover (the default)", model_times(xml, **rigid), ref["now"]))
    print(_row("model: + driven-wheel slip", model_times(xml, loaded_radius=False), ref["now"]))
    print(_row("model: + loaded radius under load", model_times(xml), ref["now"]))
    print(_row(f"model: + measured shift loss {p.shift_time_s * 1e3:.1f} ms", model_times(p), ref["now"]))
    print(_row(f"model: + TC slip cap {a.tc_slip:g} = the stage", model_times(p, **cap), ref["now"]))
    print(_row("reference: launch clutch ramp 0.01 s", model_times(p, **cap), ref["launch"]))
    print(_row("reference: + TC gain 200 1/s", model_times(p, **cap), ref["gain"]))
    print(
        _row(
            f"instead: launch 0.01 s, TC target at the peak slip {peak:g} (model: no cap)", model_times(p), ref["peak"]
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
