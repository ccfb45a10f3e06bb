"""Benchmark of the reliability guards: the static stage with its FMU run guarded or in this process,
and the stale-reference-FMU check.

    python bench/bench_reliability.py [--reps 5]

(a) the static stage of the reference car (``StaticStage.run``: mapping, start values, one FMU run,
    the analysis) with its run in a guarded worker process (``DEFAULTS["isolate"] = True``, the
    default: killable on a hang, a crash reported) and in this process (``False``, unguarded), side
    by side: the first call of a fresh process (a subprocess each, so the guarded one pays the fork
    server's start) and warm calls (interleaved repeats, the fastest counts);
(b) ``carparam check``'s stale-FMU check on the reference car (every FMU's build stamp against the
    car's XML and ``src/refcar``), against the whole check it is part of.
The printout names the machine's CPU count and load (the ratios move with what else runs).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CAR = REPO / "data" / "cars" / "f3-ref"

_COLD = """
import sys, time
t0 = time.perf_counter()
import carparam.fmu.defaults as fmu_defaults
from carparam.inputs import CarInputs
from carparam.stage import StageInputs
from carparam.stages.static import StaticStage
fmu_defaults.DEFAULTS["isolate"] = sys.argv[1] == "1"
car = CarInputs.from_folder(sys.argv[2], experiments=["static"])
st = StaticStage()
t1 = time.perf_counter()
st.run(StageInputs(car), st.options(car))
print(time.perf_counter() - t1)
"""


def _cold(isolate: bool) -> float:
    out = subprocess.run(
        [sys.executable, "-c", _COLD, "1" if isolate else "0", str(CAR)],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    )
    return float(out.stdout.strip().splitlines()[-1])


def bench_static(reps: int) -> list[tuple[str, float]]:
    import carparam.fmu.defaults as fmu_defaults
    from carparam.inputs import CarInputs
    from carparam.stage import StageInputs
    from carparam.stages.static import StaticStage

    cold = {"in process": [], "guarded worker": []}
    for _ in range(max(1, reps // 2)):
        for name, iso in (("in process", False), ("guarded worker", True)):
            cold[name].append(_cold(iso))
    car = CarInputs.from_folder(CAR, experiments=["static"])
    st = StaticStage()
    warm = {"in process": [], "guarded worker": []}
    for iso in (False, True):  # one call each first: the FMU extracted, the worker started
        fmu_defaults.DEFAULTS["isolate"] = iso
        st.run(StageInputs(car), st.options(car))
    for _ in range(reps):
        for name, iso in (("in process", False), ("guarded worker", True)):
            fmu_defaults.DEFAULTS["isolate"] = iso
            t0 = time.perf_counter()
            st.run(StageInputs(car), st.options(car))
            warm[name].append(time.perf_counter() - t0)
    fmu_defaults.DEFAULTS["isolate"] = True
    return [(f"static stage, {k}, first call of a process", min(v)) for k, v in cold.items()] + [
        (f"static stage, {k}, warm", min(v)) for k, v in warm.items()
    ]


def bench_stale_check(reps: int) -> list[tuple[str, float]]:
    from carparam.carfolder.check import check_car
    from carparam.io.car import load_car
    from carparam.runs.stale import stale_fmu_warnings

    car = load_car(CAR)
    stale, whole = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        stale_fmu_warnings(car.folder, car.id, car.experiments)
        stale.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        check_car(CAR)
        whole.append(time.perf_counter() - t0)
    return [("stale-FMU check", min(stale)), ("whole carparam check", min(whole))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    rows = bench_static(args.reps)
    t = dict(rows)
    for name, s in rows:
        print(f"  {name:<52} {s * 1000:9.1f} ms")
    for when in ("first call of a process", "warm"):
        a, b = t[f"static stage, guarded worker, {when}"], t[f"static stage, in process, {when}"]
        print(f"  guarded / in process ({when}): {a / b:.2f}x ({(a - b) * 1000:+.1f} ms)")
    rows = bench_stale_check(args.reps)
    for name, s in rows:
        print(f"  {name:<52} {s * 1000:9.1f} ms")
    print(f"  stale-FMU check / whole check: {rows[0][1] / rows[1][1]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
