"""What changed between two runs of the toolchain: parameters (old -> new, unit) and the inputs behind them.

A run is its ``parameters.json`` document (see :mod:`carparam.io.workbook`)::

    {"car", "code_version", "inputs": {name: sha256}, "stages": {stage: {name: {"value", "unit", ...}}},
     "artefacts": {stage: {what: {"path", "sha256"}}},
     "vehicle_inputs": {mapping key: {"path", "value", "unit"}},   # optional, see vehicle_snapshot
     "run": {"name", "id", "time"}}                                # optional, the run that wrote it

:func:`vehicle_snapshot` records the mapped vehicle fields a run read (mapping key, XML path, SI value and
unit), so that :func:`diff_fields` can name the field that changed (``front.brake_pad_friction 0.45 ->
0.5``) rather than only the file and its sha256.

:func:`diff_parameters` compares two such documents (pure); :func:`stage_input_changes` says, per stage,
which of the stage's own inputs changed (read from the artefact sidecars, which list the input sha256s a
stage saw); :func:`changes_markdown` puts both into the markdown shown in the Prefect UI, and
:func:`format_diff` into the text printed by ``carparam diff``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeGuard

from carparam.errors import InputFileError

__all__ = [
    "DEFAULTS",
    "ParameterChange",
    "InputChange",
    "FieldChange",
    "vehicle_snapshot",
    "diff_fields",
    "run_label",
    "list_runs",
    "load_run",
    "diff_parameters",
    "diff_inputs",
    "stage_input_changes",
    "attribute_changes",
    "format_value",
    "format_diff",
    "changes_markdown",
    "read_previous_run",
    "archive_run",
]

#: comparison tolerances and display settings (one place)
DEFAULTS: dict[str, Any] = {
    # significance threshold: relative changes at or below it count as equal [-]. 1e-6 (0.0001 %)
    # hides the noise of re-derived numbers (solver tolerances: IPOPT fits ~1e-8 relative, FMU settling)
    # and is far below any edit a person makes to an input (the XML holds 3-4 significant digits)
    "rel_tol": 1e-6,
    "abs_tol": 0.0,  # absolute tolerance (in the parameter's unit)
    "digits": 6,  # significant digits shown
    "history_dir": "history",  # archived parameters.json of past runs, inside out/<car>
}


@dataclass(frozen=True)
class ParameterChange:
    """One parameter that differs between two runs.

    Attributes
    ----------
    stage, name : str
        Where the parameter lives (``stages[stage][name]``).
    kind : str
        ``"changed"``, ``"added"`` (only in the new run) or ``"removed"`` (only in the old run).
    old, new
        The values (``None`` when absent); lists for curves.
    unit : str
        Unit of the new value (of the old one when removed).
    old_unit : str
        Unit of the old value (differs from ``unit`` only when the unit itself changed).
    causes : tuple of str
        Inputs of the stage that changed (filled by :func:`changes_markdown` and the CLI), e.g.
        ``("vehicle_xml",)``; empty when unknown.
    """

    stage: str
    name: str
    kind: str
    old: object
    new: object
    unit: str = ""
    old_unit: str = ""
    causes: tuple = field(default=())

    @property
    def relative_change(self) -> float | None:
        """(new - old) / |old| for scalar numbers, else None [-]."""
        if _is_number(self.old) and _is_number(self.new) and self.old != 0:
            return (self.new - self.old) / abs(self.old)
        return None

    def to_json(self) -> dict:
        return {
            "stage": self.stage,
            "name": self.name,
            "kind": self.kind,
            "old": self.old,
            "new": self.new,
            "unit": self.unit,
            "old_unit": self.old_unit,
            "causes": list(self.causes),
        }


@dataclass(frozen=True)
class InputChange:
    """One input file whose content (sha256) differs between two runs (``None`` = absent)."""

    name: str
    old_sha256: str | None
    new_sha256: str | None


@dataclass(frozen=True)
class FieldChange:
    """One mapped vehicle input field whose value differs between two runs.

    Attributes
    ----------
    key : str
        The carparam mapping key, e.g. ``front.brake_pad_friction``.
    path : str
        Where it sits: the XML path of the mapping (``axle[@name='front']/brake_pad@friction``),
        ``car.toml [vehicle_overrides]`` or ``default``.
    old, new
        SI values (``None`` when absent in that run); lists for list/table fields.
    unit : str
        SI unit of the values.
    """

    key: str
    path: str
    old: object
    new: object
    unit: str = ""

    @property
    def relative_change(self) -> float | None:
        """(new - old) / |old| for scalar numbers, else None [-]."""
        if _is_number(self.old) and _is_number(self.new) and self.old != 0:
            return (self.new - self.old) / abs(self.old)
        return None

    def to_json(self) -> dict:
        return {
            "key": self.key,
            "path": self.path,
            "old": self.old,
            "new": self.new,
            "unit": self.unit,
            "relative_change": self.relative_change,
        }


def vehicle_snapshot(vehicle, overrides: dict | None = None) -> dict:
    """The mapped vehicle fields a run read: ``{key: {"path", "value", "unit"}}`` (SI, JSON-able).

    Parameters
    ----------
    vehicle : carparam.io.vehicle.VehicleParameters
        As returned by :func:`carparam.io.vehicle.read_vehicle` (overrides applied).
    overrides : dict, optional
        The overrides given to ``read_vehicle`` (``car.toml [vehicle_overrides]``): their keys are
        recorded with that path rather than the XML's.

    Returns
    -------
    dict
        One entry per value the run used, with ``path`` the mapping's XML path, ``"car.toml
        [vehicle_overrides]"`` for an override, or ``"default"`` for an unmapped optional parameter;
        ``unit`` is the canonical SI unit (``"1"`` dimensionless, ``""`` for text).
    """
    from carparam.io.vehicle import PARAMETERS

    entries = vehicle.mapping.entries
    out = {}
    for key, value in vehicle.values.items():
        p = PARAMETERS.get(key)
        if hasattr(value, "tolist"):
            value = value.tolist()
        if key in (overrides or {}):
            path = "car.toml [vehicle_overrides]"
        elif key in entries:
            path = entries[key].path
        else:
            path = "default"
        unit = "" if p is None or p.kind == "text" else p.unit
        out[key] = {"path": path, "value": value, "unit": unit}
    return out


def diff_fields(
    previous: dict, current: dict, *, rel_tol: float = DEFAULTS["rel_tol"], abs_tol: float = DEFAULTS["abs_tol"]
) -> list[FieldChange]:
    """Mapped vehicle fields (``vehicle_inputs`` of each document) whose value differs, in key order.

    Documents without ``vehicle_inputs`` (runs written before it existed) give no field changes; the
    input-file sha256 changes still tell which file changed.
    """
    fa, fb = previous.get("vehicle_inputs") or {}, current.get("vehicle_inputs") or {}
    if not fa or not fb:
        return []
    out = []
    for key in sorted(set(fa) | set(fb)):
        a, b = fa.get(key), fb.get(key)
        va, vb = (None if a is None else a.get("value")), (None if b is None else b.get("value"))
        if a is not None and b is not None and _equal(va, vb, rel_tol, abs_tol) and a.get("path") == b.get("path"):
            continue
        ref = b if b is not None else a
        assert ref is not None  # the key came from fa or fb
        out.append(FieldChange(key, ref.get("path", ""), va, vb, ref.get("unit", "")))
    return out


def run_label(doc: dict | None) -> str:
    """``"<run name> (<time>)"`` of the run that wrote ``doc`` (``"unnamed run"`` when unrecorded)."""
    run = (doc or {}).get("run") or {}
    name = run.get("name") or "unnamed run"
    return f"{name} ({run['time']})" if run.get("time") else name


def list_runs(out_dir: str | os.PathLike) -> list[Path]:
    """The archived runs of a car output folder (``history/*.json``), oldest first (by file time)."""
    hist = Path(out_dir) / DEFAULTS["history_dir"]
    files = [f for f in hist.glob("*.json") if f.is_file()]
    return sorted(files, key=lambda f: (f.stat().st_mtime_ns, f.name))


def _is_number(v: object) -> TypeGuard[int | float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _equal(a, b, rel_tol: float, abs_tol: float) -> bool:
    if _is_number(a) and _is_number(b):
        if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
            return True
        return math.isclose(a, b, rel_tol=rel_tol, abs_tol=abs_tol)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y, rel_tol, abs_tol) for x, y in zip(a, b))
    return a == b


def load_run(run: str | os.PathLike) -> dict:
    """Read one run's ``parameters.json``.

    Parameters
    ----------
    run : path
        The ``parameters.json`` file, a car output folder holding one (``out/<car>``), an output root
        holding exactly one car folder (``out``), or an archived run (``out/<car>/history/<run>.json``).

    Raises
    ------
    InputFileError
        Nothing found there, several cars in an output root, or not a parameters document.
    """
    p = Path(run)
    if p.is_dir():
        if (p / "parameters.json").is_file():
            p = p / "parameters.json"
        else:
            found = sorted(p.glob("*/parameters.json"))
            if len(found) != 1:
                what = (
                    "no car folder with parameters.json"
                    if not found
                    else f"{len(found)} car folders ({', '.join(f.parent.name for f in found)}); name one"
                )
                raise InputFileError(f"{what}; expected a parameters.json or an out/<car> folder", p)
            p = found[0]
    elif not p.is_file():
        raise InputFileError("run not found; expected a parameters.json file or an out/<car> folder", p)
    try:
        doc = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(f"not valid JSON: {exc}", p) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("stages"), dict):
        raise InputFileError("no 'stages' object; expected a carparam parameters.json", p)
    doc.setdefault("inputs", {})
    return doc


