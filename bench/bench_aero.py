"""Benchmark of the aero module: network (numpy) vs RegularGridInterpolator, training, data generation.

Run: ``python bench/bench_aero.py [--epochs N] [--skip-training]``. Prints a small table; ratios
are measured side by side in this run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from carparam.aero import (REFERENCE_MAPPING, TrainingOptions, build_input_table,
                           generate_training_data, make_interpolator, train_network)
from refcar.aeromap import fmu_build_inputs, make_reference_map
from refcar.fmubuild import build_fmu

ROOT = Path(__file__).resolve().parents[1]


def per_call_us(fn, arg, repeat: int) -> float:
    fn(arg)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn(arg)
        times.append((time.perf_counter() - t0) / repeat)
    return 1e6 * float(np.median(times))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--epochs", type=int, default=400, help="training epochs (default: the stage default)")
    p.add_argument("--skip-training", action="store_true")
    a = p.parse_args()
    m = make_reference_map()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        sv, gen = fmu_build_inputs(m.axes, m.tables)
        fmu = build_fmu(ROOT / "src/refcar/fmus/aero_map", Path(tmp) / "aero_map.fmu", sv, gen)
        n_pts = len(build_input_table())
        gen_s = {}
        for n_jobs in (1, 2):
            generate_training_data(fmu, REFERENCE_MAPPING, n_jobs=n_jobs, chunk_size=2000)  # warm-up
            t0 = time.perf_counter()
            table = generate_training_data(fmu, REFERENCE_MAPPING, n_jobs=n_jobs, chunk_size=2000)
            gen_s[n_jobs] = time.perf_counter() - t0
            runs = -(-n_pts // 2000)
            rows.append((f"training data, {n_jobs} process(es)", f"{gen_s[n_jobs]:.2f} s",
                         f"{n_pts / gen_s[n_jobs]:.0f} points/s, {runs / gen_s[n_jobs]:.1f} FMU runs/s "
                         f"({runs} runs x 2000 steps)"))
        rows.append(("  ratio 2 / 1 processes", f"{gen_s[1] / gen_s[2]:.2f}x", ""))
    if a.skip_training:
        net = train_network(table, TrainingOptions(max_iterations=2)).network  # weights irrelevant for speed
    else:
        res = train_network(table, TrainingOptions(max_iterations=a.epochs))
        net = res.network
        rows.append(("training 5-100-100-6 (Adam, 1 thread)", f"{res.training_time_s:.1f} s",
                     f"{res.iterations[-1]} epochs, {res.stop_reason}, val RMS "
                     f"{np.mean(list(res.validation_rms_pct.values())):.3f} % of range (mean over outputs)"))
    rgi = make_interpolator(m.axes, m.tables)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(net.input_min), np.asarray(net.input_max)
    x1 = lo + (hi - lo) * rng.random(5)
    xb = lo + (hi - lo) * rng.random((10_000, 5))
    t_net1 = per_call_us(net.evaluate, x1, 2000)
    t_rgi1 = per_call_us(lambda x: rgi(x), x1, 300)
    t_netb = per_call_us(net.evaluate, xb, 5)
    t_rgib = per_call_us(rgi, xb, 5)
    rows.append(("single point: network (numpy)", f"{t_net1:.1f} us", ""))
    rows.append(("single point: RegularGridInterpolator", f"{t_rgi1:.1f} us",
                 f"ratio RGI / network {t_rgi1 / t_net1:.1f}x"))
    rows.append(("batch 10,000: network (numpy)", f"{t_netb / 1e3:.2f} ms", f"{t_netb / 1e4:.2f} us/point"))
    rows.append(("batch 10,000: RegularGridInterpolator", f"{t_rgib / 1e3:.2f} ms",
                 f"{t_rgib / 1e4:.2f} us/point, ratio RGI / network {t_rgib / t_netb:.2f}x"))
    w = max(len(r[0]) for r in rows)
    print(f"{'what':<{w}}  {'time':>10}  notes")
    for r in rows:
        print(f"{r[0]:<{w}}  {r[1]:>10}  {r[2]}")


if __name__ == "__main__":
    main()
