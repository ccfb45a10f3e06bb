"""Build the reference car's FMUs (only those whose sources or XML-derived start values changed).

    python -m refcar.build [--car data/cars/f3-ref] [--force] [--only static]
    python -m refcar.build --rename tests/resources/own_cars/dymola/fmu_renames.toml --out DIR


Each FMU is built from ``src/refcar/fmus/<model>/`` with start values taken from the car's vehicle
XML and .tir files through the experiment's mapping file, into the path that ``car.toml`` names.
Beside each FMU goes its build record (``<fmu>.build.json``, :mod:`carparam.runs.stale`), written
even when the build is skipped, so that ``carparam check`` and the flow can say which FMU is stale:
the sha256 of every ``src/refcar`` source, of the experiment's mapping and of the .tir files, and of
the vehicle XML and car.toml only what the FMU bakes in: the vehicle values and groups and the
``[options.*]`` tables its build hook read (:func:`baked_reads`). A value the experiment's mapping
sets at run time (``[parameters]`` ``source = "vehicle:..."``, as for a user's FMU) is not baked
in: an edit of it needs no rebuild (the stages that run the FMU key and set it).

``--rename FILE --out DIR`` builds the same FMUs with their variables named as a rename table says
(``[static] total_mass = "vehicle.m_total"``, one table per experiment, the model's own name ->
the FMU's; ``refcar.fmubuild.rename_variables``) into ``DIR/<experiment>.fmu``: the car's FMUs as
another tool would export them (a user car's FMUs), physics and start values unchanged, without
build records or extra kinds.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from carparam.errors import CarparamError
from carparam.fmu.mapping import read_experiment_mapping
from carparam.io.car import load_car
from carparam.io.sources import make_resolver
from carparam.runs.stale import group_digest, record_path, record_value, stale_fmu_warnings, write_build_record
from carparam.tyre import read_tir
from refcar.fmubuild import BuildError, build_fmu, kind_path

FMUS_DIR = Path(__file__).resolve().parent / "fmus"

#: Options a stage sets per run rather than from car.toml (the acceleration stage runs its experiment
#: rolling, ``standing_start = 0``, and with ``[options.acceleration] standing_start = true`` once more
#: from standstill, 1): the build bakes in the first run's value, so that the FMU run as it is
#: (its defaults) is the rolling run.
PER_RUN_OPTIONS: dict[str, dict[str, float]] = {"acceleration": {"standing_start": 0.0}}

# experiment name in car.toml -> model folder, and a hook giving (start values, generated sources)
#: ``hook(car, vehicle, tyres) -> (start values, generated sources)``; a hook reads the car's values
#: through ``vehicle`` (``vehicle[name]``, ``vehicle.group(name)``) and ``car.stage_options(name)``
#: only, never the XML file itself: what it reads that way is what the build record holds (:func:`baked_reads`)
BuildHook = Callable[[Any, Any, Any], tuple[dict, dict]]

EXPERIMENTS: dict[str, tuple[str, BuildHook | None]] = {
    "static": ("static", None),
}


def register(name: str, model: str, hook: BuildHook | None = None) -> None:
    """Register an experiment FMU: ``hook(car, vehicle, tyres) -> (start_values, generated_sources)``."""
    EXPERIMENTS[name] = (model, hook)


def _load_optional_hooks():
    for mod in ("refcar.experiments", "refcar.suspension", "refcar.aeromap", "refcar.vehicle"):
        try:
            m = __import__(mod, fromlist=["register_experiments"])
        except ImportError:
            continue
        if hasattr(m, "register_experiments"):
            m.register_experiments(register)


#: The kinds built beside each FMU that car.toml names (``fmus/static.fmu`` -> ``fmus/static_me2.fmu``, ...),
#: so that an experiment switches kind by its file name in car.toml alone.
EXTRA_KINDS = ("cs2", "me2", "cs3", "me3")


def build_car_fmus(
    car_dir: str | Path,
    *,
    force: bool = False,
    only: list[str] | None = None,
    kinds: tuple[str, ...] | None = EXTRA_KINDS,
    renames: dict[str, dict[str, str]] | None = None,
    out_dir: str | Path | None = None,
) -> dict[str, Path]:
    """Build every registered experiment FMU named in the car's ``car.toml``; return name -> path.

    The FMU's kind comes from its file name (``static_me3.fmu``: FMI 3.0 model exchange; no suffix:
    FMI 2.0 co-simulation). Beside it, the same experiment is built as every kind in ``kinds``
    (``None`` or ``()``: none), at :func:`refcar.fmubuild.kind_path` of the named path.

    ``out_dir``: build into ``out_dir/<experiment>.fmu`` instead, as the named kind only and without
    build records, with the variables of each experiment renamed by ``renames[experiment]``.
    """
    _load_optional_hooks()
    car = load_car(car_dir)
    vehicle = car.read_vehicle()
    tyre_files = [vehicle.resolve_path(vehicle[f"{axle}.tyre_file"]) for axle in ("front", "rear")]
    tyres = {axle: read_tir(path) for axle, path in zip(("front", "rear"), tyre_files)}
    sources = _source_files()
    unknown = sorted(set(renames or {}) - set(car.experiments))
    if unknown:
        raise BuildError(f"renames for {unknown}: not experiments of {car.folder}; expected {sorted(car.experiments)}")
    built = {}
    for name, exp in car.experiments.items():
        if name not in EXPERIMENTS or "fmu" not in exp or (only and name not in only):
            continue
        if not force and out_dir is None and _fresh(car, name, exp, kinds):
            built[name] = Path(exp["fmu"])  # its record says what it baked in is the car's now
            continue
        model, hook = EXPERIMENTS[name]
        mapping = read_experiment_mapping(exp["mapping"])
        options = car.stage_options(name) | PER_RUN_OPTIONS.get(name, {})
        resolve = make_resolver(vehicle, tyres, options, mapping.path)
        # stage-result sources (static:total_mass) are set when the stage runs; the build bakes in the hook's value
        build_time = replace(mapping, parameters={k: p for k, p in mapping.parameters.items() if not p.is_stage_result})
        start_values = {k: v for k, v in build_time.start_values(resolve).items()}
        generated: dict[str, str] = {}
        reads = BakedReads()
        if hook is not None:
            extra_start, generated, reads = baked_reads(hook, car, vehicle, tyres, mapping, probe=out_dir is None)
            start_values.update(extra_start)
        if out_dir is not None:
            target = Path(out_dir) / f"{name}.fmu"
            rename = (renames or {}).get(name)
            built[name] = build_fmu(FMUS_DIR / model, target, start_values, generated, force=force, renames=rename)
            continue
        built[name] = build_fmu(FMUS_DIR / model, exp["fmu"], start_values, generated, force=force)
        record = partial(
            write_build_record,
            car_id=car.id,
            car_folder=car.folder,
            inputs=[exp["mapping"], *tyre_files],
            sources=sources,
            baked=reads.record(vehicle, car),
        )
        record(built[name])
        for kind in kinds or ():
            extra = kind_path(exp["fmu"], kind)
            if extra != Path(exp["fmu"]):
                record(build_fmu(FMUS_DIR / model, extra, start_values, generated, force=force, kind=kind))
    return built


def _fresh(car, name: str, exp: dict, kinds) -> bool:
    """Whether the experiment's FMU and each kind built beside it have a fresh build record of this car."""
    paths = {Path(exp["fmu"]), *(kind_path(exp["fmu"], k) for k in kinds or ())}
    if not all(p.is_file() and record_path(p).is_file() for p in paths):
        return False
    entries = {f"{name} {p.name}": {"fmu": p, "mapping": exp["mapping"]} for p in paths}
    return not stale_fmu_warnings(car.folder, car.id, entries)


