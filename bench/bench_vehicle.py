"""Benchmark of the reference manoeuvres on the vehicle-dynamics FMU.

Run: ``python bench/bench_vehicle.py`` (builds the reference FMUs when stale; needs gcc).

Measures, side by side in one run: wall time of each manoeuvre against its simulated time (the
real-time ratio), and the cornering fan-out (all speeds of car.toml) with 1 and 2 processes.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def main():
    from carparam.fmu.batch import run_batch
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.fmu.simulate import simulate_fmu
    from carparam.io.car import load_car
    from carparam.manoeuvres.cases import SIGNALS, acceleration_case, braking_case, cornering_case
    from carparam.stages.reference_manoeuvres import ManoeuvreOptions
    from refcar.build import build_car_fmus

    car_dir = REPO / "data" / "cars" / "f3-ref"
    build_car_fmus(car_dir, only=["vehicle_dynamics"])
    car = load_car(car_dir)
    exp = car.experiments["vehicle_dynamics"]
    fmu = str(exp["fmu"])
    mapping = read_experiment_mapping(exp["mapping"])
    options = ManoeuvreOptions.from_dict(car.stage_options("reference_manoeuvres"))
    bias = car.stage_options("braking")["brake_bias_front"]
    out = mapping.output_variables(SIGNALS)
    step = mapping.step_size or 0.01

    rows = []
    cases = {
        "acceleration (standing start)": acceleration_case(mapping, options),
        "braking 250 -> 50 km/h, 40 bar": braking_case(mapping, options, 250 / 3.6, 40e5, bias),
        "cornering 160 km/h (steer ramp)": cornering_case(mapping, options, 160 / 3.6),
    }
    simulate_fmu(
        fmu,
        start_values=cases["braking 250 -> 50 km/h, 40 bar"].start_values,
        stop_time=0.1,
        step_size=step,
        output=out,
    )  # warm: extraction and instance
    for name, case in cases.items():
        t0 = time.perf_counter()
        simulate_fmu(fmu, start_values=case.start_values, stop_time=case.stop_time, step_size=step, output=out)
        wall = time.perf_counter() - t0
        rows.append(
            (f"{name}: {case.stop_time:.1f} s simulated", f"{wall:.2f} s wall, {case.stop_time / wall:.1f} x real time")
        )

    speeds = [s / 3.6 for s in options.cornering_speeds_kmh]
    corner = [cornering_case(mapping, options, v) for v in speeds]
    walls = {}
    for n_jobs in (1, 2):
        t0 = time.perf_counter()
        run_batch(fmu, corner, output=out, n_jobs=n_jobs, chunk_size=1, step_size=step)
        walls[n_jobs] = time.perf_counter() - t0
        rows.append((f"cornering fan-out, {len(corner)} speeds, {n_jobs} process(es)", f"{walls[n_jobs]:.2f} s"))
    rows.append(("  speed-up 2 vs 1 process", f"{walls[1] / walls[2]:.2f} x (cores here: {os.cpu_count()})"))

    width = max(len(r[0]) for r in rows)
    for a, b in rows:
        print(f"{a:<{width}}  {b}")


if __name__ == "__main__":
    main()
