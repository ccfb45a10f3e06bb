"""Print the differences between two runs: vehicle fields, input files and parameters.

    python -m flows.diff RUN_A RUN_B [--out out] [--json] [--threshold 1e-6]
    carparam diff RUN_A RUN_B

RUN is a ``parameters.json`` file, a car output folder (``out/<car>``), or the name of an archived run
(``out/<car>/history/<name>.json``, looked up under ``--out``; a unique prefix is enough). Prints the two
runs (name and time), the changed input files, the changed vehicle fields (mapping key, XML path, old and
new value, unit), then one line per changed parameter: ``stage.name: old unit -> new unit (relative
change; input that changed)``. Changes at or below ``--threshold`` (relative) are not listed.

Exit status, like ``diff``: 0 no parameter or field differs, 1 some differ, 2 a run cannot be read
(an unknown run name lists the archived runs). A closed pipe (``| head``) ends the output quietly.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from carparam.errors import CarparamError, InputFileError
from carparam.runs.diff import (
    DEFAULTS,
    attribute_changes,
    diff_fields,
    diff_inputs,
    format_diff,
    list_runs,
    load_run,
    run_label,
)

__all__ = ["resolve_run", "diff_runs", "RunDiff", "main"]


def _archived(out_root: Path) -> list[Path]:
    return [f for car in sorted(p for p in Path(out_root).glob("*") if p.is_dir()) for f in list_runs(car)]


def resolve_run(run: str, out_root: str | Path = "out") -> tuple[dict, Path]:
    """Load a run: (its document, the car output folder its artefact paths are relative to).

    Raises
    ------
    InputFileError
        Not a file, folder or archived run name (the message lists the archived runs under
        ``out_root``), or an ambiguous name.
    """
    p = Path(run)
    if not p.exists():
        archived = _archived(Path(out_root))
        hits = [h for h in archived if h.stem == run] or [h for h in archived if h.stem.startswith(run)]
        if len(hits) == 1:
            p = hits[0]
        elif len(hits) > 1:
            raise InputFileError(f"run name {run!r} is ambiguous: {', '.join(h.stem for h in hits)}", out_root)
        else:
            names = ", ".join(f"{h.parent.parent.name}/{h.stem}" for h in archived) or "none"
            raise InputFileError(
                f"run {run!r} not found: not a parameters.json, an out/<car> folder nor an "
                f"archived run name; archived runs under {out_root}: {names}",
                p,
            )
    doc = load_run(p)
    f = p if p.is_file() else None
    if f is None:
        f = p / "parameters.json" if (p / "parameters.json").is_file() else next(iter(p.glob("*/parameters.json")))
    car_dir = f.parent.parent if f.parent.name == DEFAULTS["history_dir"] else f.parent
    return doc, car_dir


class RunDiff:
    """Everything that differs from run A (old) to run B (new)."""

    def __init__(self, a: dict, b: dict, parameters: list, inputs: list, fields: list):
        self.a, self.b = a, b
        self.parameters = parameters  #: list of ParameterChange (causes filled)
        self.inputs = inputs  #: list of InputChange
        self.fields = fields  #: list of FieldChange

    @property
    def differs(self) -> bool:
        """True when a parameter or a vehicle field differs (the exit status 1 of ``carparam diff``)."""
        return bool(self.parameters or self.fields)

    def to_json(self) -> dict:
        return {
            "old_run": self.a.get("run"),
            "new_run": self.b.get("run"),
            "inputs": [i.__dict__ for i in self.inputs],
            "fields": [f.to_json() for f in self.fields],
            "parameters": [c.to_json() for c in self.parameters],
        }

    def text(self) -> str:
        return format_diff(
            self.parameters, self.inputs, fields=self.fields, runs=(run_label(self.a), run_label(self.b))
        )


def diff_runs(run_a: str, run_b: str, *, out_root: str | Path = "out", rel_tol: float = DEFAULTS["rel_tol"]) -> RunDiff:
    """The differences from run A (old) to run B (new); ``rel_tol`` is the significance threshold [-]."""
    a, dir_a = resolve_run(run_a, out_root)
    b, dir_b = resolve_run(run_b, out_root)
    changes = attribute_changes(a, b, out_dir=dir_b, previous_out_dir=dir_a, rel_tol=rel_tol)
    return RunDiff(a, b, changes, diff_inputs(a, b), diff_fields(a, b, rel_tol=rel_tol))


def _print(text: str) -> None:
    """Print, ending quietly (exit status kept) when the reader closed the pipe (``| head``)."""
    try:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        # the interpreter would flush again at exit and complain: point stdout at /dev/null
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="carparam diff", description=__doc__.splitlines()[0])
    ap.add_argument("run_a", metavar="RUN_A", help="old run: parameters.json, out/<car> folder or archived run name")
    ap.add_argument("run_b", metavar="RUN_B", help="new run (same forms)")
    ap.add_argument("--out", default="out", help="output root where archived run names are looked up")
    ap.add_argument(
        "--threshold",
        "--rel-tol",
        dest="threshold",
        type=float,
        default=DEFAULTS["rel_tol"],
        help="significance threshold: relative changes at or below it are not listed (default: %(default)g)",
    )
    ap.add_argument("--json", action="store_true", help="print the changes as JSON")
    args = ap.parse_args(argv)
    if not args.threshold >= 0:
        print(f"carparam diff: error: --threshold {args.threshold!r}; expected a number >= 0", file=sys.stderr)
        return 2
    try:
        d = diff_runs(args.run_a, args.run_b, out_root=args.out, rel_tol=args.threshold)
    except CarparamError as exc:
        print(f"carparam diff: error: {exc}", file=sys.stderr)
        return 2
    _print(json.dumps(d.to_json(), indent=1) if args.json else d.text())
    return 1 if d.differs else 0


if __name__ == "__main__":
    sys.exit(main())
