"""Consistency on variants of the reference car that nobody tuned for: one table of every metric.

    python tools/variants.py [--variant grip-15 ...] [--keep DIR] [--car data/cars/gt-ref ...]

Each variant is an edited copy of ``data/cars/f3-ref`` (its vehicle XML, ``.tir`` files or car.toml)
in a temporary folder, built by ``python -m refcar.build`` and run through the full flow
(``python -m flows.full_car``), one after the other (each run already uses the machine's cores).
``--car`` adds shipped car folders as they are (their FMUs as built); ``--no-lap`` builds the
variants without their track, so their flows skip the driven lap (minutes less per run). Prints one table: car,
metric, reference, model, relative error, target, met; and each run's exit status (3: published,
checks failed). A run costs minutes: this is a measurement to run by hand, not a test.

The variants (:data:`VARIANTS`):

- ``grip-15``: both tyres' friction scaled by 0.85 (``LMUX``, ``LMUY``);
- ``long-gearing``: final drive 3.10 -> 2.85, engine torque map x 1.15, downforce (``Czf``,
  ``Czr`` of the map and of the logged lap, the acceleration experiment's ``cla_front``,
  ``cla_rear``) x 1.3;
- ``short-final``: final drive 3.10 -> 3.45, top speed on the rev limiter about 229 km/h;
- ``heavy-rear-high``: chassis 60 kg heavier, its CoG 150 mm further back and 40 mm higher;
- ``brakes``: pad friction 0.45 -> 0.38, rear piston area 2463 -> 3000 mm2, brake bias 60 -> 56 %
  front.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASE = REPO / "data" / "cars" / "f3-ref"
sys.path.insert(0, str(REPO / "src"))

from carparam.comparison.lap import LAP_TIME_TARGET  # noqa: E402
from carparam.comparison.manoeuvres import TARGETS  # noqa: E402


def _sub(text: str, pattern: str, repl, what: str) -> str:
    """``re.sub`` that must change the text (a variant that edits nothing is a broken variant)."""
    new, n = re.subn(pattern, repl, text, flags=re.S | re.M)
    if n == 0:
        raise SystemExit(f"variant edit found nothing to change: {what} ({pattern!r})")
    return new


def _scale_numbers(block: str, factor: float) -> str:
    return re.sub(r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?", lambda m: f"{float(m.group(0)) * factor:.6g}", block)


def _scale_table(xml: str, element: str, factor: float) -> str:
    """Multiply every number of ``<{element}>...</...>`` (``table name="Czf"``, ``torque``) by ``factor``."""
    tag = element.split()[0]
    pattern = rf"(<{element}[^>]*>)(.*?)(</{tag}>)"
    return _sub(xml, pattern, lambda m: m.group(1) + _scale_numbers(m.group(2), factor) + m.group(3), element)


def _tir_scale(folder: Path, key: str, factor: float) -> None:
    for tir in (folder / "tyres").glob("*.tir"):
        text = tir.read_text()
        text = _sub(
            text,
            rf"^({key}\s+=\s+)(\S+)",
            lambda m: m.group(1) + f"{float(m.group(2)) * factor:g}".ljust(len(m.group(2))),
            f"{tir.name} {key}",
        )
        tir.write_text(text)


def grip(folder: Path) -> None:
    for key in ("LMUX", "LMUY"):
        _tir_scale(folder, key, 0.85)


def long_gearing(folder: Path) -> None:
    xml = (folder / "vehicle.xml").read_text()
    xml = _sub(xml, r"<final_drive>3.10</final_drive>", "<final_drive>2.85</final_drive>", "final drive")
    xml = _scale_table(xml, 'torque unit="N.m"', 1.15)
    for table in ("Czf", "Czr"):
        xml = _scale_table(xml, f'table name="{table}"', 1.3)
    (folder / "vehicle.xml").write_text(xml)
    _scale_logged_lap(folder / "logged_lap.csv", ("Czf", "Czr"), 1.3)
    # the acceleration experiment's constant downforce is the map's at the static ride heights: scaled alike
    mapping = folder / "mappings" / "acceleration.toml"
    text = mapping.read_text()
    for key in ("cla_front", "cla_rear"):
        text = _sub(
            text, rf"^({key} = )(\S+)$", lambda m: m.group(1) + f"{float(m.group(2)) * 1.3:.6g}", f"acceleration {key}"
        )
    mapping.write_text(text)


def _scale_logged_lap(path: Path, columns: tuple, factor: float) -> None:
    """The logged lap's measured coefficients scaled as the map's (the lap was driven on the same car)."""
    lines = path.read_text().splitlines()
    head = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    names = lines[head].split(",")
    idx = [names.index(c) for c in columns]
    for i in range(head + 1, len(lines)):
        cells = lines[i].split(",")
        for j in idx:
            cells[j] = f"{float(cells[j]) * factor:.6g}"
        lines[i] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def short_final(folder: Path) -> None:
    xml = (folder / "vehicle.xml").read_text()
    xml = _sub(xml, r"<final_drive>3.10</final_drive>", "<final_drive>3.45</final_drive>", "final drive")
    (folder / "vehicle.xml").write_text(xml)


def heavy_rear_high(folder: Path) -> None:
    xml = (folder / "vehicle.xml").read_text()
    xml = _sub(xml, r"<mass unit=\"kg\">497.0</mass>", '<mass unit="kg">557.0</mass>', "chassis mass")
    xml = _sub(xml, r'<cog unit="mm" x="1720" y="0" z="300"/>', '<cog unit="mm" x="1870" y="0" z="340"/>', "CoG")
    (folder / "vehicle.xml").write_text(xml)


def brakes(folder: Path) -> None:
    xml = (folder / "vehicle.xml").read_text()
    xml = _sub(xml, r'<brake_pad friction="0.45"/>', '<brake_pad friction="0.38"/>', "pad friction")
    xml = _sub(xml, r'piston_area="2463"', 'piston_area="3000"', "rear piston area")
    (folder / "vehicle.xml").write_text(xml)
    toml = (folder / "car.toml").read_text()
    toml = _sub(toml, r"^brake_bias_front = 0.60$", "brake_bias_front = 0.56", "brake bias")
    (folder / "car.toml").write_text(toml)


#: variant name -> edit of a copy of f3-ref's folder
VARIANTS = {
    "grip-15": grip,
    "long-gearing": long_gearing,
    "short-final": short_final,
    "heavy-rear-high": heavy_rear_high,
    "brakes": brakes,
}


def make_variant(name: str, root: Path, *, lap: bool = True) -> Path:
    """A copy of f3-ref (no FMUs) edited by the variant, with its own car id ``f3-ref-<name>``
    (``lap=False``: without its track, so the flow skips the driven lap)."""
    folder = root / f"f3-ref-{name}"
    shutil.copytree(BASE, folder, ignore=shutil.ignore_patterns("fmus"))
    toml = _sub((folder / "car.toml").read_text(), r'^id = "f3-ref"$', f'id = "f3-ref-{name}"', "car id")
    if not lap:
        toml = _sub(toml, r"^track = .*$", "", "[options.reference_lap] track")
    (folder / "car.toml").write_text(toml)
    VARIANTS[name](folder)
    return folder


def _group(metric: str) -> str:
    if metric == "lap_time":
        return "lap_time"
    if metric == "accel_time_trace":
        return "acceleration_trace"
    if metric.startswith("accel_time"):
        return "acceleration"
    return "braking" if metric.startswith("braking") else "cornering"


def consistency_rows(parameters_json: Path) -> list[tuple]:
    """(metric, reference, model, error, target, met) of one run's consistency stage (scalar metrics)."""
    stages = json.loads(parameters_json.read_text())["stages"]
    cons = stages.get("consistency")
    if not cons:
        return [("consistency", None, None, None, None, "not run")]
    rows = []
    for key, entry in cons.items():
        if not isinstance(entry, dict) or not key.endswith("_reference"):
            continue
        metric = key[: -len("_reference")]
        ref, model = entry.get("value"), cons[f"{metric}_model"].get("value")
        err = cons[f"{metric}_rel_error"].get("value")
        if isinstance(ref, list):  # per-sector lists: the lap time stands for them
            continue
        target = {**TARGETS, "lap_time": LAP_TIME_TARGET}[_group(metric)]
        met = "skipped" if err is None else ("yes" if abs(err) <= target else "NO")
        rows.append((metric, ref, model, err, target, met))
    return rows


