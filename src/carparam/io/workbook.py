"""The run's outputs: ``parameters.xlsx`` (one sheet per stage + Provenance) and ``parameters.json``.

Both are written atomically (temporary file + rename), so a reader never sees half a workbook and
a failed run leaves the previous outputs untouched.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from carparam.io.atomic import atomic_path

__all__ = ["column_sheet", "write_outputs", "read_workbook"]

_HEADER = ("parameter", "value", "unit", "source", "description")

#: list values longer than this go to a "<stage> curves" sheet, one column each
CURVE_MIN_LENGTH = 13


def _rows(stage: str, params: dict, curve_sheet: dict) -> list[tuple]:
    """Stage sheet rows; curves move to ``curve_sheet`` (column -> values), fits are expanded.

    * a list of at least ``CURVE_MIN_LENGTH`` numbers (a curve such as the traction envelope): a column
      of the ``<stage> curves`` sheet; its row says where;
    * a fit (a ``value`` list with a ``basis`` of the same length): one row per coefficient,
      ``name[k]``, with its basis term, plus ``name.r2`` and ``name.range``;
    * anything else: one row (short lists as JSON text).
    """
    rows = []
    sheet = f"{stage} curves"[:31]
    for name, p in params.items():
        v, unit, src, desc = p.get("value"), p.get("unit", ""), p.get("source", ""), p.get("description", "")
        basis = p.get("basis")
        if isinstance(v, list) and isinstance(basis, list) and len(basis) == len(v):
            rows.append((name, f"{len(v)} coefficients (rows below)", unit, src, desc))
            for k, (coef, term) in enumerate(zip(v, basis)):
                rows.append((f"{name}[{k}]", coef, unit, src, f"coefficient of {term}"))
            if "r2" in p:
                rows.append((f"{name}.r2", p["r2"], "1", src, "coefficient of determination of the fit"))
            if "range" in p:
                rows.append((f"{name}.range", json.dumps(p["range"]), "", src, "input range the fit is valid for"))
        elif isinstance(v, list) and len(v) >= CURVE_MIN_LENGTH:
            column = f"{name} [{unit}]" if unit else name
            curve_sheet[column] = v
            rows.append((name, f"{len(v)} values: sheet '{sheet}', column '{column}'", unit, src, desc))
        else:
            rows.append((name, _cell(v), unit, src, desc))
    return rows


def column_sheet(params: dict) -> dict:
    """A stage's published table as sheet columns: ``name [unit]`` (``name`` without a unit) -> values.

    A list is its column; a scalar fills the first row of its column (the sheet pads with empty cells).
    """
    columns = {}
    for name, p in params.items():
        unit, v = p.get("unit", ""), p.get("value")
        columns[f"{name} [{unit}]" if unit else name] = list(v) if isinstance(v, (list, tuple)) else [v]
    return columns


def _cell(value):
    if isinstance(value, (list, tuple)):
        return json.dumps(value)
    return value


def write_outputs(
    out_dir: str | os.PathLike,
    *,
    car: str,
    inputs: dict,
    stages: dict,
    code_version: str,
    curves: dict | None = None,
    extra: dict | None = None,
    column_stages: tuple = (),
) -> tuple[Path, Path]:
    """Write ``parameters.json`` and ``parameters.xlsx`` into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        ``out/<car>``.
    car : str
        Car id.
    inputs : dict
        Input name -> sha256.
    stages : dict
        Stage -> {parameter: {"value", "unit", ...}} (JSON shape of :class:`StageResult`).
    code_version : str
        carparam source hash.
    curves : dict, optional
        Sheet name -> {column name: list of values} (e.g. the traction curve), one sheet each.
        Long list values of the stages get their own ``<stage> curves`` sheets (see ``_rows``).
    column_stages : tuple of str
        Stages of ``stages`` whose sheet is one column per entry (:func:`column_sheet`,
        :attr:`carparam.stage.Stage.workbook_columns`) instead of parameter rows.
    extra : dict, optional
        Further top-level entries of ``parameters.json``; ``skipped`` (stage -> reason) also gives
        one ``skipped:<stage>`` row of the Provenance sheet each, ``warnings`` (stage -> list of
        str) one ``warning:<stage>`` row per warning, ``defaulted`` (vehicle parameter ->
        documented default used) one ``defaulted:<parameter>`` row each, ``checks_failed`` (check
        stage -> why) one ``check_failed:<stage>`` row each.
    """
    out_dir = Path(out_dir)
    doc = {"car": car, "code_version": code_version, "inputs": inputs, "stages": stages, **(extra or {})}
    from openpyxl import Workbook

    wb = Workbook()
    wb.remove(wb.active)
    curves = dict(curves or {}) | {stage: column_sheet(stages[stage]) for stage in column_stages if stage in stages}
    curves |= _parameter_sheets(wb, stages, column_stages)
    _curve_sheets(wb, curves)
    _provenance_sheet(wb, doc, car, code_version, inputs)
    xlsx = out_dir / "parameters.xlsx"
    js = out_dir / "parameters.json"
    out_dir.mkdir(parents=True, exist_ok=True)
    text = json.dumps(doc, indent=2, sort_keys=False)
    # both files are complete in temporary files before either replaces the previous one
    with atomic_path(js) as tmp_json:
        Path(tmp_json).write_text(text)
        with atomic_path(xlsx) as tmp_xlsx:
            wb.save(tmp_xlsx)
    return xlsx, js


def _bold_header(ws, header) -> None:
    """Append ``header`` as the sheet's first row, in bold."""
    from openpyxl.styles import Font

    ws.append(header)
    bold = Font(bold=True)
    for c in ws[1]:
        c.font = bold


