"""Sweep tables: semantic columns, units, column selection and the CSV route (docs/suspension-csv.md)."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from carparam.errors import InputFileError, StageError
from carparam.units import UnitError, to_si

__all__ = [
    "SEMANTIC_COLUMNS",
    "FMU_COLUMNS",
    "select_columns",
    "parse_csv_mapping",
    "read_csv_mapping",
    "read_suspension_csv",
]

#: Semantic columns of a sweep table: name -> (kind, SI unit, description).
SEMANTIC_COLUMNS = {
    "z_left": ("length", "m", "left wheel-centre travel, positive in bump"),
    "z_right": ("length", "m", "right wheel-centre travel, positive in bump"),
    "steer": ("steer", "m or rad", "rack travel [m] or steering angle [rad] (front only)"),
    "mr_corner_damper": ("ratio", "1", "left corner damper MR dz_w/ds"),
    "mr_torsion_bar": ("ratio_per_angle", "m/rad", "left torsion bar MR dz_w/dtheta_rocker"),
    "mr_heave_spring": ("ratio", "1", "heave spring MR 2 dz_avg/ds"),
    "mr_heave_damper": ("ratio", "1", "heave damper MR 2 dz_avg/ds"),
    "mr_arb": ("ratio_per_angle", "m/rad", "ARB MR t dtheta_car/dtheta_arb"),
}

#: Default mapping of semantic names to the reference sweep FMU's variables.
FMU_COLUMNS = {
    "z_left": "z_wheel_left",
    "z_right": "z_wheel_right",
    "steer": "rack_travel_used",
    "mr_corner_damper": "mr_damper_left",
    "mr_torsion_bar": "mr_torsion_left",
    "mr_heave_spring": "mr_heave_spring",
    "mr_heave_damper": "mr_heave_damper",
    "mr_arb": "mr_arb",
}

#: column kind -> the SI unit(s) its unit must have the dimension of (any unit of carparam.units)
KIND_SI = {"length": "m", "steer": "m or rad", "ratio": "1", "ratio_per_angle": "m/rad"}


def column_unit(kind: str, unit: str) -> tuple[float, str]:
    """(factor to SI, SI unit) of a CSV column's ``unit`` for a column of ``kind``.

    Raises
    ------
    UnitError
        An unknown unit or one of another dimension than the kind's (:data:`KIND_SI`).
    """
    errors = []
    for si in KIND_SI[kind].split(" or "):
        try:
            return to_si(1.0, unit, expect=si), si
        except UnitError as exc:
            errors.append(str(exc))
    raise UnitError("; ".join(dict.fromkeys(errors)))


# ------------------------------------------------------------------------ table sources
def select_columns(table, columns: dict | None = None, *, source: str = "table"):
    """Rename a table's columns to the semantic names of :data:`SEMANTIC_COLUMNS`.

    Parameters
    ----------
    table : pandas.DataFrame
        A sweep table (e.g. from the sweep FMU), SI units.
    columns : dict, optional
        ``{semantic_name: column}``; default :data:`FMU_COLUMNS` for names absent from the table.
    source : str
        Name used in messages.

    Raises
    ------
    StageError
        A mapped column is missing (lists the closest names).
    """
    import difflib

    import pandas as pd

    columns = dict(columns or {})
    unknown = set(columns) - set(SEMANTIC_COLUMNS)
    if unknown:
        raise StageError(
            f"{source}: unknown semantic name(s) {sorted(unknown)}; expected some of {sorted(SEMANTIC_COLUMNS)}"
        )
    out = {}
    for sem in SEMANTIC_COLUMNS:
        col = columns.get(sem)
        if col is None:
            col = sem if sem in table.columns else FMU_COLUMNS[sem]
        if col in table.columns:
            out[sem] = table[col].to_numpy(dtype=float)
        elif sem in columns:
            close = difflib.get_close_matches(col, list(map(str, table.columns)), n=3)
            raise StageError(f"{source}: column {col!r} (for {sem}) missing; closest: {close}")
    keep = [c for c in ("experiment", "case") if c in table.columns]
    df = pd.DataFrame(out)
    for c in keep:
        df[c] = table[c].to_numpy()
    df.attrs.update(getattr(table, "attrs", {}))
    return df


def parse_csv_mapping(doc: dict, path=None) -> dict:
    """Validate a CSV mapping ``{semantic: {"column": str, "unit": str}}`` (or a TOML ``[columns]`` doc)."""
    import difflib

    def near(word, choices):
        m = difflib.get_close_matches(str(word), sorted(choices), n=3, cutoff=0.6)
        return f"; closest: {', '.join(m)}" if m else ""

    if "columns" in doc:
        extra = [k for k in doc if k != "columns"]
        if extra:
            raise InputFileError(
                f"unknown table or key {extra[0]!r} beside [columns]; a CSV mapping holds only [columns]", path
            )
    cols = doc.get("columns", doc)
    out = {}
    for sem, spec in cols.items():
        if sem not in SEMANTIC_COLUMNS:
            raise InputFileError(
                f"[columns] {sem}: unknown semantic name{near(sem, SEMANTIC_COLUMNS)}; expected one of "
                f"{sorted(SEMANTIC_COLUMNS)}",
                path,
            )
        if isinstance(spec, str):
            spec = {"column": spec}
        if not isinstance(spec, dict):
            raise InputFileError(f'[columns] {sem} = {spec!r}; expected {{ column = "...", unit = "..." }}', path)
        bad = [k for k in spec if k not in ("column", "unit")]
        if bad:
            raise InputFileError(
                f"[columns] {sem}: unknown key {bad[0]!r}{near(bad[0], ('column', 'unit'))}; expected column and unit",
                path,
            )
        kind = SEMANTIC_COLUMNS[sem][0]
        unit = str(spec.get("unit", "1" if kind == "ratio" else ""))
        try:
            column_unit(kind, unit)
        except UnitError as exc:
            raise InputFileError(f"[columns] {sem}: {exc}", path) from None
        if "column" not in spec:
            raise InputFileError(f"[columns] {sem}: no 'column'; expected the CSV header name", path)
        out[sem] = {"column": str(spec["column"]), "unit": unit}
    return out


def read_csv_mapping(path: str | os.PathLike) -> dict:
    """Read a TOML CSV mapping (``[columns] z_left = {column = "...", unit = "mm"}``)."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"not valid TOML: {exc}", p) from None
    return parse_csv_mapping(doc, p)


