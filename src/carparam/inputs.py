"""Typed car inputs: every file a car is made of, read once per run.

:class:`CarInputs` is built once from a car folder (on top of :func:`carparam.io.car.load_car`) and
handed to every stage. It holds a :class:`FileRecord` (path + content sha256) per file, one
:class:`ExperimentInputs` per ``[experiments.<name>]`` of ``car.toml``, the parsed vehicle
parameters and each stage's raw ``[options.<stage>]`` table. :meth:`CarInputs.hashes` gives the
``{name: sha256}`` of every file (the workbook's Provenance sheet); a stage's cache key uses only
the records it declares (:attr:`carparam.stage.Stage.files`).

Record names (also the Provenance names): ``vehicle_xml``, ``vehicle_mapping``, ``tyre_front``,
``tyre_rear`` and ``<experiment>_<kind>`` with kind ``fmu``, ``mapping``, ``csv`` or
``logged_lap`` (e.g. ``static_fmu``, ``aero_map_logged_lap``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from carparam.errors import CarparamError, InputFileError, StageError
from carparam.io.car import load_car, sha256_file

if TYPE_CHECKING:  # the vehicle reader is imported where the XML is read
    from carparam.io.vehicle import VehicleParameters

__all__ = [
    "FileRecord",
    "ExperimentInputs",
    "CarInputs",
    "EXPERIMENT_FILE_KINDS",
    "EXPERIMENT_FILE_KEYS",
    "car_input_files",
]

#: the files an experiment may name in car.toml
EXPERIMENT_FILE_KINDS = ("fmu", "mapping", "csv", "logged_lap")


@dataclass(frozen=True)
class FileRecord:
    """One input file: absolute path and content sha256 (the cache sees only the sha256).

    Parameters
    ----------
    path : pathlib.Path
        Absolute path.
    sha256 : str
        Hex sha256 of the content.
    """

    path: Path
    sha256: str

    @classmethod
    def of(cls, path: str | os.PathLike) -> FileRecord:
        """Hash the file at ``path``.

        Raises
        ------
        InputFileError
            The file does not exist.
        """
        p = Path(path).resolve()
        if not p.is_file():
            raise InputFileError("file not found", p)
        return cls(p, sha256_file(p))

    def to_json(self) -> dict:
        return {"path": str(self.path), "sha256": self.sha256}


@dataclass(frozen=True)
class ExperimentInputs:
    """The files of one ``[experiments.<name>]`` entry (absent kinds are None).

    Parameters
    ----------
    name : str
        Experiment name (``static``, ``suspension_front``, ``aero_map`` ...).
    fmu, mapping, csv, logged_lap : FileRecord or None
        The experiment FMU, its mapping, a CSV of the user's own batch results (instead of the FMU)
        and a logged lap (aero validation).
    """

    name: str
    fmu: FileRecord | None = None
    mapping: FileRecord | None = None
    csv: FileRecord | None = None
    logged_lap: FileRecord | None = None

    def records(self) -> dict:
        """``{"<name>_<kind>": FileRecord}`` of the files present."""
        return {f"{self.name}_{k}": getattr(self, k) for k in EXPERIMENT_FILE_KINDS if getattr(self, k) is not None}


@dataclass(frozen=True)
class CarInputs:
    """Everything a car is made of, read once per run.

    Parameters
    ----------
    id, name : str
        Car id (output folder, artifact keys) and display name.
    folder : pathlib.Path
        The car folder.
    car_toml : pathlib.Path
        Its ``car.toml`` (named in option errors).
    vehicle_xml, vehicle_mapping : FileRecord
        The vehicle parameters file and its mapping.
    tyre_front, tyre_rear : FileRecord
        The ``.tir`` files the vehicle names (``front.tyre_file``, ``rear.tyre_file``).
    experiments : dict of str -> ExperimentInputs
        One per ``[experiments.<name>]``.
    options : dict
        Stage name -> raw ``[options.<stage>]`` table (validated by each stage's ``Options``).
    vehicle : carparam.io.vehicle.VehicleParameters
        The parsed vehicle (XML through its mapping, with the car's ``[vehicle_overrides]``).
    vehicle_overrides : dict
        Canonical parameter -> SI value, from ``car.toml``.
    readable : tuple of str or None
        The records :meth:`record` hands out (a stage's declared ``files``,
        :func:`carparam.stage_key.stage_car`); None: every record.
    reader : str
        Who reads (``stage braking``), named when :meth:`record` refuses an undeclared record.
    given_roots : tuple of pathlib.Path
        Folders of files the user named for this run on the command line (``--track``): input paths
        may lie there besides the car's ``[car] allowed_roots``.
    """

    id: str
    name: str
    folder: Path
    car_toml: Path
    vehicle_xml: FileRecord
    vehicle_mapping: FileRecord
    tyre_front: FileRecord
    tyre_rear: FileRecord
    experiments: dict
    options: dict
    vehicle: VehicleParameters = field(repr=False)
    vehicle_overrides: dict = field(default_factory=dict)
    readable: tuple[str, ...] | None = None
    reader: str = ""
    given_roots: tuple[Path, ...] = ()

    @classmethod
    def from_folder(cls, folder: str | os.PathLike, *, experiments=None) -> CarInputs:
        """Read ``<folder>/car.toml``, the vehicle XML and hash every file the car names.

        Parameters
        ----------
        folder : path
            The car folder.
        experiments : iterable of str, optional
            Keep only these ``[experiments.<name>]`` (default: all); e.g. a test that built only
            some FMUs.

        Raises
        ------
        InputFileError
            From :func:`carparam.io.car.load_car`, the vehicle reader, or a file that does not exist.
        """
        car = load_car(folder)
        vehicle = car.read_vehicle()
        keep = None if experiments is None else set(experiments)
        experiments = {}
        for name, entry in car.experiments.items():
            if keep is not None and name not in keep:
                continue
            experiments[name] = ExperimentInputs(
                name, **{k: FileRecord.of(entry[k]) for k in EXPERIMENT_FILE_KINDS if k in entry}
            )
        return cls(
            id=car.id,
            name=car.name,
            folder=car.folder,
            car_toml=car.folder / "car.toml",
            vehicle_xml=FileRecord.of(car.vehicle_xml),
            vehicle_mapping=FileRecord.of(car.vehicle_mapping),
            tyre_front=FileRecord.of(vehicle.resolve_path(vehicle["front.tyre_file"])),
            tyre_rear=FileRecord.of(vehicle.resolve_path(vehicle["rear.tyre_file"])),
            experiments=experiments,
            options={k: dict(v) for k, v in car.options.items()},
            vehicle=vehicle,
            vehicle_overrides=dict(car.vehicle_overrides),
        )

    def records(self) -> dict:
        """``{name: FileRecord}`` of every file (see the module docstring for the names)."""
        out = {}
        for exp in self.experiments.values():
            out.update(exp.records())
        out.update(
            vehicle_xml=self.vehicle_xml,
            vehicle_mapping=self.vehicle_mapping,
            tyre_front=self.tyre_front,
            tyre_rear=self.tyre_rear,
        )
        return out

    def hashes(self) -> dict:
        """``{name: sha256}`` of every file of the car."""
        return {k: r.sha256 for k, r in self.records().items()}

    def record(self, name: str) -> FileRecord:
        """The record called ``name``.

        Raises
        ------
        InputFileError
            The car has no such file (names ``car.toml`` and what it has).
        StageError
            A record the reader did not declare (its content would not be in its cache key).
        """
        if self.readable is not None and name not in self.readable:
            raise StageError(
                f"{self.reader or 'a stage'} reads input {name!r}, which it does not declare; it declares "
                f"{', '.join(self.readable) or 'none'} (add {name!r} to its files, so that the file is in its cache key)"
            )
        recs = self.records()
        if name not in recs:
            raise InputFileError(f"no input {name!r}; the car has {', '.join(recs)}", self.car_toml)
        return recs[name]

    def experiment(self, name: str) -> ExperimentInputs:
        """The experiment called ``name``.

        Raises
        ------
        InputFileError
            ``[experiments.<name>]`` missing in car.toml.
        """
        try:
            return self.experiments[name]
        except KeyError:
            raise InputFileError(
                f"[experiments.{name}] missing; expected an FMU (or CSV) and a mapping", self.car_toml
            ) from None

    def stage_options(self, stage: str) -> dict:
        """The raw ``[options.<stage>]`` table (empty when absent)."""
        return dict(self.options.get(stage, {}))


#: keys of an ``[experiments.<name>]`` table that name an input file (the watcher's view)
EXPERIMENT_FILE_KEYS = EXPERIMENT_FILE_KINDS


def car_input_files(car_dir: str | os.PathLike) -> dict[str, Path]:
    """Every file a car's run reads (and hashes), wherever it lives: ``{name: absolute path}``.

    A car's files need not sit in its folder: ``car.toml`` may point at ``../f3-ref/vehicle.xml``, the
    XML names its ``.tir`` files relative to itself, experiments name FMUs, mappings, CSV batch
    results and a logged lap. The watcher watches exactly these, so an edit of any file whose content
    enters a run is seen, and nothing else. Unlike :meth:`CarInputs.from_folder` this never fails and
    hashes nothing: files are listed whether or not they exist (a file that appears later is then
    noticed); when ``car.toml`` cannot be read only ``car_toml`` is listed, when the XML cannot be read
    everything but the tyre files (the run reports those errors).

    Parameters
    ----------
    car_dir : path
        The car folder (with ``car.toml``).

    Returns
    -------
    dict
        ``car_toml``, ``vehicle_xml``, ``vehicle_mapping``, ``tyre_front`` / ``tyre_rear``, and
        ``<experiment>_<key>`` for every file an experiment names (``fmu``, ``mapping``, ``csv``,
        ``logged_lap``).
    """
    folder = Path(car_dir).resolve()
    files = {"car_toml": folder / "car.toml"}
    try:
        car = load_car(folder)
    except (CarparamError, OSError):
        return files
    files["vehicle_xml"] = car.vehicle_xml
    files["vehicle_mapping"] = car.vehicle_mapping
    for name, exp in sorted(car.experiments.items()):
        for key in EXPERIMENT_FILE_KEYS:
            if isinstance(exp.get(key), Path):
                files[f"{name}_{key}"] = exp[key]
    try:
        vehicle = car.read_vehicle()
        for axle in ("front", "rear"):
            files[f"tyre_{axle}"] = vehicle.resolve_path(vehicle[f"{axle}.tyre_file"])
    except (CarparamError, OSError):
        pass
    return {k: Path(v).resolve() for k, v in files.items()}
