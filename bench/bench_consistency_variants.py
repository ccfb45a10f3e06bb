"""Consistency on variants of the reference car that nobody tuned for: one table, reference / model / error.

    python bench/bench_consistency_variants.py [--variant grip] [--variant final-drive] [--keep DIR]

Each variant is a copy of ``data/cars/f3-ref`` with its own ``[car] id`` and one edit of its XML or
``.tir`` files (:data:`VARIANTS`), its FMUs built by ``python -m refcar.build`` and one run of the
full-car flow into a temporary output root (several minutes per variant: every stage runs). Prints
per variant and metric the reference value, the model value, the relative error and the target,
the metrics skipped and the run's exit status (3: published, checks failed). The table of
docs/consistency.md ("Variants of the reference car") comes from this script.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASE = REPO / "data" / "cars" / "f3-ref"


def _scale_tir_friction(car: Path) -> None:
    """15 % less grip: PDX1 and PDY1 x 0.85 in both tyres."""
    for tir in ("front.tir", "rear.tir"):
        path = car / "tyres" / tir
        text = path.read_text()
        new = re.sub(
            r"^(PD[XY]1\s*=\s*)([-0-9.eE+]+)", lambda m: f"{m.group(1)}{float(m.group(2)) * 0.85:.6g}", text, flags=re.M
        )
        if new.count("PDX1") != text.count("PDX1") or new == text:
            raise SystemExit(f"{path}: PDX1/PDY1 not found")
        path.write_text(new)


def _xml_edit(old: str, new: str):
    def edit(car: Path) -> None:
        path = car / "vehicle.xml"
        text = path.read_text()
        if text.count(old) != 1:
            raise SystemExit(f"{path}: {old!r} not found once")
        path.write_text(text.replace(old, new))

    return edit


#: variant name -> (what it changes, the edit of the car copy)
VARIANTS = {
    "grip": ("15 % less grip (PDX1, PDY1 x 0.85)", _scale_tir_friction),
    "final-drive": (
        "shorter final drive (3.10 -> 3.40)",
        _xml_edit("<final_drive>3.10</final_drive>", "<final_drive>3.40</final_drive>"),
    ),
}


def _make_car(root: Path, name: str) -> Path:
    car = root / "cars" / f"f3-{name}"
    shutil.copytree(BASE, car, ignore=shutil.ignore_patterns("fmus"))
    toml = car / "car.toml"
    toml.write_text(toml.read_text().replace('id = "f3-ref"', f'id = "f3-{name}"', 1))
    VARIANTS[name][1](car)
    return car


def _run(cmd: list[str], env: dict) -> int:
    return subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, check=False).returncode


def _table(out: Path, name: str, rc: int) -> list[str]:
    doc = json.loads((out / "parameters.json").read_text())
    c = doc["stages"].get("consistency", {})
    targets = {"accel_time_trace": 1, "accel": 1, "braking": 2, "ay": 2}
    lines = [f"\n{name}: {VARIANTS[name][0]}; exit {rc}; checks failed: {doc.get('checks_failed') or 'none'}"]
    lines.append("| metric | reference | model | error | target |")
    lines.append("|---|---|---|---|---|")
    for key in (k[: -len("_reference")] for k in c if k.endswith("_reference")):
        ref = c[f"{key}_reference"]
        target = targets["accel_time_trace" if key == "accel_time_trace" else key.split("_")[0]]
        if ref["value"] is None:
            lines.append(f"| {key} | skipped: {ref.get('skipped')} | | | {target} % |")
            continue
        at = f" (at {ref['at_speed'] * 3.6:.1f} km/h)" if "at_speed" in ref else ""
        model, err = c[f"{key}_model"]["value"], c[f"{key}_rel_error"]["value"]
        shown = "none" if model is None else f"{model:.4f}"
        error = "none" if err is None else f"{err * 100:+.2f} %"
        lines.append(f"| {key}{at} | {ref['value']:.4f} | {shown} | {error} | {target} % |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", choices=sorted(VARIANTS), help="default: every variant")
    ap.add_argument("--keep", default=None, help="build the cars and outputs here instead of a temporary folder")
    args = ap.parse_args(argv)
    names = args.variant or list(VARIANTS)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="carparam-variants-"))
    env = dict(os.environ, PREFECT_HOME=str(root / ".prefect"))
    try:
        for name in names:
            car = _make_car(root, name)
            if _run([sys.executable, "-m", "refcar.build", "--car", str(car)], env) != 0:
                raise SystemExit(f"refcar.build failed for {car}")
            rc = _run([sys.executable, "-m", "flows.full_car", "--car", str(car), "--out", str(root / "out")], env)
            if rc not in (0, 3):
                raise SystemExit(f"the flow failed for {car} (exit {rc})")
            print("\n".join(_table(root / "out" / f"f3-{name}", name, rc)), flush=True)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
