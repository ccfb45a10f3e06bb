"""Reading the project's TOML files (car.toml, mapping files) with one clear error shape."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from carparam.errors import InputFileError

__all__ = ["read_toml"]


def read_toml(path: str | os.PathLike, what: str = "file") -> dict:
    """Parse a TOML file; a missing, unreadable or binary file or bad TOML raises :class:`InputFileError`.

    The message names the file and says what is wrong (tomllib's line and column), never echoing
    the file's content.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What the file is, for the message (e.g. ``"mapping file"``).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(f"{what} not found", path) from None
    except IsADirectoryError:
        raise InputFileError(f"{what} is a folder; expected a TOML file", path) from None
    except OSError as exc:
        raise InputFileError(f"cannot read {what}: {exc.strerror}", path) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        # not echoed: the file is not text (a binary named as a TOML file)
        raise InputFileError(f"{what} is not UTF-8 text (byte {exc.start}); expected a TOML file", path) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"not valid TOML: {exc}", path) from None
