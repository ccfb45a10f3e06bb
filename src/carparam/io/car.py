"""A car folder: which files make the car (``car.toml``), and the run options of every stage.

::

    data/cars/<id>/
        car.toml            # this file's schema: [car], [experiments.<name>], [options.<stage>]
        vehicle.xml         # the vehicle parameters file (any layout, via the vehicle mapping)
        mappings/*.toml     # vehicle mapping and one mapping per experiment FMU
        tyres/*.tir

``car.toml`` is read strictly (``docs/car-toml.md``): an unknown table or key, an experiment no
stage runs (:func:`known_experiments`), an option table of no stage (:func:`known_option_tables`), a car id
that is not ``^[a-z0-9][a-z0-9_-]*$`` or an input path that resolves outside the car folder and
the ``[car] allowed_roots`` it declares is one :class:`~carparam.errors.InputFileError` naming the
file, the key, the value seen and what was expected (with the closest valid names).
"""

from __future__ import annotations

import difflib
import hashlib
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from carparam.errors import InputFileError
from carparam.io.tomlfile import read_toml

__all__ = [
    "CarConfig",
    "ExperimentSpec",
    "EXPERIMENTS",
    "OPTION_TABLES",
    "CAR_ID_PATTERN",
    "load_car",
    "register_experiment",
    "register_option_table",
    "known_experiments",
    "known_option_tables",
    "resolve_inside",
    "closest",
    "file_record",
    "sha256_file",
]

#: What a car id must look like (it names the output folder ``<out>/<id>``).
CAR_ID_PATTERN = re.compile(r"^[a-z0-9][a-z0-9_-]*$")


def sha256_file(path: str | os.PathLike) -> str:
    """sha256 of a file's content (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_record(path: str | os.PathLike) -> dict:
    """A small JSON-able record of an input file: absolute path and content sha256."""
    p = Path(path).resolve()
    if not p.is_file():
        raise InputFileError("file not found", p)
    return {"path": str(p), "sha256": sha256_file(p)}


def closest(word: str, choices) -> str:
    """``"; closest: a, b"`` for the valid names nearest ``word`` (empty when none is near)."""
    near = difflib.get_close_matches(str(word), sorted(map(str, choices)), n=3, cutoff=0.6)
    return f"; closest: {', '.join(near)}" if near else ""


@dataclass(frozen=True)
class ExperimentSpec:
    """Keys an ``[experiments.<name>]`` table may hold.

    Attributes
    ----------
    name : str
        Experiment name, e.g. ``"static"``.
    required : tuple of str
        Keys that must be present.
    one_of : tuple of str
        Exactly one of these must be present (e.g. ``("fmu", "csv")``); empty: no such rule.
    optional : tuple of str
        Further keys allowed.
    paths : tuple of str
        Keys whose value is a path (relative to the car folder), resolved and checked to stay
        inside the car folder or an allowed root.
    """

    name: str
    required: tuple[str, ...] = ("mapping",)
    one_of: tuple[str, ...] = ("fmu",)
    optional: tuple[str, ...] = ()
    paths: tuple[str, ...] = ("fmu", "mapping", "csv", "logged_lap")

    @property
    def keys(self) -> tuple[str, ...]:
        return self.required + self.one_of + self.optional


#: Experiments and options tables known besides those of the registry's stages (an extension's, a
#: test's): :func:`register_experiment`, :func:`register_option_table`.
EXPERIMENTS: dict[str, ExperimentSpec] = {}
OPTION_TABLES: set[str] = set()


def register_experiment(spec: ExperimentSpec) -> ExperimentSpec:
    """Make an experiment known to :func:`load_car` that no stage of the registry declares."""
    EXPERIMENTS[spec.name] = spec
    return spec


def register_option_table(name: str) -> str:
    """Make ``[options.<name>]`` known to :func:`load_car` where no stage of the registry reads it."""
    OPTION_TABLES.add(name)
    return name


def known_experiments() -> dict[str, ExperimentSpec]:
    """Every experiment car.toml may hold: those the stages declare (:mod:`carparam.registry`), and extensions'."""
    from carparam.registry import experiment_specs

    return experiment_specs() | EXPERIMENTS


def known_option_tables() -> set[str]:
    """Every ``[options.<name>]`` car.toml may hold: one per stage of the registry, and extensions'."""
    from carparam.registry import option_tables

    return set(option_tables()) | OPTION_TABLES


#: Tables and keys of car.toml (``experiments``/``options`` are checked against the registries).
TOP_TABLES = ("car", "experiments", "options", "vehicle_overrides", "retention")
CAR_KEYS = ("id", "name", "vehicle_xml", "vehicle_mapping", "allowed_roots")


