"""Benchmark of the tyre module: MF5.2 evaluations per second and time per fit.

Run: ``.venv/bin/python bench/bench_tyre.py``. Prints a small table; all figures come from
this one run on this machine, so their ratios are comparable.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from carparam.stages.tyre import compute_tyre_parameters
from carparam.tyre import (
    fit_axle_curve,
    fit_simple_magic_formula,
    mf52_evaluate,
    mf52_forces,
    read_tir,
    simple_magic_formula,
)

REPO = Path(__file__).resolve().parents[1]
N_POINTS = 1_000_000


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    tyre = read_tir(REPO / "data" / "cars" / "f3-ref" / "tyres" / "front.tir")
    rear = read_tir(REPO / "data" / "cars" / "f3-ref" / "tyres" / "rear.tir")
    rng = np.random.default_rng(0)
    fz = rng.uniform(500.0, 3500.0, N_POINTS)
    kappa = rng.uniform(-0.3, 0.3, N_POINTS)
    alpha = rng.uniform(-0.25, 0.25, N_POINTS)
    gamma = rng.uniform(-0.06, 0.06, N_POINTS)
    rows = []
    for label, fn in (
        ("mf52_forces combined, raw", lambda: mf52_forces(tyre, fz, kappa, alpha, gamma)),
        ("mf52_forces combined, check_limits", lambda: mf52_forces(tyre, fz, kappa, alpha, gamma, check_limits=True)),
        ("mf52_evaluate (all intermediates)", lambda: mf52_evaluate(tyre, fz, kappa, alpha, gamma)),
    ):
        t = best_of(fn)
        rows.append((label, f"{N_POINTS / t / 1e6:8.2f} M points/s", f"{t * 1e3:8.1f} ms per 1e6"))

    x = np.linspace(-0.3, 0.3, 61)
    y = simple_magic_formula(x, 2000.0, 12.0, 1.6, 1.7, 0.3)
    fit_simple_magic_formula(x, y, 2000.0)  # build and cache the CasADi solver first
    n_fit = 20
    t = best_of(lambda: [fit_simple_magic_formula(x, y, 2000.0) for _ in range(n_fit)]) / n_fit
    rows.append(("fit_simple_magic_formula (61 pts, 4 starts)", f"{t * 1e3:8.2f} ms per fit", ""))
    t = (
        best_of(lambda: [fit_simple_magic_formula(x, y, 2000.0, initial=(12.5, 1.5, 1.7, 0.2)) for _ in range(n_fit)])
        / n_fit
    )
    rows.append(("fit_simple_magic_formula (1 start)", f"{t * 1e3:8.2f} ms per fit", ""))
    t = best_of(lambda: fit_axle_curve(tyre, "fy", 1500.0, math.radians(-3.0)))
    rows.append(("fit_axle_curve (sweep + fit)", f"{t * 1e3:8.2f} ms", ""))
    t = best_of(
        lambda: compute_tyre_parameters(
            tyre,
            rear,
            wheel_load_front_n=1500.0,
            wheel_load_rear_n=1900.0,
            camber_front_rad=math.radians(-3.0),
            camber_rear_rad=math.radians(-1.5),
        )
    )
    rows.append(("compute_tyre_parameters (4 cases x 5 loads)", f"{t * 1e3:8.1f} ms", ""))

    width = max(len(r[0]) for r in rows)
    print(f"{'case':{width}s}  {'figure':>22s}  {'':>20s}")
    for label, a, b in rows:
        print(f"{label:{width}s}  {a:>22s}  {b:>20s}")


if __name__ == "__main__":
    main()
