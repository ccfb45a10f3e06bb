"""Print the parameter differences between two runs.

    python -m flows.diff RUN_A RUN_B [--out out] [--json] [--rel-tol 1e-12]
    carparam diff RUN_A RUN_B

RUN is a ``parameters.json`` file, a car output folder (``out/<car>``), or the name of an archived run
(``out/<car>/history/<name>.json``, looked up under ``--out``). Prints the changed input files, then one
line per changed parameter: ``stage.name: old unit -> new unit (relative change; input that changed)``.
Exit status: 0 (differences or not), 2 for a run that cannot be read.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from carparam.errors import CarparamError, InputFileError
from carparam.rundiff import DEFAULTS, attribute_changes, diff_inputs, format_diff, load_run

__all__ = ["resolve_run", "diff_runs", "main"]


def resolve_run(run: str, out_root: str | Path = "out") -> tuple[dict, Path]:
    """Load a run: (its document, the car output folder its artefact paths are relative to)."""
    p = Path(run)
    if not p.exists():
        hits = sorted(Path(out_root).glob(f"*/{DEFAULTS['history_dir']}/{run}*.json"))
        if len(hits) == 1:
            p = hits[0]
        elif len(hits) > 1:
            raise InputFileError(f"run name {run!r} is ambiguous: {', '.join(h.stem for h in hits)}", out_root)
    doc = load_run(p)
    f = p if p.is_file() else None
    if f is None:
        f = p / "parameters.json" if (p / "parameters.json").is_file() else next(iter(p.glob("*/parameters.json")))
    car_dir = f.parent.parent if f.parent.name == DEFAULTS["history_dir"] else f.parent
    return doc, car_dir


def diff_runs(run_a: str, run_b: str, *, out_root: str | Path = "out", rel_tol: float = DEFAULTS["rel_tol"]):
    """(parameter changes with their causes, input changes) from run A (old) to run B (new)."""
    a, dir_a = resolve_run(run_a, out_root)
    b, dir_b = resolve_run(run_b, out_root)
    changes = attribute_changes(a, b, out_dir=dir_b, previous_out_dir=dir_a, rel_tol=rel_tol)
    return changes, diff_inputs(a, b)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="carparam diff", description=__doc__.splitlines()[0])
    ap.add_argument("run_a", metavar="RUN_A", help="old run: parameters.json, out/<car> folder or archived run name")
    ap.add_argument("run_b", metavar="RUN_B", help="new run (same forms)")
    ap.add_argument("--out", default="out", help="output root where archived run names are looked up")
    ap.add_argument("--rel-tol", type=float, default=DEFAULTS["rel_tol"],
                    help="relative tolerance under which numbers count as equal (default: %(default)g)")
    ap.add_argument("--json", action="store_true", help="print the changes as JSON")
    args = ap.parse_args(argv)
    try:
        changes, inputs = diff_runs(args.run_a, args.run_b, out_root=args.out, rel_tol=args.rel_tol)
    except CarparamError as exc:
        print(f"carparam diff: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"inputs": [i.__dict__ for i in inputs], "parameters": [c.to_json() for c in changes]},
                         indent=1))
    else:
        print(format_diff(changes, inputs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
