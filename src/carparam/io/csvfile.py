"""Reading the project's CSV tables (suspension sweep results, logged laps) strictly.

One comma-separated header row, then data rows; ``#`` comment lines are allowed where the caller
says so. Each of these is one :class:`~carparam.errors.InputFileError` naming the file and line,
never a silently renamed column or a shape error without a place:

* a file that is not text (binary content: nothing of it is echoed);
* a duplicated header name (pandas would rename the second one ``Cx.1`` and read the first);
* no data rows;
* a row with another number of fields than the header, e.g. ``1,5`` written with a decimal comma
  (the message says so when the row holds ``digit,digit`` patterns or the file is ``;``-separated);
* a value that is not a number in a numeric column (:func:`numeric_column`).

The table comes back as a :class:`pandas.DataFrame` of strings with ``attrs["lines"]`` (the
1-based file line of each data row), ``attrs["header_line"]`` and ``attrs["source"]``. Messages
never echo more of the file than a header name or the one offending value.
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path

import numpy as np

from carparam.errors import InputFileError

__all__ = ["read_csv_table", "numeric_column", "check_increasing"]

_DECIMAL_COMMA = re.compile(r"\d,\d")


def read_csv_table(path: str | os.PathLike, *, what: str = "CSV", comment: str | None = None):
    """Read a CSV with one header row into strings, refusing the defects listed in the module doc.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        What the file is, for messages (e.g. ``"logged lap CSV"``).
    comment : str, optional
        A line starting with this character (after blanks) is a comment.

    Returns
    -------
    pandas.DataFrame
        One string column per header name; ``attrs["lines"]`` holds each row's file line.

    Raises
    ------
    InputFileError
        Unreadable or binary file, no header, a duplicated header, no data rows, or a row of
        another width than the header.
    """
    import pandas as pd

    p = Path(path)
    text = _read_text(p, what)
    header: list[str] | None = None
    header_line = 0
    rows: list[list[str]] = []
    lines: list[int] = []
    for lineno, line in enumerate(io.StringIO(text), start=1):
        stripped = line.strip()
        if not stripped or (comment and stripped.startswith(comment)):
            continue
        fields = [f.strip() for f in next(csv.reader([line]))]
        if header is None:
            _check_header(fields, what, p, lineno)
            header, header_line = fields, lineno
            continue
        if len(fields) != len(header):
            hint = ""
            if _DECIMAL_COMMA.search(stripped) or ";" in stripped:
                hint = " (decimal commas or ';' separators? expected '.' as decimal point and ',' between fields)"
            raise InputFileError(
                f"{what}: row has {len(fields)} fields, the header (line {header_line}) has {len(header)}{hint}",
                p,
                lineno,
            )
        rows.append(fields)
        lines.append(lineno)
    if header is None:
        raise InputFileError(f"{what}: empty file; expected a header row and data rows", p)
    if not rows:
        raise InputFileError(f"{what}: 0 data rows after the header; expected at least one row", p, header_line)
    df = pd.DataFrame(rows, columns=header)
    df.attrs["lines"] = lines
    df.attrs["header_line"] = header_line
    df.attrs["source"] = str(p)
    return df


def _read_text(p: Path, what: str) -> str:
    """The file's text (UTF-8, a BOM dropped). Raises InputFileError for a folder, an unreadable or a binary file."""
    try:
        raw = p.read_bytes()
    except IsADirectoryError:
        raise InputFileError(f"is a folder; expected a {what}", p) from None
    except OSError as exc:
        raise InputFileError(f"cannot read {what}: {exc.strerror}", p) from None
    if b"\x00" in raw[:65536]:
        raise InputFileError(f"is not a text file (binary content); expected a {what}", p)
    return raw.decode("utf-8-sig", errors="replace")


def _check_header(fields: list[str], what: str, p: Path, lineno: int) -> None:
    """Refuse a header with a name twice, one ``;``-separated field or an empty name (InputFileError at ``lineno``)."""
    seen: dict[str, int] = {}
    for k, name in enumerate(fields):
        if name in seen:
            raise InputFileError(
                f"{what}: header {name!r} appears twice (columns {seen[name] + 1} and "
                f"{k + 1}); expected unique column names",
                p,
                lineno,
            )
        seen[name] = k
    if len(fields) == 1 and ";" in fields[0]:
        raise InputFileError(
            f"{what}: the header is one ';'-separated field; expected ',' between fields and '.' as decimal point",
            p,
            lineno,
        )
    if any(not name for name in fields):
        raise InputFileError(
            f"{what}: empty header name in column {fields.index('') + 1}; expected a name for every column",
            p,
            lineno,
        )


def numeric_column(df, column: str, *, what: str = "CSV", label: str | None = None, context: str = "") -> np.ndarray:
    """Column ``column`` of a :func:`read_csv_table` table as floats, or an error naming the line.

    Parameters
    ----------
    df : pandas.DataFrame
        From :func:`read_csv_table`.
    column : str
        Header name.
    what : str
        What the file is, for messages.
    label : str, optional
        How to call the column in messages (default ``column``).
    context : str, optional
        Appended after the column name, e.g. ``" (for z_left)"``.

    Raises
    ------
    InputFileError
        A value that is not a finite number (a decimal comma is named as such).
    """
    import pandas as pd

    values = pd.to_numeric(df[column], errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        seen = str(df[column].iloc[k])
        hint = "; a decimal comma? expected '.' as decimal point" if _DECIMAL_COMMA.search(seen) else ""
        raise InputFileError(
            f"{what}: column {label or column!r}{context} value {seen[:40]!r} is not a finite number{hint}; "
            "expected a number",
            df.attrs.get("source"),
            df.attrs["lines"][k],
        )
    return values


def check_increasing(df, values: np.ndarray, *, column: str = "time", what: str = "CSV") -> None:
    """Refuse a column that is not strictly increasing (unsorted or repeated), naming the line.

    Raises
    ------
    InputFileError
        ``values[k+1] <= values[k]`` for some k.
    """
    step = np.diff(values)
    bad = np.flatnonzero(step <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        kind = "repeats" if step[k - 1] == 0.0 else "goes back from"
        raise InputFileError(
            f"{what}: {column} = {values[k]:g} {kind} {values[k - 1]:g} (line "
            f"{df.attrs['lines'][k - 1]}); expected strictly increasing {column} (rows sorted, "
            "none repeated)",
            df.attrs.get("source"),
            df.attrs["lines"][k],
        )