def resolve_inside(relative, base: Path, roots, *, what: str, file) -> Path:
    """Resolve ``relative`` against ``base`` and refuse it unless it lies inside one of ``roots``.

    Symlinks are followed first, so a link that leaves the car folder is refused too.

    Parameters
    ----------
    relative : str or os.PathLike
        The path as written in the input file.
    base : pathlib.Path
        Folder it is relative to.
    roots : iterable of pathlib.Path
        Resolved folders the path may lie in (the car folder and its allowed roots).
    what : str
        The field, for the message (e.g. ``"[experiments.static] fmu"``).
    file : path
        The file that names the path, for the message.

    Raises
    ------
    InputFileError
        Not a string, a symlink loop, or outside every root.
    """
    if not isinstance(relative, (str, os.PathLike)) or not str(relative).strip():
        raise InputFileError(f"{what} = {relative!r}; expected a non-empty path string", file)
    try:
        path = (base / relative).resolve(strict=False)
    except (RuntimeError, OSError) as exc:  # symlink loop (RuntimeError before Python 3.13)
        raise InputFileError(
            f"{what} = {str(relative)!r} cannot be resolved ({type(exc).__name__}: a symlink "
            "loop?); expected a path to a file",
            file,
        ) from None
    roots = [Path(r) for r in roots]
    if not any(path == r or path.is_relative_to(r) for r in roots):
        raise InputFileError(
            f"{what} = {str(relative)!r} resolves to {path}, outside the car folder and its allowed roots "
            f"({', '.join(str(r) for r in roots)}); expected a path inside them (declare another folder in "
            "[car] allowed_roots of car.toml)",
            file,
        )
    return path


@dataclass(frozen=True)
class CarConfig:
    """A parsed ``car.toml`` with every path resolved against the car folder.

    ``allowed_roots`` are the resolved folders input paths may lie in: the car folder first, then
    the ``[car] allowed_roots`` of car.toml.
    """

    folder: Path
    id: str
    name: str
    vehicle_xml: Path
    vehicle_mapping: Path
    experiments: dict = field(default_factory=dict)  # name -> {"fmu": Path, "mapping": Path}
    options: dict = field(default_factory=dict)  # stage -> dict
    vehicle_overrides: dict = field(default_factory=dict)  # canonical parameter -> SI value
    allowed_roots: tuple = ()  # resolved folders, car folder first
    keep_runs: int | None = None  # [retention] keep_runs: archived runs `carparam gc` keeps

    def read_vehicle(self):
        """The car's vehicle parameters (XML through its mapping, with this car's overrides)."""
        from carparam.io.vehicle import read_vehicle

        return read_vehicle(
            self.vehicle_xml,
            self.vehicle_mapping,
            self.vehicle_overrides,
            allowed_roots=self.allowed_roots or (self.folder,),
        )

    def experiment(self, name: str) -> dict:
        try:
            return self.experiments[name]
        except KeyError:
            raise InputFileError(
                f"[experiments.{name}] missing; the {name} stage needs an FMU and a mapping", self.folder / "car.toml"
            ) from None

    def stage_options(self, stage: str) -> dict:
        return dict(self.options.get(stage, {}))


def _table(doc: dict, key: str, path: Path) -> dict:
    value = doc.get(key, {})
    if not isinstance(value, dict):
        raise InputFileError(f"{key} = {value!r}; expected a table [{key}]", path)
    return value


def _car_table(doc: dict, path: Path) -> dict:
    """The ``[car]`` table, checked."""
    car = _table(doc, "car", path)
    for key in car:
        if key not in CAR_KEYS:
            raise InputFileError(
                f"[car] unknown key {key!r}{closest(key, CAR_KEYS)}; expected some of {', '.join(CAR_KEYS)}", path
            )
    for key in ("id", "vehicle_xml", "vehicle_mapping"):
        if not isinstance(car.get(key), str):
            raise InputFileError(f"[car] {key} missing; expected a string", path)
    if "name" in car and not isinstance(car["name"], str):
        raise InputFileError(f"[car] name = {car['name']!r}; expected a string", path)
    if not CAR_ID_PATTERN.match(car["id"]):
        raise InputFileError(
            f"[car] id = {car['id']!r}; expected lower-case letters, digits, '_' and '-', "
            f"starting with a letter or digit ({CAR_ID_PATTERN.pattern}): it names the "
            "output folder",
            path,
        )
    return car


def _allowed_roots(car: dict, folder: Path, path: Path) -> list[Path]:
    """The car folder and the ``[car] allowed_roots`` folders, resolved."""
    extra = car.get("allowed_roots", [])
    if not isinstance(extra, list) or not all(isinstance(r, str) and r.strip() for r in extra):
        raise InputFileError(
            f"[car] allowed_roots = {extra!r}; expected a list of folder paths (relative to the car folder)", path
        )
    roots = [folder]
    for r in extra:
        root = (folder / r).resolve()
        if not root.is_dir():
            raise InputFileError(
                f"[car] allowed_roots entry {r!r} resolves to {root}, not a folder; expected an existing folder", path
            )
        roots.append(root)
    return roots


