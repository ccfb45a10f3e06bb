"""Stale reference FMUs: an FMU built from an older version of the car's files than those on disk.

The reference car's FMUs are built from the C and Python sources of ``src/refcar`` with some of the
car's values baked in as start values and tables (what the build derives from its vehicle XML,
``.tir`` files and ``[options.*]`` tables); the values an experiment mapping sets at run time
(``[parameters]``) are not baked in. The build (``python -m refcar.build``) writes beside each FMU a
**build record**, ``<fmu>.build.json``::

    {"fmu_sha256": "<sha256 of the .fmu built>",
     "builds": {"<car id>": {"inputs":  {"<path relative to the car folder>": "<sha256>", ...},
                             "baked": {"vehicle_xml": "<its path relative to the car folder>",
                                       "parameters": {"<canonical name>": <SI value>, ...},
                                       "groups": {"<[groups] name>": "<sha256 of its canonical XML>"},
                                       "options": {"<stage>": {<its [options.<stage>] table>}}},
                             "sources": {"<path relative to src/refcar>": "<sha256>", ...},
                             "rebuild": "<the command that rebuilds it, less --car FOLDER>",
                             "rebuild_module": "<the Python module that does, run with -m>"}}}

one entry per car that built it (cars may share an FMU). ``inputs`` are files baked in whole (the
experiment's mapping, the .tir files); ``baked`` the vehicle values, groups and options tables the
build read, as the stages' cache keys hold them (:func:`carparam.stage.vehicle_key_values`): an
edit of a value the FMU does not bake in (a brake pad's friction, which the vehicle-dynamics
mapping sets at run time) leaves it fresh. :func:`stale_fmu_warnings` compares each recorded
file's sha256 and each baked value with the car now, and names the FMU, what changed and the
command. An FMU without a record (a user's own FMU) is not checked. carparam does not import
refcar: the record is the whole contract (written with :func:`write_build_record`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

from carparam.io.car import sha256_file

__all__ = [
    "RECORD_SUFFIX",
    "group_digest",
    "record_value",
    "record_path",
    "write_build_record",
    "stale_fmu_warnings",
    "refcar_root",
    "rebuild_stale_fmus",
]

RECORD_SUFFIX = ".build.json"
#: changed files named in a warning at most (the rest counted)
_SHOWN = 4


def record_path(fmu: str | os.PathLike) -> Path:
    """The build record of an FMU: ``<fmu>.build.json`` beside it."""
    fmu = Path(fmu)
    return fmu.with_name(fmu.name + RECORD_SUFFIX)


def refcar_root() -> Path:
    """``src/refcar`` of this checkout (beside ``src/carparam``), where the reference FMUs' sources are."""
    return Path(__file__).resolve().parents[2] / "refcar"


def record_value(value):
    """A value as exact JSON data (numbers as floats, arrays as nested lists, tables item by item)."""
    if value is None or isinstance(value, (str, bool)):
        return value
    if isinstance(value, dict):
        return {str(k): record_value(v) for k, v in value.items()}
    import numpy as np

    arr = np.asarray(value, dtype=float) if not isinstance(value, (list, tuple)) else None
    if arr is not None:
        return float(arr) if arr.ndim == 0 else arr.tolist()
    return [record_value(v) for v in value]


def group_digest(vehicle, name: str) -> str | None:
    """sha256 of a vehicle group's canonical XML (:func:`carparam.io.vehicle.group_text`); None: absent."""
    import hashlib

    from carparam.io.vehicle import group_text

    text = group_text(vehicle, name)
    return None if text is None else hashlib.sha256(text.encode()).hexdigest()


def write_build_record(
    fmu: str | os.PathLike,
    *,
    car_id: str,
    car_folder: str | os.PathLike,
    inputs: Iterable[str | os.PathLike],
    sources: Iterable[str | os.PathLike],
    baked: dict | None = None,
    rebuild: str = ".venv/bin/python -m refcar.build",
    rebuild_module: str = "refcar.build",
) -> Path:
    """Record, beside ``fmu``, what of car ``car_id`` and of ``src/refcar`` it was built from.

    ``inputs``: the car's files baked in whole; ``baked``: the vehicle values, groups and options
    tables baked in (the record's ``baked`` entry, see the module docstring). Entries of other cars
    are kept while the FMU's content is the one they recorded (a rebuild to other bytes drops them).
    ``rebuild`` is the command, given ``--car <car folder>`` when shown. Written atomically.
    """
    from carparam.io.atomic import atomic_path

    fmu, car_folder, root = Path(fmu), Path(car_folder).resolve(), refcar_root()
    target = record_path(fmu)
    sha = sha256_file(fmu)
    record = _read(target)
    if record is None or record.get("fmu_sha256") != sha:
        record = {"fmu_sha256": sha, "builds": {}}
    record["builds"][car_id] = {
        "inputs": {
            os.path.relpath(Path(p).resolve(), car_folder): sha256_file(p) for p in sorted(set(map(str, inputs)))
        },
        "sources": {
            Path(p).resolve().relative_to(root).as_posix(): sha256_file(p) for p in sorted(set(map(str, sources)))
        },
        "rebuild": rebuild,
        "rebuild_module": rebuild_module,
    }
    if baked is not None:
        record["builds"][car_id]["baked"] = baked
    with atomic_path(target) as tmp:
        Path(tmp).write_text(json.dumps(record, indent=1, sort_keys=True))
    return target


def _read(path: Path) -> dict | None:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("builds"), dict) else None