@dataclass
class BakedReads:
    """What a build hook read of the car: vehicle parameters and groups, ``[options.<stage>]`` tables."""

    parameters: set[str] = field(default_factory=set)
    groups: set[str] = field(default_factory=set)
    options: set[str] = field(default_factory=set)

    def record(self, vehicle, car) -> dict:
        """The ``baked`` part of the build record (:func:`carparam.runs.stale.write_build_record`)."""
        return {
            "vehicle_xml": os.path.relpath(Path(car.vehicle_xml).resolve(), Path(car.folder).resolve()),
            "parameters": {n: record_value(vehicle.get(n)) for n in sorted(self.parameters)},
            "groups": {g: group_digest(vehicle, g) for g in sorted(self.groups)},
            "options": {o: record_value(car.stage_options(o)) for o in sorted(self.options)},
        }


class _VehicleReads:
    """The car's vehicle as a build hook reads it: every parameter and group read is noted.

    Parameters in ``shifted`` read as a slightly different number (:func:`_shifted`): the probe of
    :func:`baked_reads` for whether the hook's output depends on them.
    """

    def __init__(self, vehicle, reads: BakedReads, shifted: frozenset = frozenset()):
        self._vehicle, self._reads, self._shifted = vehicle, reads, shifted

    def __getitem__(self, name: str):
        self._reads.parameters.add(name)
        value = self._vehicle[name]
        return _shifted(value) if name in self._shifted else value

    def get(self, name: str, default=None):
        self._reads.parameters.add(name)
        value = self._vehicle.get(name, default)
        return _shifted(value) if name in self._shifted else value

    def group(self, name: str):
        self._reads.groups.add(name)
        return self._vehicle.group(name)

    def __getattr__(self, name: str):
        return getattr(self._vehicle, name)


