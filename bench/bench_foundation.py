"""Benchmark of carparam's foundation: the FMU batch runner against plain fmpy, processes, the flow cache.

    python bench/bench_foundation.py [--cases 200]
    CARPARAM_BENCH_FLOW=1 python bench/bench_foundation.py   # also: cold vs warm full-car flow

(a) ``run_batch(n_jobs=1)`` vs a plain loop of ``fmpy.simulate_fmu`` on the static FMU (same outputs),
(b) ``run_batch`` with 2 worker processes (a fresh ``FmuPool``, a warm one, and ``n_jobs=2`` choosing
by itself) vs 1, (c) optionally ``python -m flows.full_car`` cold vs warm.
Every ratio is measured side by side in this one run; the printout names the machine's CPU count.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
STATIC_MODEL = REPO / "src" / "refcar" / "fmus" / "static"
OUTPUTS = ["total_mass", "cog_x", "fz_fl", "fz_rl", "wc_fl_z", "max_speed_residual"]
STOP_TIME_S = 3.0
STEP_S = 0.005


def _cases(n: int) -> list[float]:
    return list(np.linspace(60.0, 100.0, n))  # driver mass [kg]


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def bench_runner(fmu: Path, n: int) -> list[tuple[str, float, str]]:
    import fmpy

    from carparam.fmu.batch import BatchCase, run_batch

    masses = _cases(n)
    cases = [BatchCase(start_values={"m_driver": m}) for m in masses]
    opts = dict(output=OUTPUTS, stop_time=STOP_TIME_S, step_size=STEP_S)

    def plain():
        return [
            fmpy.simulate_fmu(
                str(fmu),
                start_values={"m_driver": m},
                output=OUTPUTS,
                stop_time=STOP_TIME_S,
                step_size=STEP_S,
                output_interval=STEP_S,
            )
            for m in masses
        ]

    t_plain, ref = _timed(plain)
    t_one, one = _timed(lambda: run_batch(fmu, cases, n_jobs=1, **opts))
    from carparam.fmu.pool import FmuPool

    def cold():
        with FmuPool(2) as pool:
            return run_batch(fmu, cases, pool=pool, **opts)

    t_two_cold, two = _timed(cold)
    with FmuPool(2) as pool:
        run_batch(fmu, cases[:2], pool=pool, chunk_size=1, **opts)
        t_two_warm, two_b = _timed(lambda: run_batch(fmu, cases, pool=pool, **opts))
    t_auto, _ = _timed(lambda: run_batch(fmu, cases, n_jobs=2, **opts))
    t_one_b, _ = _timed(lambda: run_batch(fmu, cases, n_jobs=1, **opts))

    diff = max(
        float(np.max(np.abs(np.array([a[-1][k] for k in OUTPUTS]) - np.array([b[-1][k] for k in OUTPUTS]))))
        for a, b in zip(ref, one)
    )
    same_len = all(len(a) == len(b) for a, b in zip(ref, one))
    bitwise = all(a.tobytes() == b.tobytes() for a, b in zip(one, two)) and all(
        a.tobytes() == b.tobytes() for a, b in zip(one, two_b)
    )
    rows = [
        (f"fmpy.simulate_fmu loop, {n} cases", t_plain, "baseline"),
        (
            "run_batch n_jobs=1",
            t_one,
            f"{t_plain / t_one:.1f}x faster than fmpy loop; max |final diff| {diff:.2g}, same samples {same_len}",
        ),
        ("run_batch n_jobs=1 (again)", t_one_b, ""),
        ("run_batch n_jobs=2 (workers start)", t_two_cold, f"{t_one / t_two_cold:.2f}x vs n_jobs=1"),
        (
            "run_batch n_jobs=2 (warm workers)",
            t_two_warm,
            f"{t_one_b / t_two_warm:.2f}x vs n_jobs=1; bitwise equal {bitwise}",
        ),
        ("run_batch n_jobs=2 (auto: chooses workers)", t_auto, f"{t_one_b / t_auto:.2f}x vs n_jobs=1"),
    ]
    return rows


def bench_flow() -> list[tuple[str, float, str]]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="carparam-bench-flow-") as out:
        env = dict(os.environ)
        env["PREFECT_HOME"] = str(Path(out) / ".prefect")  # a fresh Prefect home: nothing cached before
        times = []
        for label in ("cold", "warm"):
            t, proc = _timed(
                lambda: subprocess.run(
                    [sys.executable, "-m", "flows.full_car", "--out", out],
                    cwd=REPO,
                    env=env,
                    capture_output=True,
                    text=True,
                )
            )
            if proc.returncode != 0:
                rows.append((f"full_car flow ({label})", t, "FAILED: " + proc.stderr.strip().splitlines()[-1]))
                return rows
            times.append(t)
            rows.append((f"full_car flow ({label})", t, ""))
        rows[-1] = (rows[-1][0], rows[-1][1], f"{times[0] / times[1]:.1f}x faster than cold")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200, help="number of batch cases (default: %(default)s)")
    args = ap.parse_args(argv)
    from refcar.fmubuild import build_fmu

    with tempfile.TemporaryDirectory(prefix="carparam-bench-") as tmp:
        t_build, fmu = _timed(lambda: build_fmu(STATIC_MODEL, Path(tmp) / "static.fmu"))
        t_skip, _ = _timed(lambda: build_fmu(STATIC_MODEL, Path(tmp) / "static.fmu"))
        rows = [
            ("build static FMU (gcc)", t_build, ""),
            ("build again (stamp matches: skipped)", t_skip, f"{t_build / t_skip:.0f}x faster"),
        ]
        rows += bench_runner(fmu, args.cases)
    if os.environ.get("CARPARAM_BENCH_FLOW") == "1":
        rows += bench_flow()
    print(
        f"carparam foundation benchmark: static FMU, {args.cases} cases, {STOP_TIME_S} s at {STEP_S} s steps, "
        f"{os.cpu_count()} CPUs"
    )
    w = max(len(r[0]) for r in rows)
    print(f"{'what':<{w}}  {'wall [s]':>9}  note")
    for name, t, note in rows:
        print(f"{name:<{w}}  {t:9.3f}  {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