def _baked_changes(car_folder, baked: dict, car_now: list) -> list[str]:
    """What of a record's ``baked`` entry the car now differs in: ``["<xml> (name, <group>)", "<car.toml> [options.x]"]``.

    ``car_now``: ``[car, vehicle]`` once read (filled on the first call; ``[error, None]`` when the
    car cannot be read).
    """
    from carparam.errors import CarparamError
    from carparam.io.car import load_car

    if not car_now:
        try:
            car = load_car(Path(car_folder).resolve())
            car_now.extend([car, car.read_vehicle()])
        except CarparamError as exc:
            car_now.extend([exc, None])
    car, vehicle = car_now
    xml = Path(car_folder) / baked.get("vehicle_xml", "vehicle.xml")
    if vehicle is None:
        return [f"{xml} (the car cannot be read: {car})"]
    names = [n for n, v in baked.get("parameters", {}).items() if record_value(vehicle.get(n)) != v]
    names += [f"<{g}>" for g, d in baked.get("groups", {}).items() if group_digest(vehicle, g) != d]
    out = [f"{xml} ({', '.join(names)})"] if names else []
    toml = Path(car_folder) / "car.toml"
    out += [
        f"{toml} [options.{o}]" for o, t in baked.get("options", {}).items() if record_value(car.stage_options(o)) != t
    ]
    return out


def stale_fmu_warnings(car_folder: str | os.PathLike, car_id: str, experiments: dict) -> dict[str, str]:
    """Experiment -> why its reference FMU is stale and how to rebuild it (fresh ones are left out).

    Parameters
    ----------
    car_folder : path
        The car folder (the record's input paths are relative to it).
    car_id : str
        The car's id (its entry in the record).
    experiments : dict
        ``car.toml`` experiments: name -> ``{"fmu": path, ...}`` (entries without an FMU are skipped).
    """
    folder, root = Path(car_folder).resolve(), refcar_root()
    hashes: dict[Path, str | None] = {}  # one hash per file per call: FMUs share the XML and the sources

    def changed(base: Path, files: dict) -> list[str]:
        out = []
        for rel, sha in files.items():
            p = (base / rel).resolve()
            if p not in hashes:
                hashes[p] = sha256_file(p) if p.is_file() else None
            if hashes[p] != sha:
                out.append(rel if hashes[p] is not None else f"{rel} (gone)")
        return out

    car_now: list = []  # the car as it is now, read once, where a record holds baked values
    found = {}
    for name, entry in experiments.items():
        fmu = entry.get("fmu")
        if fmu is None or not Path(fmu).is_file() or not record_path(fmu).is_file():
            continue
        record = _read(record_path(fmu)) or {"builds": {}}
        build = record["builds"].get(car_id)
        command = next((b.get("rebuild") for b in record["builds"].values()), ".venv/bin/python -m refcar.build")
        rebuild = f"{command} --car {car_folder} (or make fmus CAR={car_folder})"
        if record.get("fmu_sha256") != sha256_file(fmu) or build is None:
            found[name] = (
                f"{fmu}: reference FMU not built for car {car_id} as it is now (the FMU was replaced or "
                f"built for another car); rebuild it: {rebuild}"
            )
            continue
        diff = [f"{Path(car_folder) / r}" for r in changed(folder, build.get("inputs", {}))]
        if "baked" in build:
            diff += _baked_changes(car_folder, build["baked"], car_now)
            mapping = entry.get("mapping")
            if mapping is not None and os.path.relpath(Path(mapping).resolve(), folder) not in build["inputs"]:
                diff.append(f"{mapping} (it was built with another mapping)")
        if root.is_dir():
            diff += [f"src/refcar/{r}" for r in changed(root, build.get("sources", {}))]
        if diff:
            more = f" and {len(diff) - _SHOWN} more" if len(diff) > _SHOWN else ""
            found[name] = (
                f"{fmu}: stale reference FMU: built from another version of {', '.join(diff[:_SHOWN])}{more}; "
                f"the run would use the old start values or model. Rebuild it: {rebuild}; only the FMUs "
                "whose start values or sources changed are compiled again"
            )
    return found


def rebuild_stale_fmus(car_folder: str | os.PathLike, car_id: str, experiments: dict, *, say=print) -> list[str]:
    """Rebuild the car's stale reference FMUs with the command their build records name; the experiments rebuilt.

    Runs ``python -m <rebuild_module> --car <car_folder> --only <experiment> ...`` once for the stale
    experiments (it compiles only the FMUs whose start values or sources changed, and rewrites their
    records), then checks again.

    Raises
    ------
    carparam.errors.StageError
        The rebuild failed (its output's last lines), or an FMU is still stale after it.
    """
    import subprocess
    import sys

    from carparam.errors import StageError

    stale = stale_fmu_warnings(car_folder, car_id, experiments)
    if not stale:
        return []
    modules = set()
    for name in stale:
        record = _read(record_path(experiments[name]["fmu"])) or {"builds": {}}
        modules |= {b.get("rebuild_module", "refcar.build") for b in record["builds"].values()} or {"refcar.build"}
    for message in stale.values():
        say(f"{message}: rebuilding it now")
    for module in sorted(modules):
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                module,
                "--car",
                str(car_folder),
                *(a for n in sorted(stale) for a in ("--only", n)),
            ],
            capture_output=True,
            text=True,
            timeout=1800,
        )
        if proc.returncode != 0:
            tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-5:])
            raise StageError(
                f"rebuilding the stale reference FMUs of {car_folder} with python -m {module} failed "
                f"(exit status {proc.returncode}): {tail}"
            )
    left = stale_fmu_warnings(car_folder, car_id, experiments)
    if left:
        raise StageError("still stale after the rebuild: " + "; ".join(left.values()))
    return sorted(stale)