def diff_parameters(
    a: dict, b: dict, *, rel_tol: float = DEFAULTS["rel_tol"], abs_tol: float = DEFAULTS["abs_tol"]
) -> list[ParameterChange]:
    """Parameters that differ between run ``a`` (old) and run ``b`` (new).

    Parameters
    ----------
    a, b : dict
        ``parameters.json`` documents (or just their ``{"stages": ...}``).
    rel_tol, abs_tol : float
        Numbers within ``math.isclose(rel_tol, abs_tol)`` count as equal (elementwise for curves).

    Returns
    -------
    list of ParameterChange
        In the new run's stage and parameter order; stages or parameters only in the old run come last.
        A unit change alone counts as a change.
    """
    sa, sb = a.get("stages", {}), b.get("stages", {})
    out = []
    stages = list(sb) + [s for s in sa if s not in sb]
    for stage in stages:
        pa, pb = sa.get(stage, {}), sb.get(stage, {})
        for name in list(pb) + [n for n in pa if n not in pb]:
            old, new = pa.get(name), pb.get(name)
            if old is None:
                out.append(ParameterChange(stage, name, "added", None, new.get("value"), new.get("unit", "")))
            elif new is None:
                out.append(
                    ParameterChange(
                        stage, name, "removed", old.get("value"), None, old.get("unit", ""), old.get("unit", "")
                    )
                )
            elif not (
                _equal(old.get("value"), new.get("value"), rel_tol, abs_tol)
                and old.get("unit", "") == new.get("unit", "")
            ):
                out.append(
                    ParameterChange(
                        stage,
                        name,
                        "changed",
                        old.get("value"),
                        new.get("value"),
                        new.get("unit", ""),
                        old.get("unit", ""),
                    )
                )
    return out


