"""A car folder: which files make the car (``car.toml``), and the run options of every stage.

::

    data/cars/<id>/
        car.toml            # this file's schema: [car], [experiments.<name>], [options.<stage>]
        vehicle.xml         # the vehicle parameters file (any layout, via the vehicle mapping)
        mappings/*.toml     # vehicle mapping and one mapping per experiment FMU
        tyres/*.tir
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

from carparam.errors import InputFileError
from carparam.tomlfile import read_toml

__all__ = ["CarConfig", "load_car", "file_record", "sha256_file"]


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


@dataclass(frozen=True)
class CarConfig:
    """A parsed ``car.toml`` with every path resolved against the car folder."""

    folder: Path
    id: str
    name: str
    vehicle_xml: Path
    vehicle_mapping: Path
    experiments: dict = field(default_factory=dict)  # name -> {"fmu": Path, "mapping": Path}
    options: dict = field(default_factory=dict)      # stage -> dict
    vehicle_overrides: dict = field(default_factory=dict)  # canonical parameter -> SI value

    def read_vehicle(self):
        """The car's vehicle parameters (XML through its mapping, with this car's overrides)."""
        from carparam.vehicle import read_vehicle

        return read_vehicle(self.vehicle_xml, self.vehicle_mapping, self.vehicle_overrides)

    def experiment(self, name: str) -> dict:
        try:
            return self.experiments[name]
        except KeyError:
            raise InputFileError(f"[experiments.{name}] missing; the {name} stage needs an FMU and a mapping",
                                 self.folder / "car.toml") from None

    def stage_options(self, stage: str) -> dict:
        return dict(self.options.get(stage, {}))


def load_car(folder: str | os.PathLike) -> CarConfig:
    """Read ``<folder>/car.toml``.

    Raises
    ------
    InputFileError
        Folder or car.toml missing, malformed TOML, or a required key missing.
    """
    folder = Path(folder).resolve()
    path = folder / "car.toml"
    if not folder.is_dir():
        raise InputFileError("car folder does not exist; expected a folder with car.toml", folder)
    doc = read_toml(path, "car.toml (in the car folder)")
    car = doc.get("car", {})
    for key in ("id", "vehicle_xml", "vehicle_mapping"):
        if not isinstance(car.get(key), str):
            raise InputFileError(f"[car] {key} missing; expected a string", path)
    experiments = {}
    for name, entry in doc.get("experiments", {}).items():
        if not isinstance(entry, dict) or "mapping" not in entry or not ("fmu" in entry or "csv" in entry):
            raise InputFileError(f"[experiments.{name}] needs mapping = \"...\" and either fmu = \"...\" or "
                                 "csv = \"...\" (results of your own batch runs)", path)
        experiments[name] = {k: (folder / v).resolve() if k in ("fmu", "mapping", "csv", "logged_lap") else v
                             for k, v in entry.items()}
    return CarConfig(folder, car["id"], car.get("name", car["id"]), (folder / car["vehicle_xml"]).resolve(),
                     (folder / car["vehicle_mapping"]).resolve(), experiments, doc.get("options", {}),
                     dict(doc.get("vehicle_overrides", {})))