def run_car(folder: Path, out: Path, *, build: bool) -> tuple[int, Path]:
    """Build (optionally) and run the full flow on a car folder; (exit status, its parameters.json)."""
    py = sys.executable
    if build:
        subprocess.run([py, "-m", "refcar.build", "--car", str(folder)], cwd=REPO, check=True)
    rc = subprocess.run([py, "-m", "flows.full_car", "--car", str(folder), "--out", str(out)], cwd=REPO).returncode
    car_id = re.search(r'^id = "([^"]+)"', (folder / "car.toml").read_text(), flags=re.M)
    return rc, out / (car_id.group(1) if car_id else folder.name) / "parameters.json"


def _fmt(x, unit_scale: float = 1.0, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x * unit_scale:.{digits}f}"


def print_table(results: dict) -> None:
    print("| car | metric | reference | model | error | target | met |")
    print("|---|---|---|---|---|---|---|")
    for car, (_rc, rows) in results.items():
        for metric, ref, model, err, target, met in rows:
            print(
                f"| {car} | {metric} | {_fmt(ref)} | {_fmt(model)} | {_fmt(err, 100, 2)} % "
                f"| {_fmt(target, 100, 0)} % | {met} |"
            )
    print()
    for car, (rc, _) in results.items():
        print(f"{car}: flow exit status {rc}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", choices=sorted(VARIANTS), help="repeatable; default all")
    ap.add_argument("--car", action="append", default=[], help="also run this car folder as it is (repeatable)")
    ap.add_argument("--keep", help="build the variants and write the runs here instead of a temporary folder")
    ap.add_argument("--table-only", action="store_true", help="only print the table of the runs under --keep/out")
    ap.add_argument("--no-lap", action="store_true", help="the variants without their track: no driven lap")
    args = ap.parse_args(argv)
    if args.table_only:
        if not args.keep:
            ap.error("--table-only reads the runs of --keep DIR")
        runs = sorted((Path(args.keep) / "out").glob("*/parameters.json"))
        print_table({pj.parent.name: (None, consistency_rows(pj)) for pj in runs})
        return 0
    with tempfile.TemporaryDirectory(prefix="carparam-variants-") as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        results = {}
        for car in args.car:
            rc, pj = run_car(REPO / car, root / "out", build=False)
            results[Path(car).name] = (rc, consistency_rows(pj) if pj.is_file() else [])
        for name in args.variant or list(VARIANTS):
            folder = make_variant(name, root / "cars", lap=not args.no_lap)
            rc, pj = run_car(folder, root / "out", build=True)
            results[folder.name] = (rc, consistency_rows(pj) if pj.is_file() else [])
        print_table(results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