def diff_inputs(a: dict, b: dict) -> list[InputChange]:
    """Inputs (``inputs`` {name: sha256} of each document) whose content differs, in the new run's order."""
    ia, ib = a.get("inputs", {}) or {}, b.get("inputs", {}) or {}
    return [
        InputChange(n, ia.get(n), ib.get(n))
        for n in list(ib) + [n for n in ia if n not in ib]
        if ia.get(n) != ib.get(n)
    ]


def _sidecar_inputs(out_dir: Path, record: dict | None) -> tuple[dict, str | None] | None:
    """(inputs {name: sha}, code version) of an artefact from its sidecar, or None when unreadable."""
    if not record or "path" not in record:
        return None
    try:
        meta = json.loads((out_dir / (record["path"] + ".json")).read_text())
    except (OSError, ValueError):
        return None
    return dict(meta.get("inputs", {})), meta.get("code_version")


def stage_input_changes(
    previous: dict,
    current: dict,
    *,
    out_dir: str | os.PathLike | None = None,
    previous_out_dir: str | os.PathLike | None = None,
) -> dict:
    """Per stage, the names of the inputs that changed between two runs.

    With ``out_dir`` (the car's output folder) the answer is exact: each stage's ``parameters`` artefact
    has a sidecar listing the sha256 of every input the stage read (its files and upstream artefacts),
    and the code version of its carparam sources. The stage task lists, besides its own files, its options
    (``options.<stage>``), its key values (``values.<stage>``), each upstream result (``stage:<name>``) and,
    transitively, the inputs of its upstream stages, so a change several stages downstream is attributed to
    the input file (or option table) behind it; ``stage:`` entries are reported only when nothing else
    changed. A stage-local name is reported under the run's input name when the sha matches one; a changed
    source is ``carparam code``. Without ``out_dir`` (or without
    sidecars) every stage gets the list of changed run inputs. ``previous_out_dir`` is the previous
    run's folder when it is not ``out_dir`` (comparing runs of two output roots).

    Returns
    -------
    dict
        stage -> list of str (empty when nothing the stage reads changed).
    """
    changed_run = [c.name for c in diff_inputs(previous, current)]
    if previous.get("code_version") != current.get("code_version"):
        changed_run.append("carparam code")
    stages = list(current.get("stages", {})) + [
        s for s in previous.get("stages", {}) if s not in current.get("stages", {})
    ]
    if out_dir is None:
        return {s: list(changed_run) for s in stages}
    out_dir = Path(out_dir)
    prev_dir = out_dir if previous_out_dir is None else Path(previous_out_dir)
    by_sha: dict[str | None, str] = {}  # looked up with None for a file one run lacks
    for doc in (previous, current):
        for n, sha in (doc.get("inputs") or {}).items():
            by_sha.setdefault(sha, n)
    result = {}
    for stage in stages:
        rec_a = (previous.get("artefacts") or {}).get(stage, {}).get("parameters")
        rec_b = (current.get("artefacts") or {}).get(stage, {}).get("parameters")
        ma, mb = _sidecar_inputs(prev_dir, rec_a), _sidecar_inputs(out_dir, rec_b)
        if ma is None or mb is None:
            result[stage] = list(changed_run) if rec_a != rec_b else []
            continue
        (ia, ca), (ib, cb) = ma, mb
        names = []
        for local in list(ib) + [n for n in ia if n not in ib]:
            if ia.get(local) != ib.get(local):
                name = by_sha.get(ib.get(local)) or by_sha.get(ia.get(local)) or local
                if name not in names:
                    names.append(name)
        if ca != cb:
            names.append("carparam code")
        if any(not n.startswith("stage:") for n in names):  # name the input files, not the stages between
            names = [n for n in names if not n.startswith("stage:")]
        result[stage] = names
    return result


