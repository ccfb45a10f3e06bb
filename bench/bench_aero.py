"""Benchmark of the aero module: training data, training before/after, network vs RegularGridInterpolator.

Run: ``python bench/bench_aero.py [--skip-training]``. Prints a small table; every ratio is
measured side by side in this run, on this machine:

- training data through the map FMU (1 and 2 processes);
- training time and off-grid error of the earlier configuration (the 19,250-point regular grid,
  Adam alone for 100 epochs, float64, random initialisation) and of the defaults (map nodes +
  16,384 Sobol points, node-plane initialisation, Adam + L-BFGS polish, float32);
- evaluation: one point and a batch of 10,000, the network (numpy, ``AeroNetwork.evaluate``),
  the unblocked formula of the file format, and scipy's RegularGridInterpolator on the map.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from carparam.aero import (
    REFERENCE_MAPPING,
    TrainingDataOptions,
    TrainingOptions,
    ValidationOptions,
    generate_training_data,
    make_interpolator,
    train_network,
    validate_network,
)
from refcar.aeromap import fmu_build_inputs, make_reference_map
from refcar.fmubuild import build_fmu

ROOT = Path(__file__).resolve().parents[1]
_MM, _DEG = 1e-3, np.pi / 180
#: The earlier training grid (main before issue 13): 10 x 11 x 7 x 5 x 5 = 19,250 points.
EARLIER_GRID = {
    "front_ride_height": (12 * _MM, 48 * _MM, 4 * _MM),
    "rear_ride_height": (20 * _MM, 90 * _MM, 7 * _MM),
    "yaw_angle": (-6 * _DEG, 6 * _DEG, 2 * _DEG),
    "roll_angle": (-3 * _DEG, 3 * _DEG, 1.5 * _DEG),
    "steer_angle": (-10 * _DEG, 10 * _DEG, 5 * _DEG),
}
EARLIER_TRAINING = TrainingOptions(
    optimizer="adam", max_iterations=100, lbfgs_iterations=0, dtype="float64", first_layer_init="random"
)


def per_call_us(fn, arg, repeat: int) -> float:
    """Median wall time of one call over 5 rounds of ``repeat`` calls [us]."""
    fn(arg)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn(arg)
        times.append((time.perf_counter() - t0) / repeat)
    return 1e6 * float(np.median(times))


def _formula(net):
    """The file format's formula, unblocked (normalise, layers, de-normalise), for comparison."""
    wt = [np.ascontiguousarray(w.T) for w in net.weights]

    def f(x):
        h = (x - net.input_offset) / net.input_scale
        for w, b in zip(wt[:-1], net.biases[:-1]):
            h = np.tanh(h @ w + b)
        return net.output_offset + net.output_scale * (h @ wt[-1] + net.biases[-1])

    return f


def _worst(val, box):
    m = val.metrics[box]
    p99 = max(m.items(), key=lambda kv: kv[1]["p99_pct"])
    mx = max(m.items(), key=lambda kv: kv[1]["max_pct"])
    return f"p99 {p99[1]['p99_pct']:.2f} % ({p99[0]}), max {mx[1]['max_pct']:.2f} % ({mx[0]})"


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--skip-training", action="store_true", help="evaluation only (a 2-epoch network)")
    a = p.parse_args()
    m = make_reference_map()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        sv, gen = fmu_build_inputs(m.axes, m.tables)
        fmu = build_fmu(ROOT / "src/refcar/fmus/aero_map", Path(tmp) / "aero_map.fmu", sv, gen)
        gen_s = {}
        for n_jobs in (1, 2):
            generate_training_data(fmu, REFERENCE_MAPPING, domain=m.axes, n_jobs=n_jobs)  # warm-up
            t0 = time.perf_counter()
            table = generate_training_data(fmu, REFERENCE_MAPPING, TrainingDataOptions(), domain=m.axes, n_jobs=n_jobs)
            gen_s[n_jobs] = time.perf_counter() - t0
            runs = -(-len(table) // 2000)
            rows.append(
                (
                    f"training data ({len(table)} points), {n_jobs} process(es)",
                    f"{gen_s[n_jobs]:.2f} s",
                    f"{len(table) / gen_s[n_jobs]:.0f} points/s ({runs} FMU runs of <= 2000 steps)",
                )
            )
        rows.append(("  ratio 2 / 1 processes", f"{gen_s[1] / gen_s[2]:.2f}x", ""))
        earlier_table = generate_training_data(fmu, REFERENCE_MAPPING, EARLIER_GRID, domain=m.axes)
    val_opt = ValidationOptions(n_offgrid_points=20000)
    if a.skip_training:
        net = train_network(table, TrainingOptions(max_iterations=2, lbfgs_iterations=0)).network
    else:
        from refcar.aeromap import make_logged_lap

        lap = make_logged_lap(m)
        before = train_network(earlier_table, EARLIER_TRAINING)
        after = train_network(table, TrainingOptions())
        net = after.network
        for label, res in (
            ("earlier: 19,250-point grid, Adam 100 epochs, float64", before),
            ("now: nodes + Sobol, Adam 100 + L-BFGS 400, float32", after),
        ):
            val = validate_network(res.network, m.axes, m.tables, lap, val_opt)
            rows.append(
                (
                    f"training {label}",
                    f"{res.training_time_s:.1f} s",
                    f"training box {_worst(val, 'offgrid')}; lap box {_worst(val, 'offgrid_lap_box')}",
                )
            )
        rows.append(
            (
                "  training time ratio now / earlier",
                f"{after.training_time_s / before.training_time_s:.2f}x",
                f"{after.stop_reason}",
            )
        )
    rgi = make_interpolator(m.axes, m.tables)
    formula = _formula(net)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(net.input_min), np.asarray(net.input_max)
    x1 = lo + (hi - lo) * rng.random(5)
    xb = lo + (hi - lo) * rng.random((10_000, 5))
    assert np.allclose(net.evaluate(xb), formula(xb), rtol=0, atol=1e-12)
    t_net1 = per_call_us(net.evaluate, x1, 2000)
    t_rgi1 = per_call_us(lambda x: rgi(x), x1, 300)
    t_netb = per_call_us(net.evaluate, xb, 10)
    t_forb = per_call_us(formula, xb, 10)
    t_rgib = per_call_us(rgi, xb, 10)
    rows.append(("single point: network (numpy)", f"{t_net1:.1f} us", ""))
    rows.append(
        (
            "single point: RegularGridInterpolator",
            f"{t_rgi1:.1f} us",
            f"ratio RGI / network {t_rgi1 / t_net1:.1f}x (target >= 20x)",
        )
    )
    rows.append(
        ("batch 10,000: network (numpy, blocks of 64)", f"{t_netb / 1e3:.2f} ms", f"{t_netb / 1e4:.2f} us/point")
    )
    rows.append(
        (
            "batch 10,000: file-format formula, unblocked",
            f"{t_forb / 1e3:.2f} ms",
            f"{t_forb / 1e4:.2f} us/point, ratio formula / network {t_forb / t_netb:.2f}x",
        )
    )
    rows.append(
        (
            "batch 10,000: RegularGridInterpolator",
            f"{t_rgib / 1e3:.2f} ms",
            f"{t_rgib / 1e4:.2f} us/point, ratio RGI / network {t_rgib / t_netb:.2f}x (target >= 1x)",
        )
    )
    w = max(len(r[0]) for r in rows)
    print(f"{'what':<{w}}  {'time':>10}  notes")
    for r in rows:
        print(f"{r[0]:<{w}}  {r[1]:>10}  {r[2]}")


if __name__ == "__main__":
    main()
