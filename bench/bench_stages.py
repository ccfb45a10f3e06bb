"""Do concurrent independent stages pay? The full-car flow cold, stages one after another vs
submitted concurrently (Prefect's thread pool), side by side in one run.

    python bench/bench_stages.py [--repeats 2] [--car data/cars/f3-ref]

Each run goes to a fresh output folder (nothing cached, no sweep chunks) with a fresh Prefect
home; the two modes alternate so drift on a shared machine hits both. Prints the wall time of each
run and the ratio sequential / concurrent of the medians.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(car: str, sequential: bool) -> float:
    with tempfile.TemporaryDirectory(prefix="carparam-bench-stages-") as out:
        env = dict(
            os.environ,
            PREFECT_HOME=str(Path(out) / ".prefect"),
            PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]),
        )
        cmd = [sys.executable, "-m", "flows.full_car", "--car", car, "--out", out] + (
            ["--sequential"] if sequential else []
        )
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"flow failed ({'sequential' if sequential else 'concurrent'}):\n{proc.stderr[-2000:]}")
        return dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--car", default="data/cars/f3-ref")
    args = ap.parse_args(argv)
    times = {"sequential": [], "concurrent": []}
    for i in range(args.repeats):
        for mode in ("sequential", "concurrent") if i % 2 == 0 else ("concurrent", "sequential"):
            t = _run(args.car, mode == "sequential")
            times[mode].append(t)
            print(f"{mode:>10}: {t:6.1f} s", flush=True)
    seq, con = statistics.median(times["sequential"]), statistics.median(times["concurrent"])
    print(
        f"\nmedian sequential {seq:.1f} s, concurrent {con:.1f} s: concurrent is {seq / con:.2f}x "
        f"({os.cpu_count()} CPUs seen; wall time includes the temporary Prefect server start)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