class _CarReads:
    """The car as a build hook reads it: every ``[options.<stage>]`` table read is noted."""

    def __init__(self, car, reads: BakedReads):
        self._car, self._reads = car, reads

    def stage_options(self, name: str) -> dict:
        self._reads.options.add(name)
        return self._car.stage_options(name)

    def __getattr__(self, name: str):
        return getattr(self._car, name)


def _shifted(value):
    """``value`` moved by 0.1 % and 1e-3 (numbers and numeric arrays; anything else as it is)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.ndarray, list, tuple)):
        return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return value
    moved = arr * 1.001 + 1e-3
    return float(moved) if arr.ndim == 0 else moved


def _run_time_variables(mapping) -> set[str]:
    """FMU variables (arrays by their base name) that the mapping's ``[parameters]`` set at run time."""
    return {re.sub(r"\[.*$", "", p.array or var) for var, p in mapping.parameters.items()}


def _baked_output(start: dict, generated: dict, run_time: set[str]) -> str:
    """What a hook's output bakes into the FMU: its start values less those set at run time, its sources."""
    kept = {k: record_value(v) for k, v in start.items() if re.sub(r"\[.*$", "", k) not in run_time}
    return json.dumps([kept, generated], sort_keys=True)


def baked_reads(hook: BuildHook, car, vehicle, tyres, mapping, *, probe: bool = True) -> tuple[dict, dict, BakedReads]:
    """Run a build hook; return its start values, its generated sources and what of the car it baked in.

    A vehicle parameter the hook read counts as baked in unless the experiment's mapping sets it at
    run time (a ``vehicle:`` source of ``[parameters]``) and the hook's output less the variables
    the mapping sets does not change when the parameter reads another value: the hook is run once
    more with all such parameters moved (:func:`_shifted`: 0.1 % and 1e-3, so a zero crosses the
    test ``> 0``), and where the output moves, once per parameter with those found free before
    moved too (a free set moves together: ``a > 0 and b > 0`` keeps one of ``a``, ``b``). The
    groups and options tables it read count as baked in. ``probe=False``: no such
    runs (a build without a record).
    """
    reads = BakedReads()
    start, generated = hook(_CarReads(car, reads), _VehicleReads(vehicle, reads), tyres)
    run_time = _run_time_variables(mapping)
    reference = _baked_output(start, generated, run_time)
    set_at_run_time = {p.key for p in mapping.parameters.values() if p.kind == "vehicle"}

    def unchanged(names: frozenset) -> bool:
        try:
            s, g = hook(car, _VehicleReads(vehicle, BakedReads(), names), tyres)
        except Exception:  # a value the hook refuses once moved: it decides something baked in
            return False
        return _baked_output(s, g, run_time) == reference

    moved = sorted(reads.parameters & set_at_run_time) if probe else []
    if moved and unchanged(frozenset(moved)):
        reads.parameters -= set(moved)
    elif len(moved) > 1:
        free: frozenset = frozenset()
        for name in moved:  # one at a time, each with those found free before: they move together
            if unchanged(free | {name}):
                free |= {name}
        reads.parameters -= free
    return start, generated, reads


def _source_files() -> list[Path]:
    """Every source of ``src/refcar`` a build may read: C, headers, model descriptions, Python hooks."""
    root = Path(__file__).resolve().parent
    return sorted(
        p
        for p in root.rglob("*")
        if p.is_file() and p.suffix in (".c", ".h", ".toml", ".py") and "__pycache__" not in p.parts
    )


def read_renames(path: str | Path) -> dict[str, dict[str, str]]:
    """A rename table: ``{experiment: {model's own variable name: the FMU's name}}``."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise BuildError(f"{path}: cannot read the rename table: {exc}") from None
    for exp, table in doc.items():
        if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
            raise BuildError(f'{path} [{exp}]: expected a table of own name = "FMU name" strings')
    return doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--car", action="append", help="car folder (repeatable; default: data/cars/f3-ref)")
    ap.add_argument("--force", action="store_true", help="rebuild even if up to date")
    ap.add_argument("--only", action="append", default=None, help="only this experiment's FMU (repeatable)")
    ap.add_argument("--rename", type=Path, help="rename table (TOML, one table per experiment); needs --out")
    ap.add_argument("--out", type=Path, help="build the FMUs into this folder, renamed by --rename")
    args = ap.parse_args(argv)
    if (args.rename is None) != (args.out is None):
        ap.error("--rename and --out go together")
    for car in args.car or ["data/cars/f3-ref"]:
        try:
            renames = read_renames(args.rename) if args.rename else None
            built = build_car_fmus(car, force=args.force, only=args.only, renames=renames, out_dir=args.out)
        except (CarparamError, BuildError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        for name, path in built.items():
            print(f"{car}: {name}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
