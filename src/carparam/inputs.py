"""Every file a car's run reads (and hashes), wherever it lives.

A car's files need not sit in its folder: ``car.toml`` may point at ``../f3-ref/vehicle.xml``, the XML
names its ``.tir`` files relative to itself, experiments name FMUs, mappings, CSV batch results and a
logged lap. :func:`car_input_files` lists them all, so that the watcher sees an edit of any file whose
content enters a run, and nothing else.
"""

from __future__ import annotations

import os
from pathlib import Path

from carparam.car import load_car
from carparam.errors import CarparamError

__all__ = ["EXPERIMENT_FILE_KEYS", "car_input_files"]

#: keys of an ``[experiments.<name>]`` table that name an input file
EXPERIMENT_FILE_KEYS = ("fmu", "mapping", "csv", "logged_lap")


def car_input_files(car_dir: str | os.PathLike) -> dict[str, Path]:
    """The input files of one car: ``{name: absolute path}``.

    Parameters
    ----------
    car_dir : path
        The car folder (with ``car.toml``).

    Returns
    -------
    dict
        ``car_toml``, ``vehicle_xml``, ``vehicle_mapping``, ``tyre_front`` / ``tyre_rear`` (named in the
        XML, relative to it), and ``<experiment>_<key>`` for every file an experiment names (``fmu``,
        ``mapping``, ``csv``, ``logged_lap``). Files are listed whether or not they exist (a file
        that appears later is then noticed). When ``car.toml`` cannot be read, only ``car_toml``; when
        the XML cannot be read, everything but the tyre files (the run reports those errors).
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