def _experiments(doc: dict, path: Path, inside) -> dict:
    """``[experiments.<name>]`` tables checked against the stages' declarations, paths resolved."""
    known = known_experiments()
    experiments = {}
    for name, entry in _table(doc, "experiments", path).items():
        spec = known.get(name)
        if spec is None:
            raise InputFileError(
                f"[experiments.{name}]: no stage runs an experiment named {name!r}"
                f"{closest(name, known)}; expected one of {', '.join(sorted(known))}",
                path,
            )
        if not isinstance(entry, dict):
            raise InputFileError(f"[experiments.{name}] = {entry!r}; expected a table", path)
        _check_experiment_keys(name, entry, spec, path)
        experiments[name] = {
            k: inside(v, f"[experiments.{name}] {k}") if k in spec.paths else v for k, v in entry.items()
        }
    return experiments


def _check_experiment_keys(name: str, entry: dict, spec: ExperimentSpec, path: Path) -> None:
    for key in entry:
        if key not in spec.keys:
            raise InputFileError(
                f"[experiments.{name}] unknown key {key!r}{closest(key, spec.keys)}; "
                f"expected some of {', '.join(spec.keys)}",
                path,
            )
    given = [k for k in spec.one_of if k in entry]
    missing = [k for k in spec.required if k not in entry]
    if missing or (spec.one_of and len(given) != 1):
        need = " and ".join(f'{k} = "..."' for k in spec.required)
        alt = " or ".join(f'{k} = "..."' for k in spec.one_of)
        raise InputFileError(
            f"[experiments.{name}] needs {need}"
            + (f" and exactly one of {alt}" if len(spec.one_of) > 1 else f" and {alt}" if spec.one_of else "")
            + (" (results of your own batch runs)" if "csv" in spec.one_of else ""),
            path,
        )


def _options(doc: dict, path: Path) -> dict:
    """The ``[options.<name>]`` tables, each of a stage that reads it (validated by that stage)."""
    known = known_option_tables()
    options = _table(doc, "options", path)
    for name, table in options.items():
        if name not in known:
            raise InputFileError(
                f"[options.{name}]: no stage reads options named {name!r}"
                f"{closest(name, known)}; expected one of {', '.join(sorted(known))}",
                path,
            )
        if not isinstance(table, dict):
            raise InputFileError(f"[options.{name}] = {table!r}; expected a table", path)
    return options


def _retention(doc: dict, path: Path) -> dict:
    """``[retention]`` (read by carparam gc, :mod:`carparam.runs.retention`)."""
    retention = _table(doc, "retention", path)
    for key, value in retention.items():
        if key != "keep_runs":
            raise InputFileError(
                f"[retention] {key}: unknown key{closest(key, ('keep_runs',))}; expected keep_runs", path
            )
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise InputFileError(f"[retention] keep_runs = {value!r}; expected an integer >= 0", path)
    return retention


def load_car(folder: str | os.PathLike) -> CarConfig:
    """Read ``<folder>/car.toml`` strictly.

    Raises
    ------
    InputFileError
        Folder or car.toml missing, malformed TOML, a required key missing, an unknown table,
        key, experiment or option table (with the closest valid names), a bad car id, or an input
        path outside the car folder and its allowed roots.
    """
    folder = Path(folder).resolve()
    path = folder / "car.toml"
    if not folder.is_dir():
        raise InputFileError("car folder does not exist; expected a folder with car.toml", folder)
    doc = read_toml(path, "car.toml (in the car folder)")
    for key in doc:
        if key not in TOP_TABLES:
            raise InputFileError(
                f"unknown table [{key}]{closest(key, TOP_TABLES)}; expected some of {', '.join(TOP_TABLES)}", path
            )
    car = _car_table(doc, path)
    roots = _allowed_roots(car, folder, path)

    def inside(rel, what):
        return resolve_inside(rel, folder, roots, what=what, file=path)

    experiments = _experiments(doc, path, inside)
    options = _options(doc, path)
    overrides = _table(doc, "vehicle_overrides", path)
    retention = _retention(doc, path)
    return CarConfig(
        folder,
        car["id"],
        car.get("name", car["id"]),
        inside(car["vehicle_xml"], "[car] vehicle_xml"),
        inside(car["vehicle_mapping"], "[car] vehicle_mapping"),
        experiments,
        options,
        dict(overrides),
        tuple(roots),
        keep_runs=retention.get("keep_runs"),
    )