def _parameter_sheets(wb, stages: dict, column_stages) -> dict:
    """One sheet of parameters per stage (not those in ``column_stages``); the curves their rows hold, per sheet name."""
    curves = {}
    for stage, params in stages.items():
        if stage in column_stages:
            continue
        ws = wb.create_sheet(stage[:31])
        _bold_header(ws, _HEADER)
        stage_curves: dict = {}
        for row in _rows(stage, params, stage_curves):
            ws.append(row)
        if stage_curves:
            curves[f"{stage} curves"[:31]] = stage_curves
        ws.column_dimensions["A"].width = 32
        ws.column_dimensions["B"].width = 22
        ws.column_dimensions["D"].width = 28
        ws.column_dimensions["E"].width = 60
    return curves


def _curve_sheets(wb, curves: dict) -> None:
    """One sheet per curve table: a column per name, shorter columns padded with empty cells."""
    for sheet, columns in curves.items():
        ws = wb.create_sheet(sheet[:31])
        names = list(columns)
        _bold_header(ws, names)
        n = max((len(v) for v in columns.values()), default=0)
        for i in range(n):
            ws.append([columns[k][i] if i < len(columns[k]) else None for k in names])


def _provenance_sheet(wb, doc: dict, car: str, code_version: str, inputs: dict) -> None:
    """The ``Provenance`` sheet: car, code version, input hashes, failed checks, skipped stages, warnings, defaults."""
    ws = wb.create_sheet("Provenance")
    _bold_header(ws, ("item", "value"))
    ws.append(("car", car))
    ws.append(("code_version", code_version))
    for name, sha in inputs.items():
        ws.append((f"input:{name}", sha))
    for name, reason in (doc.get("checks_failed") or {}).items():  # checks that failed: parameters published
        ws.append((f"check_failed:{name}", reason))
    for name, reason in (doc.get("skipped") or {}).items():  # stages the car lacks an experiment for
        ws.append((f"skipped:{name}", reason))
    for name, messages in (doc.get("warnings") or {}).items():  # e.g. FMU values carparam did not set
        for message in messages:
            ws.append((f"warning:{name}", message))
    for name, value in (doc.get("defaulted") or {}).items():  # optional XML parameters absent
        ws.append((f"defaulted:{name}", f"{value!r} (documented default: absent from the vehicle XML)"))
    ws.column_dimensions["A"].width = 40
    ws.column_dimensions["B"].width = 70


def read_workbook(path: str | os.PathLike) -> dict:
    """Read a workbook back: sheet -> {parameter: (value, unit)} (Provenance: item -> value)."""
    from openpyxl import load_workbook

    wb = load_workbook(path, read_only=True)
    out: dict[str, Any] = {}
    for ws in wb.worksheets:
        rows = list(ws.iter_rows(values_only=True))
        if ws.title == "Provenance":
            out[ws.title] = {r[0]: r[1] for r in rows[1:]}
        elif rows and tuple(rows[0][:5]) == _HEADER:
            out[ws.title] = {r[0]: (r[1], r[2]) for r in rows[1:]}
        else:
            out[ws.title] = rows
    return out
