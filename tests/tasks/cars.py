"""Small car folders for the task tests: the reference car's vehicle XML and tyres, chosen experiments."""

from __future__ import annotations

import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
REFERENCE = REPO / "data" / "cars" / "f3-ref"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, (str, Path)):
        return json.dumps(str(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def write_car(
    folder: Path,
    experiments: dict,
    options: dict | None = None,
    *,
    car_id: str = "test-car",
    vehicle_xml: Path = REFERENCE / "vehicle.xml",
    vehicle_mapping: Path = REFERENCE / "mappings" / "vehicle.toml",
) -> Path:
    """A car folder whose car.toml names the given experiments (absolute paths) and options tables."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    # the files named by absolute path live outside the car folder: declare their folders as allowed roots
    named = [Path(vehicle_xml), Path(vehicle_mapping)] + [
        Path(v)
        for e in experiments.values()
        for v in e.values()
        if isinstance(v, (str, Path)) and Path(v).is_absolute()
    ]
    roots = sorted({str(REPO)} | {str(p.parent) for p in named if not p.resolve().is_relative_to(REPO)})
    lines = [
        "[car]",
        f"id = {_toml_value(car_id)}",
        f"vehicle_xml = {_toml_value(vehicle_xml)}",
        f"vehicle_mapping = {_toml_value(vehicle_mapping)}",
        f"allowed_roots = {_toml_value(roots)}",
        "",
    ]
    for name, entry in experiments.items():
        lines += [f"[experiments.{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in entry.items()] + [""]
    for stage, table in (options or {}).items():
        lines += [f"[options.{stage}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()] + [""]
    (folder / "car.toml").write_text("\n".join(lines))
    return folder
