"""Compare the parameter values of two runs across the key renames of the stage contract (issue 16).

    python tools/compare_parameters.py OLD/parameters.json NEW/parameters.json [--rel-tol 1e-12]

Every old key is looked up under its new name (``RENAMES``); prints each renamed key, every value
that differs beyond the tolerance, and the keys only in one run. Exit 0 when every old value is
found with the same value (keys dropped on purpose are listed in ``DROPPED``), 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

AXLES = ("front", "rear")
ELEMENTS = ("corner_damper", "torsion_bar", "heave_spring", "heave_damper", "arb")


def _renames() -> dict:
    """(stage, old key) -> new key."""
    out = {}
    for a in AXLES:
        for ch in ("fx", "fy"):
            for k in ("B", "C", "D", "E", "D0", "D1", "dD_dFz"):
                out[("tyre", f"{a}_{ch}_{k}")] = f"{ch}_{k}_{a}"
            out[("tyre", f"{a}_{ch}_rms_error_pct")] = f"{ch}_rms_error_{a}"
            out[("tyre", f"{a}_{ch}_max_error_pct")] = f"{ch}_max_error_{a}"
            out[("tyre", f"{a}_{ch}_offset_n")] = f"{ch}_offset_{a}"
            out[("tyre", f"{a}_{ch}_even_part_max_n")] = f"{ch}_even_part_max_{a}"
        for old, new in (
            ("wheel_load_n", "wheel_load"),
            ("camber_rad", "camber"),
            ("unloaded_radius_m", "unloaded_radius"),
            ("loaded_radius_m", "loaded_radius"),
            ("rolling_radius_m", "rolling_radius"),
        ):
            out[("tyre", f"{a}_{old}")] = f"{new}_{a}"
        for e in ELEMENTS:
            out[("suspension", f"{a}_{e}")] = f"{e}_{a}"
    return out


RENAMES = _renames()
#: old keys removed on purpose: (stage, key) -> where the value is now
DROPPED = {
    ("static", "static_camber_front"): "tyre.camber_front (a vehicle input of the tyre stage)",
    ("static", "static_camber_rear"): "tyre.camber_rear (a vehicle input of the tyre stage)",
}


def _same(a, b, rel_tol: float) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=rel_tol, abs_tol=0.0) or (a != a and b != b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y, rel_tol) for x, y in zip(a, b))
    return a == b


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rel-tol", type=float, default=1e-12)
    ap.add_argument(
        "--ignore-stage",
        action="append",
        default=[],
        help="stage whose values are not compared (e.g. a run-to-run varying one)",
    )
    args = ap.parse_args(argv)
    old = json.load(open(args.old))["stages"]
    new = json.load(open(args.new))["stages"]
    bad, renamed, compared = [], [], 0
    for stage, params in old.items():
        for key, entry in params.items():
            if (stage, key) in DROPPED:
                print(f"dropped  {stage}.{key} -> {DROPPED[(stage, key)]}")
                continue
            nkey = RENAMES.get((stage, key), key)
            if nkey != key:
                renamed.append(f"{stage}.{key} -> {stage}.{nkey}")
            got = new.get(stage, {}).get(nkey)
            if got is None:
                bad.append(f"missing  {stage}.{key} (looked for {stage}.{nkey})")
                continue
            compared += 1
            if stage in args.ignore_stage:
                continue
            if not _same(entry["value"], got["value"], args.rel_tol) or entry.get("unit") != got.get("unit"):
                bad.append(
                    f"differs  {stage}.{key}: {entry['value']!r} {entry.get('unit')} -> "
                    f"{got['value']!r} {got.get('unit')}"
                )
    old_keys = {(s, RENAMES.get((s, k), k)) for s, p in old.items() for k in p}
    added = [f"{s}.{k}" for s, p in new.items() for k in p if (s, k) not in old_keys]
    print(f"renamed ({len(renamed)}):")
    print("\n".join(f"  {r}" for r in renamed))
    print(f"added ({len(added)}): {', '.join(added)}")
    print(f"compared {compared} old parameters; {len(bad)} problems")
    print("\n".join(bad))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