def _split_header(name: str) -> tuple[str, str | None]:
    name = name.strip()
    if name.endswith("]") and "[" in name:
        i = name.rindex("[")
        return name[:i].strip(), name[i + 1 : -1].strip()
    return name, None


def read_suspension_csv(path: str | os.PathLike, mapping: dict | str | os.PathLike, *, required=("z_left", "z_right")):
    """Read one sweep-result CSV into a semantic table in SI units.

    Header names may carry their unit in brackets (``z_L [mm]``); it must then match the mapping's
    unit. See ``docs/suspension-csv.md``.

    Parameters
    ----------
    path : path
        The CSV (comma separated, one header row).
    mapping : dict or path
        ``{semantic: {"column": name, "unit": unit}}`` or a TOML file of that shape.
    required : sequence of str
        Semantic columns that must be mapped.

    Raises
    ------
    InputFileError
        Missing column, unit mismatch, non-numeric value, duplicated header, no data rows, a row
        of another width (decimal commas) (names the file, line, column, value seen and expected;
        :mod:`carparam.io.csvfile`).
    """
    import pandas as pd

    p = Path(path)
    if not isinstance(mapping, dict):
        mapping = read_csv_mapping(mapping)
    else:
        mapping = parse_csv_mapping(mapping)
    for sem in required:
        if sem not in mapping:
            raise InputFileError(f"mapping has no {sem!r}; expected a column for it", p)
    from carparam.io.csvfile import numeric_column, read_csv_table

    raw = read_csv_table(p, what="suspension CSV")
    headers: dict[str, tuple[str, str | None]] = {}
    for h in raw.columns:
        base, unit = _split_header(str(h))
        if base in headers:
            raise InputFileError(
                f"suspension CSV: headers {headers[base][0]!r} and {h!r} name the same column "
                f"{base!r}; expected unique column names",
                p,
                1,
            )
        headers[base] = (h, unit)
    out, steer_unit = {}, None
    for sem, spec in mapping.items():
        base, unit_in_name = _split_header(spec["column"])
        if base not in headers:
            import difflib

            close = difflib.get_close_matches(base, list(headers), n=3)
            raise InputFileError(f"column {spec['column']!r} (for {sem}) missing; closest: {close}", p, 1)
        h, unit_seen = headers[base]
        unit_seen = unit_seen if unit_seen is not None else unit_in_name
        if unit_seen is not None and unit_seen != spec["unit"]:
            raise InputFileError(
                f"column {base!r} (for {sem}): unit {unit_seen!r} seen; expected {spec['unit']!r} (the mapping's unit)",
                p,
                1,
            )
        values = numeric_column(raw, h, what="suspension CSV", label=base, context=f" (for {sem})")
        kind = SEMANTIC_COLUMNS[sem][0]
        scale, si = column_unit(kind, spec["unit"])
        out[sem] = values * scale
        if sem == "steer":
            steer_unit = si
    df = pd.DataFrame(out)
    df.attrs["source"] = str(p)
    df.attrs["steer_unit"] = steer_unit
    return df