def format_value(value, unit: str = "", digits: int = DEFAULTS["digits"]) -> str:
    """A value as shown to people: floats to ``digits`` significant digits, curves summarised."""
    if value is None:
        return "-"
    if isinstance(value, (list, tuple)):
        nums = [v for v in value if _is_number(v)]
        if nums and len(nums) == len(value):
            text = f"[{len(value)} values, {min(nums):.{digits}g} .. {max(nums):.{digits}g}]"
        else:
            text = f"[{len(value)} values]"
    elif isinstance(value, float):
        text = f"{value:.{digits}g}"
    else:
        text = str(value)
    return f"{text} {unit}".rstrip() if unit else text


def _delta(c: ParameterChange, digits: int) -> str:
    r = c.relative_change
    if r is not None:
        return f"{r * 100:+.{max(digits - 3, 2)}g} %"
    if isinstance(c.old, (list, tuple)) and isinstance(c.new, (list, tuple)):
        if len(c.old) != len(c.new):
            return f"{len(c.old)} -> {len(c.new)} points"
        d = [abs(x - y) for x, y in zip(c.old, c.new) if _is_number(x) and _is_number(y)]
        if d:
            return f"max |change| {max(d):.{digits}g}"
    return ""


def _with_causes(changes: list[ParameterChange], causes: dict, fallback: list[str]) -> list[ParameterChange]:
    """Attach the stage's changed inputs to each change (the run's changed inputs when none is known)."""
    from dataclasses import replace

    return [replace(c, causes=tuple(causes.get(c.stage) or fallback)) for c in changes]


