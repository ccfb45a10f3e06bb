"""The consistency stage's own work on a finished run, this tree vs a baseline commit, side by side.

    python bench/bench_consistency.py [--out out/f3-ref] [--baseline main] [--repeats 3]

Both code trees run the same steps in a fresh process each, alternating, after importing their own
``flows.full_car`` (so that each runs in the environment its flow process sets): the model from the run's
``parameters.json`` (and its ``aero_nn.json``), ``compare_with_reference`` against the run's
reference manoeuvres, and the three overlay figures; ``--busy`` processes spin beside them (the
flow's FMU workers and other stages on a shared machine). Prints the median time of each step per tree,
the ratio baseline / this tree, and the largest difference of the relative errors the two trees
publish for the same metric (the accuracy kept).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, sys, tempfile, time
import flows.full_car  # the flow process's own setup (its environment) before the steps
t0 = time.perf_counter()
from carparam.comparison.manoeuvres import compare_with_reference, plot_consistency
from carparam.model import DoubleTrackModel, ModelOptions, read_model_parameters
out = sys.argv[1]
t1 = time.perf_counter()
model = DoubleTrackModel(read_model_parameters(out), ModelOptions())
reference = json.load(open(out + "/parameters.json"))["stages"]["reference_manoeuvres"]
t2 = time.perf_counter()
res = compare_with_reference(model, reference)
t3 = time.perf_counter()
with tempfile.TemporaryDirectory() as d:
    plot_consistency(res, d)
t4 = time.perf_counter()
errors = {k: p.value for k, p in res.parameters.items() if k.endswith("_rel_error")}
print(json.dumps({"times": {"import": t1 - t0, "model": t2 - t1, "compare": t3 - t2, "figures": t4 - t3},
                  "errors": errors}))
"""


def _run(src: Path, out: str) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(src / "src"), str(src)]))
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, out], cwd=src, env=env, capture_output=True, text=True, check=False
    )
    if proc.returncode != 0:
        raise SystemExit(f"consistency run failed ({src}):\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/f3-ref", help="a finished run's output folder (default: %(default)s)")
    ap.add_argument("--baseline", default="main", help="git commit of the baseline tree (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--busy", type=int, default=2, help="busy processes beside the runs: a loaded machine (default: %(default)s)"
    )
    args = ap.parse_args(argv)
    if not (Path(args.out) / "parameters.json").is_file():
        print(
            f"no finished run in {args.out}: run `python -m flows.full_car --car data/cars/f3-ref --out out` first",
            file=sys.stderr,
        )
        return 1
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    try:
        return _bench(args)
    finally:
        for p in busy:
            p.kill()
            p.wait()


def _bench(args) -> int:
    out = str(Path(args.out).resolve())
    with tempfile.TemporaryDirectory(prefix="carparam-bench-consistency-") as tmp:
        archive = subprocess.run(
            ["git", "-C", str(REPO), "archive", args.baseline, "src", "flows", "tasks", "deployments"],
            capture_output=True,
            check=True,
        ).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        trees = {"baseline": Path(tmp), "this tree": REPO}
        runs: dict[str, list[dict]] = {k: [] for k in trees}
        for i in range(args.repeats):
            for name in trees if i % 2 == 0 else reversed(list(trees)):
                runs[name].append(_run(trees[name], out))
    steps = ("model", "compare", "figures")
    med = {n: {s: statistics.median(r["times"][s] for r in rs) for s in steps} for n, rs in runs.items()}
    for name in trees:
        total = sum(med[name].values())
        print(f"{name:>10}: " + ", ".join(f"{s} {med[name][s]:.2f} s" for s in steps) + f"; total {total:.2f} s")
    base, new = sum(med["baseline"].values()), sum(med["this tree"].values())
    print(
        f"\nbaseline ({args.baseline}) / this tree: {base / new:.2f}x ({os.cpu_count()} CPUs seen, "
        f"{args.busy} busy processes beside)"
    )
    e0, e1 = runs["baseline"][0]["errors"], runs["this tree"][0]["errors"]
    common = sorted(k for k in set(e0) & set(e1) if e0[k] is not None and e1[k] is not None)
    if common:
        worst = max(common, key=lambda k: abs(e0[k] - e1[k]))
        print(
            f"{len(common)} common metrics; largest difference of the relative error: {worst} "
            f"{abs(e0[worst] - e1[worst]) * 100:.4f} percentage points"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
