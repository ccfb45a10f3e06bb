"""Reading the project's TOML files (car.toml, mapping files) with one clear error shape."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from carparam.errors import InputFileError

__all__ = ["read_toml"]


def read_toml(path: str | os.PathLike, what: str = "file") -> dict:
    """Parse a TOML file; a missing file or bad TOML raises :class:`InputFileError` naming it.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What the file is, for the message (e.g. ``"mapping file"``).
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputFileError(f"{what} not found", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"not valid TOML: {exc}", path) from None