def attribute_changes(
    previous: dict,
    current: dict,
    *,
    out_dir: str | os.PathLike | None = None,
    previous_out_dir: str | os.PathLike | None = None,
    rel_tol: float = DEFAULTS["rel_tol"],
    abs_tol: float = DEFAULTS["abs_tol"],
) -> list[ParameterChange]:
    """:func:`diff_parameters` with each change's ``causes`` filled from :func:`stage_input_changes`."""
    fallback = [c.name for c in diff_inputs(previous, current)]
    if previous.get("code_version") != current.get("code_version"):
        fallback.append("carparam code")
    return _with_causes(
        diff_parameters(previous, current, rel_tol=rel_tol, abs_tol=abs_tol),
        stage_input_changes(previous, current, out_dir=out_dir, previous_out_dir=previous_out_dir),
        fallback,
    )


def format_field(f: FieldChange, digits: int = DEFAULTS["digits"]) -> str:
    """``key (path): old -> new unit (relative change)`` of one changed vehicle field."""
    r = f.relative_change
    rel = "" if r is None else f" ({r * 100:+.{max(digits - 3, 2)}g} %)"
    return f"{f.key} ({f.path}): {format_value(f.old, f.unit, digits)} -> {format_value(f.new, f.unit, digits)}{rel}"


def format_diff(
    changes: list[ParameterChange],
    inputs: list[InputChange] | None = None,
    *,
    fields: list[FieldChange] | None = None,
    runs: tuple[str, str] | None = None,
    digits: int = DEFAULTS["digits"],
) -> str:
    """Plain text for a terminal.

    ``runs`` = (old run label, new run label) heads the text; then the changed input files, the changed
    vehicle fields (``field key (XML path): old -> new unit``), then ``stage.name: old -> new unit
    (delta; input)`` per changed parameter.
    """
    lines = []
    if runs:
        lines += [f"old: {runs[0]}", f"new: {runs[1]}", ""]
    for i in inputs or []:
        lines.append(f"input {i.name}: {(i.old_sha256 or '-')[:12]} -> {(i.new_sha256 or '-')[:12]}")
    if inputs:
        lines.append("")
    for f in fields or []:
        lines.append("field " + format_field(f, digits))
    if fields:
        lines.append("")
    if not changes:
        lines.append("no parameter changed")
    for c in changes:
        old = format_value(c.old, c.old_unit or c.unit, digits)
        new = format_value(c.new, c.unit, digits)
        extra = [
            x
            for x in (
                _delta(c, digits),
                f"{c.kind}" if c.kind != "changed" else "",
                ("input: " + ", ".join(c.causes)) if c.causes else "",
            )
            if x
        ]
        lines.append(f"{c.stage}.{c.name}: {old} -> {new}" + (f"  ({'; '.join(extra)})" if extra else ""))
    return "\n".join(lines)


