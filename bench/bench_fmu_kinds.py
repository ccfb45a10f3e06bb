"""Benchmark of the FMU runner on every kind, fan-out of heavy runs, and the fan-out crossover.

    python bench/bench_fmu_kinds.py [--cases 200] [--heavy-cases 200] [--no-dask]

(a) ``run_batch(n_jobs=1)`` vs a plain loop of ``fmpy.simulate_fmu`` on the static FMU built as each
    kind (FMI 2.0 / 3.0, co-simulation / model exchange), the same outputs at the same points;
(b) a heavy experiment (the acceleration FMU run for 3 s, about 50 ms a run, like an exported
    multibody model): 2 worker processes vs 1 process, including worker start (a fresh
    ``FmuPool``), with warm workers, and on a local Dask cluster of 2 single-thread workers
    (including its start, and warm);
(c) the fan-out crossover on light runs (static FMU, a few ms a run): the batch size from which
    2 fresh workers beat one process, and what ``run_batch(n_jobs=2)`` chooses by itself.
Every ratio is measured side by side in this one run; the printout names the machine's CPU count
and load (the ratios move with what else runs on the machine).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
STATIC_MODEL = REPO / "src" / "refcar" / "fmus" / "static"
OUTPUTS = ["total_mass", "cog_x", "fz_fl", "fz_rl", "wc_fl_z", "max_speed_residual"]
STEP_S = 0.005
REPS = 3  # interleaved repeats of every timing; the fastest counts


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _side_by_side(fns: dict, reps: int) -> tuple[dict, dict]:
    """Run each function ``reps`` times, interleaved (a, b, a, b, ...); the fastest time of each and its result.

    On a shared machine the fastest of interleaved repeats is the run least disturbed by others.
    """
    best: dict = {}
    out: dict = {}
    for _ in range(reps):
        for name, fn in fns.items():
            t, res = _timed(fn)
            if name not in best or t < best[name]:
                best[name] = t
            out[name] = res
    return best, out


def bench_kinds(tmp: Path, n: int) -> list[tuple[str, float, str]]:
    import fmpy

    from carparam.fmu.batch import BatchCase, run_batch
    from refcar.fmubuild import build_fmu

    rows = []
    masses = list(np.linspace(60.0, 100.0, n))
    cases = [BatchCase(start_values={"m_driver": m}) for m in masses]
    for kind in ("cs2", "me2", "cs3", "me3"):
        fmu = build_fmu(STATIC_MODEL, tmp / f"static_{kind}.fmu")
        run_batch(fmu, cases[:2], output=OUTPUTS, step_size=STEP_S, output_interval=STEP_S)  # open once

        def plain():
            return [
                fmpy.simulate_fmu(
                    str(fmu),
                    start_values={"m_driver": m},
                    output=OUTPUTS,
                    stop_time=3.0,
                    step_size=STEP_S,
                    output_interval=STEP_S,
                    record_events=False,
                )
                for m in masses
            ]

        best, res = _side_by_side(
            {
                "plain": plain,
                "one": lambda: run_batch(
                    fmu, cases, output=OUTPUTS, stop_time=3.0, step_size=STEP_S, output_interval=STEP_S
                ),
            },
            REPS,
        )
        t_plain, t_one, ref, one = best["plain"], best["one"], res["plain"], res["one"]
        diff = max(float(np.max(np.abs(a[k] - b[k]))) for a, b in zip(ref, one) for k in OUTPUTS)
        goal = "goal 4x" if kind.startswith("cs") else "goal 2x"
        rows.append((f"[{kind}] fmpy.simulate_fmu loop, {n} cases", t_plain, "baseline"))
        rows.append(
            (
                f"[{kind}] run_batch n_jobs=1",
                t_one,
                f"{t_plain / t_one:.1f}x faster than the fmpy loop ({goal}); max |diff| {diff:.2g}",
            )
        )
    return rows


def bench_heavy(n: int, use_dask: bool) -> list[tuple[str, float, str]]:
    from carparam.fmu.batch import BatchCase, run_batch
    from carparam.fmu.pool import FmuPool
    from carparam.io.car import load_car
    from refcar.build import build_car_fmus

    car_dir = REPO / "data" / "cars" / "f3-ref"
    build_car_fmus(car_dir, only=["acceleration"], kinds=())
    fmu = load_car(car_dir).experiments["acceleration"]["fmu"]
    out = ["vehicle_speed", "driven_axle_wheel_torque", "gear"]
    cases = [BatchCase(start_values={"vehicle_speed_start": v}) for v in np.linspace(30.0, 40.0, n)]
    opts = dict(output=out, stop_time=3.0, output_interval=0.01)
    run_batch(fmu, cases[:1], **opts)

    def cold():
        with FmuPool(2) as pool:
            return run_batch(fmu, cases, pool=pool, **opts)

    with FmuPool(2) as pool:
        run_batch(fmu, cases[:2], pool=pool, chunk_size=1, **opts)  # workers started, FMU opened
        best, res = _side_by_side(
            {
                "one": lambda: run_batch(fmu, cases, n_jobs=1, **opts),
                "cold": cold,
                "warm": lambda: run_batch(fmu, cases, pool=pool, **opts),
                "auto": lambda: run_batch(fmu, cases, n_jobs=2, **opts),
            },
            REPS,
        )
    t_one, t_cold, t_warm, t_auto = best["one"], best["cold"], best["warm"], best["auto"]
    one, two, two_b = res["one"], res["cold"], res["warm"]
    per_run_ms = 1e3 * t_one / n
    same = all(a.tobytes() == b.tobytes() for a, b in zip(one, two)) and all(
        a.tobytes() == b.tobytes() for a, b in zip(one, two_b)
    )
    rows = [
        (f"heavy: acceleration 3 s, {n} cases, 1 process", t_one, f"{per_run_ms:.0f} ms a run"),
        ("heavy: 2 workers, including worker start", t_cold, f"{t_one / t_cold:.2f}x vs 1 process (goal 1.8x)"),
        ("heavy: 2 warm workers (pool reused)", t_warm, f"{t_one / t_warm:.2f}x vs 1 process; bitwise equal {same}"),
        ("heavy: run_batch(n_jobs=2) auto", t_auto, f"{t_one / t_auto:.2f}x vs 1 process"),
    ]
    if use_dask:
        from distributed import Client, LocalCluster

        def dask_cold():
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
                return run_batch(fmu, cases, dask_address=cl.scheduler_address, **opts), cl

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
            with Client(cl) as client:
                client.wait_for_workers(2)
            run_batch(fmu, cases[:4], dask_address=cl.scheduler_address, chunk_size=1, **opts)
            best, res = _side_by_side(
                {
                    "one": lambda: run_batch(fmu, cases, n_jobs=1, **opts),
                    "cold": lambda: dask_cold()[0],
                    "warm": lambda: run_batch(
                        fmu, cases, dask_address=cl.scheduler_address, chunk_size=max(1, n // 8), **opts
                    ),
                },
                REPS,
            )
        t_one, t_dcold, t_dwarm, dres = best["one"], best["cold"], best["warm"], res["warm"]
        dsame = all(a.tobytes() == b.tobytes() for a, b in zip(one, dres))
        rows += [
            ("heavy: 1 process (again, beside Dask)", t_one, ""),
            (
                "heavy: Dask LocalCluster 2 workers, including its start",
                t_dcold,
                f"{t_one / t_dcold:.2f}x vs 1 process",
            ),
            (
                "heavy: Dask LocalCluster 2 workers, warm",
                t_dwarm,
                f"{t_one / t_dwarm:.2f}x vs 1 process (goal 1.8x); bitwise equal {dsame}",
            ),
        ]
    return rows


def bench_crossover(tmp: Path) -> list[tuple[str, float, str]]:
    from carparam.fmu.batch import BatchCase, run_batch
    from carparam.fmu.pool import FmuPool
    from refcar.fmubuild import build_fmu

    fmu = build_fmu(STATIC_MODEL, tmp / "static.fmu")
    opts = dict(output=OUTPUTS, stop_time=3.0)
    rows = []
    fits = []
    with FmuPool(2) as pool:
        run_batch(fmu, [BatchCase()] * 2, pool=pool, chunk_size=1, **opts)
        for n in (8, 32, 128, 512):
            cases = [BatchCase(start_values={"m_driver": m}) for m in np.linspace(60.0, 100.0, n)]
            best, _ = _side_by_side(
                {
                    "one": lambda: run_batch(fmu, cases, n_jobs=1, **opts),
                    "cold": lambda: run_batch(fmu, cases, n_jobs=2, auto_workers=False, **opts),
                    "warm": lambda: run_batch(fmu, cases, pool=pool, **opts),
                    "auto": lambda: run_batch(fmu, cases, n_jobs=2, **opts),
                },
                REPS,
            )
            t_one = best["one"]
            fits.append((n, t_one, best["cold"], best["warm"], best["auto"]))
            rows.append((f"light: static, {n} cases: 1 process", t_one, f"{1e3 * t_one / n:.1f} ms a run"))
            rows.append((f"light: {n} cases: 2 fresh workers", best["cold"], f"{t_one / best['cold']:.2f}x"))
            rows.append((f"light: {n} cases: 2 warm workers", best["warm"], f"{t_one / best['warm']:.2f}x"))
            rows.append((f"light: {n} cases: run_batch(n_jobs=2) auto", best["auto"], f"{t_one / best['auto']:.2f}x"))
    # crossover: the smallest measured size from which fan-out wins at every larger measured size
    for label, idx in (("fresh workers", 2), ("warm workers", 3), ("run_batch(n_jobs=2) auto", 4)):
        wins = [f[1] > f[idx] for f in fits]
        first = next((i for i in range(len(fits)) if all(wins[i:])), None)
        if first is None:
            rows.append((f"crossover, {label}", float("nan"), "fan-out wins at no measured size"))
        else:
            n_c, one_c = fits[first][0], fits[first][1]
            rows.append(
                (f"crossover, {label}", one_c, f"fan-out wins from {n_c} cases on ({one_c:.2f} s of serial work)")
            )
    return rows


def _spin(n: int = 3_000_000) -> int:
    s = 0
    for i in range(n):
        s += i
    return s


def bench_ceiling() -> list[tuple[str, float, str]]:
    """What parallelism the machine offers right now: pure-Python work, 2 forked processes vs 1."""
    import multiprocessing as mp

    t_one, _ = _timed(lambda: (_spin(), _spin()))
    with mp.get_context("fork").Pool(2) as p:
        p.map(_spin, [10, 10])
        t_two, _ = _timed(lambda: p.map(_spin, [3_000_000] * 2))
    return [
        (
            "ceiling: pure CPU work, 2 processes vs 1",
            t_two,
            f"{t_one / t_two:.2f}x (the most any fan-out can reach on this machine now)",
        )
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200, help="cases of the runner comparison (default: %(default)s)")
    ap.add_argument("--heavy-cases", type=int, default=200, help="cases of the heavy fan-out (default: %(default)s)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask cluster rows")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="carparam-bench-kinds-") as tmp:
        rows = bench_ceiling()
        rows += bench_kinds(Path(tmp), args.cases)
        rows += bench_heavy(args.heavy_cases, not args.no_dask)
        rows += bench_crossover(Path(tmp))
        rows += bench_ceiling()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"carparam FMU kinds / fan-out benchmark: {os.cpu_count()} CPUs, load average {load:.1f} at the end")
    w = max(len(r[0]) for r in rows)
    print(f"{'what':<{w}}  {'wall [s]':>9}  note")
    for name, t, note in rows:
        print(f"{name:<{w}}  {t:9.3f}  {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
