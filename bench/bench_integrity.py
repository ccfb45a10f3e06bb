"""What do the integrity checks cost on a warm rerun? (issue 14 item 3)

    python bench/bench_integrity.py [--repeats 3] [--car data/cars/f3-ref]

One cold run of the flow fills a fresh output folder; then, side by side in this one run, the warm
rerun (every stage cached, the checks included) is timed ``--repeats`` times, and so is the check
itself on the same cache: every cached result read and verified (its artefacts' sha256, its inline
result against its parameters artefact, its content key), exactly what ``stage_cache_key`` does
before each cache hit. Prints both and the ratio warm rerun / (warm rerun - checks), i.e. the warm
rerun with the checks against the same rerun without them.

Measured on the shared 2-core development machine (load ~9), ``--repeats 2``: cold run 150 s, warm
reruns 46.4 / 49.5 s, checks of the 9 cached results 69.5 / 45.4 ms; median 47.9 s vs 57 ms:
with / without = 1.0012.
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
sys.path[:0] = [str(REPO / "src"), str(REPO)]


def _flow(car: str, out: str, env: dict) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "flows.full_car", "--car", car, "--out", out],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
    )
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"flow failed:\n{proc.stderr[-2000:]}")
    return dt


def _checks(car_out: Path) -> tuple[float, int]:
    from prefect._internal.result_records import ResultRecord

    from tasks.stage_task import verify_stage_record

    t0 = time.perf_counter()
    n = 0
    for path in sorted((car_out / ".cache").iterdir()):
        value = ResultRecord.deserialize(path.read_bytes()).result
        if isinstance(value, dict) and "artefacts" in value:
            assert verify_stage_record(car_out, value) == [], path
            n += 1
    return time.perf_counter() - t0, n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--car", default="data/cars/f3-ref")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="carparam-bench-integrity-") as out:
        env = dict(
            os.environ,
            PREFECT_HOME=str(Path(out) / ".prefect"),
            PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS="120",  # a busy shared machine
            PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]),
        )
        cold = _flow(args.car, out, env)
        print(f"cold run: {cold:.1f} s", flush=True)
        car_out = next(p for p in Path(out).iterdir() if (p / ".cache").is_dir())
        warm, checks = [], []
        for _ in range(args.repeats):
            warm.append(_flow(args.car, out, env))
            dt, n = _checks(car_out)
            checks.append(dt)
            print(f"warm rerun {warm[-1]:6.2f} s   checks of {n} cached results {dt * 1e3:7.1f} ms", flush=True)
    w, c = statistics.median(warm), statistics.median(checks)
    print(
        f"\nmedian warm rerun {w:.2f} s (with the checks), checks {c * 1e3:.1f} ms: "
        f"with / without = {w / (w - c):.4f} ({os.cpu_count()} CPUs seen; the rerun's wall time includes the "
        "temporary Prefect server start)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
