"""Benchmark of the suspension stage: sweep-FMU runs per second (1 and 2 processes) and stage wall time.

Run: ``python bench/bench_suspension.py`` (builds the two sweep FMUs into a temporary folder).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from carparam.suspension import compute_suspension_parameters, plot_suspension_fits  # noqa: E402
from refcar.hardpoints_f3 import AXLES  # noqa: E402
from refcar.suspension import build_suspension_fmu, reference_sweep, run_sweep, sweep_cases  # noqa: E402


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        fmus = {n: build_suspension_fmu(ax, tmp / f"suspension_{n}.fmu", force=True) for n, ax in AXLES.items()}
        t_build = time.perf_counter() - t0
        cases = sweep_cases(AXLES["front"])
        rows = []
        run_sweep(fmus["front"], cases[:2])  # warm the extraction cache
        for n_jobs in (1, 2):
            run_sweep(fmus["front"], cases, n_jobs=n_jobs)  # warm-up: worker processes start here
            t = time.perf_counter()
            run_sweep(fmus["front"], cases, n_jobs=n_jobs)
            dt = time.perf_counter() - t
            rows.append((n_jobs, len(cases), dt, len(cases) / dt))
        t = time.perf_counter()
        reference_sweep(AXLES["front"], cases[:10])
        py_rate = 10 / (time.perf_counter() - t)
        t = time.perf_counter()
        tables = {n: run_sweep(fmus[n], sweep_cases(ax), n_jobs=2) for n, ax in AXLES.items()}
        t_sweeps = time.perf_counter() - t
        t = time.perf_counter()
        res = compute_suspension_parameters(tables["front"], tables["rear"])
        t_fit = time.perf_counter() - t
        t = time.perf_counter()
        plot_suspension_fits(res, tmp / "plots")
        t_plot = time.perf_counter() - t

    print(f"sweep FMU, front axle ({AXLES['front'].sweep.ramp_points} points per ramp, {len(cases)} runs)")
    print(f"{'processes':>10} {'runs':>6} {'wall [s]':>9} {'runs/s':>8}")
    for n, k, dt, rate in rows:
        print(f"{n:>10} {k:>6} {dt:>9.3f} {rate:>8.1f}")
    print(f"ratio 2 processes / 1 process: {rows[1][3] / rows[0][3]:.2f}")
    print(f"Python reference kinematics: {py_rate:.1f} runs/s ({rows[0][3] / py_rate:.0f}x slower than the FMU)")
    print(f"{'stage step':<34} {'wall [s]':>9}")
    for name, v in (
        ("build 2 FMUs (gcc)", t_build),
        ("sweeps front+rear (2 processes)", t_sweeps),
        ("fits (10 elements)", t_fit),
        ("plots (10 PNGs)", t_plot),
        ("whole stage (sweeps+fits+plots)", t_sweeps + t_fit + t_plot),
    ):
        print(f"{name:<34} {v:>9.3f}")


if __name__ == "__main__":
    main()
