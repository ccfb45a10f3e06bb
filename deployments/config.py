"""The serve configuration (``deployments/serve.toml``): which cars are scheduled and watched.

::

    cars = ["data/cars/*"]   # car folders (globs allowed), relative to the project root
    out = "out"
    cron = "0 2 * * *"
    timezone = "UTC"

Every key is optional (defaults in :data:`DEFAULTS`); an unknown key, a car entry that matches no folder
with ``car.toml``, or a value of the wrong type is an error naming the file, the key and the value.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from carparam.errors import InputFileError
from carparam.io.tomlfile import read_toml

__all__ = ["PROJECT_ROOT", "CONFIG_PATH", "DEFAULTS", "read_serve_config"]

PROJECT_ROOT = Path(__file__).resolve().parents[1]
CONFIG_PATH = PROJECT_ROOT / "deployments" / "serve.toml"

#: defaults of the serve configuration (one place)
DEFAULTS: dict[str, Any] = {"cars": ["data/cars/*"], "out": "out", "cron": "0 2 * * *", "timezone": "UTC"}


def read_serve_config(path: str | os.PathLike | None = None) -> dict:
    """The serve configuration with ``cars`` expanded to absolute car folders and ``out`` absolute.

    Raises
    ------
    InputFileError
        Unknown key, wrong type, or a ``cars`` entry matching no car folder.
    """
    path = Path(path) if path is not None else CONFIG_PATH
    doc = read_toml(path, "serve configuration") if path.is_file() else {}
    unknown = sorted(set(doc) - set(DEFAULTS))
    if unknown:
        raise InputFileError(f"unknown key(s) {', '.join(unknown)}; expected some of {', '.join(DEFAULTS)}", path)
    cfg = {**DEFAULTS, **doc}
    if not (isinstance(cfg["cars"], list) and cfg["cars"] and all(isinstance(c, str) for c in cfg["cars"])):
        raise InputFileError(f"cars = {cfg['cars']!r}; expected a non-empty list of folder paths or globs", path)
    for key in ("out", "cron", "timezone"):
        if not isinstance(cfg[key], str) or not cfg[key]:
            raise InputFileError(f"{key} = {cfg[key]!r}; expected a non-empty string", path)
    cars: list[Path] = []
    for entry in cfg["cars"]:
        hits = sorted(p.parent.resolve() for p in PROJECT_ROOT.glob(f"{entry.rstrip('/')}/car.toml"))
        if not hits and Path(entry).is_absolute():
            hits = [Path(entry).resolve()] if (Path(entry) / "car.toml").is_file() else []
        if not hits:
            raise InputFileError(
                f"cars entry {entry!r} matches no folder with car.toml (relative to the project root {PROJECT_ROOT})",
                path,
            )
        cars += [c for c in hits if c not in cars]
    out = Path(cfg["out"])
    return {**cfg, "cars": cars, "out": out if out.is_absolute() else PROJECT_ROOT / out}
