"""Sweep throughput on a local Dask cluster (scheduler + 2 single-thread workers) vs the local
process pool (joblib, 2 processes) vs one process, side by side in one run.

    .venv/bin/python bench/bench_dask.py [--steer-steps 21] [--opposite-steps 21]

Workload: the reference car's front suspension sweep FMU (one-wheel, parallel and opposite
ramps over steer x opposite-wheel positions), the same cases for every runner.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steer-steps", type=int, default=21)
    ap.add_argument("--opposite-steps", type=int, default=21)
    args = ap.parse_args()
    from distributed import Client

    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car
    from carparam.suspension import SweepSpec, run_sweep, sweep_cases
    from refcar.build import build_car_fmus

    car_dir = REPO / "data" / "cars" / "f3-ref"
    build_car_fmus(car_dir)
    car = load_car(car_dir)
    exp = car.experiment("suspension_front")
    mapping = read_experiment_mapping(exp["mapping"])
    opts = dict(
        car.stage_options("suspension")["front"], steer_steps=args.steer_steps, opposite_steps=args.opposite_steps
    )
    cases = sweep_cases(SweepSpec.from_options(opts, where="bench"))
    n = len(cases)

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).with_name("dask"))
    kw = dict(start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **kw)]
    procs += [subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--no-dashboard"], **kw) for _ in range(2)]
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                with Client(address, timeout="5s") as c:
                    if len(c.scheduler_info(n_workers=-1)["workers"]) >= 2:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                print("dask cluster did not start")
                return 1
            time.sleep(1)
        # warm every runner once (worker start-up, FMU extraction) on a small batch
        run_sweep(exp["fmu"], cases[:8], mapping, n_jobs=2)
        run_sweep(exp["fmu"], cases[:8], mapping, dask_address=address, chunk_size=2)
        rows = []
        for label, kwargs in (
            ("1 process", dict(n_jobs=1)),
            ("process pool, 2", dict(n_jobs=2)),
            ("dask, 2 workers", dict(dask_address=address)),
        ):
            t0 = time.perf_counter()
            run_sweep(exp["fmu"], cases, mapping, **kwargs)
            rows.append((label, time.perf_counter() - t0))
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    base = rows[0][1]
    pool = rows[1][1]
    print(f"front suspension sweep, {n} runs x {opts['ramp_points']} steps")
    print(f"{'runner':<18}{'wall [s]':>10}{'runs/s':>10}{'vs 1 proc':>11}{'vs pool':>9}")
    for label, t in rows:
        print(f"{label:<18}{t:>10.2f}{n / t:>10.0f}{base / t:>10.2f}x{pool / t:>8.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