def changes_markdown(
    previous: dict | None,
    current: dict,
    *,
    out_dir: str | os.PathLike | None = None,
    digits: int = DEFAULTS["digits"],
    rel_tol: float = DEFAULTS["rel_tol"],
) -> str:
    """Markdown "what changed since the previous run of this car".

    Parameters
    ----------
    previous : dict or None
        The previous run's ``parameters.json`` document (read BEFORE it is overwritten), or None for the
        first run.
    current : dict
        This run's document.
    out_dir : path, optional
        The car's output folder: attributes each change to the stage inputs that changed (see
        :func:`stage_input_changes`).
    rel_tol : float
        Significance threshold: relative changes at or below it are not listed [-].

    Returns
    -------
    str
        A ``## Changes since the previous run`` section naming the previous run (name and time), the
        changed input files (old and new sha256, 12 digits), the changed vehicle fields (mapping key,
        XML path, old, new, unit, relative change), then a table parameter | old | new | relative
        change | input that changed.
    """
    head = "## Changes since the previous run"
    if previous is None:
        return f"{head}\n\nFirst run of this car in this output folder: nothing to compare with.\n"
    inputs = diff_inputs(previous, current)
    changes = attribute_changes(previous, current, out_dir=out_dir, rel_tol=rel_tol)
    fields = diff_fields(previous, current, rel_tol=rel_tol)
    lines = [head, "", f"Previous run: **{run_label(previous)}**; significance threshold {rel_tol:g} (relative).", ""]
    if inputs:
        lines += ["| input | previous sha256 | new sha256 |", "|---|---|---|"]
        lines += [f"| {i.name} | `{(i.old_sha256 or '-')[:12]}` | `{(i.new_sha256 or '-')[:12]}` |" for i in inputs]
        lines.append("")
    else:
        lines += ["No input file changed.", ""]
    if fields:
        lines += ["| vehicle field | XML path | old | new | unit | relative change |", "|---|---|---|---|---|---|"]
        for f in fields:
            r = f.relative_change
            lines.append(
                f"| {f.key} | `{f.path}` | {format_value(f.old, '', digits)} | "
                f"{format_value(f.new, '', digits)} | {f.unit} | "
                f"{'-' if r is None else f'{r * 100:+.{max(digits - 3, 2)}g} %'} |"
            )
        lines.append("")
    if previous.get("code_version") != current.get("code_version"):
        lines += [f"carparam code: `{previous.get('code_version')}` -> `{current.get('code_version')}`", ""]
    if not changes:
        lines.append("No parameter changed.")
        return "\n".join(lines) + "\n"
    lines += ["| parameter | old | new | relative change | input that changed |", "|---|---|---|---|---|"]
    for c in changes:
        kind = "" if c.kind == "changed" else f" ({c.kind})"
        lines.append(
            f"| {c.stage}.{c.name}{kind} | {format_value(c.old, c.old_unit or c.unit, digits)} | "
            f"{format_value(c.new, c.unit, digits)} | {_delta(c, digits)} | "
            f"{', '.join(c.causes) or '-'} |"
        )
    return "\n".join(lines) + "\n"


def read_previous_run(out_dir: str | os.PathLike) -> dict | None:
    """The ``parameters.json`` document in ``out_dir`` (call BEFORE a new run overwrites it), or None.

    A missing or unreadable file (first run, or a corrupt file) gives None, not an error: the
    "changes since the previous run" then says it is the first run.
    """
    try:
        return load_run(Path(out_dir) / "parameters.json")
    except InputFileError:
        return None


def archive_run(out_dir: str | os.PathLike, doc: dict, run_name: str) -> Path:
    """Keep a copy of a run's document as ``<out_dir>/history/<run_name>.json`` (atomic) for ``carparam diff``."""
    from carparam.io.atomic import atomic_write_text

    safe = "".join(ch if ch.isalnum() or ch in "-_." else "-" for ch in str(run_name))
    hist = Path(out_dir) / DEFAULTS["history_dir"]
    # run names need not be unique (``f3-ref 2026-12-24 01:43`` for two runs in one minute): never
    # overwrite an earlier run's archive
    path, n = hist / f"{safe}.json", 1
    while path.exists():
        n += 1
        path = hist / f"{safe}-{n}.json"
    return atomic_write_text(path, json.dumps(doc, indent=1))
