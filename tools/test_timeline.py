"""Each pytest-xdist worker's test files in the order it ran them, from a ``CARPARAM_TEST_TIMELINE`` file.

    CARPARAM_TEST_TIMELINE=/tmp/timeline.jsonl make test
    .venv/bin/python tools/test_timeline.py /tmp/timeline.jsonl [--top 15] [--write-durations tests/durations.json]

Per worker: every file's start and end [s from the first test's start, any worker] and its busy time
(the sum of its tests' wall times, set-up and teardown included), then the worker's total busy time and
its end; the run's end is the latest worker end, the critical path the worker that ends last.
``--write-durations`` writes every file's busy time [s], the order tests/conftest.py runs the files in
(slowest first); a timeline of one whole run (``make test``) gives every file.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path


def read_timeline(path: Path) -> list[dict]:
    """The timeline's records (``worker``, ``test``, ``start``, ``end`` [s since the epoch])."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def per_worker(records: list[dict]) -> dict[str, list[tuple[str, float, float, float]]]:
    """worker -> [(file, start [s], end [s], busy [s])] in the order the worker started the files."""
    t0 = min(r["start"] for r in records)
    files: dict[str, dict[str, list[float]]] = defaultdict(dict)
    for r in sorted(records, key=lambda r: r["start"]):
        name = r["test"].split("::", 1)[0]
        span = files[r["worker"]].setdefault(name, [r["start"] - t0, r["end"] - t0, 0.0])
        span[1] = max(span[1], r["end"] - t0)
        span[2] += r["end"] - r["start"]
    return {w: [(f, s, e, b) for f, (s, e, b) in spans.items()] for w, spans in sorted(files.items())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("timeline", type=Path)
    ap.add_argument("--top", type=int, default=15, help="slowest tests to list [count]")
    ap.add_argument("--write-durations", type=Path, help="JSON file: test file -> busy time [s]")
    args = ap.parse_args(argv)
    records = read_timeline(args.timeline)
    if args.write_durations:
        busy = {f: round(b, 1) for spans in per_worker(records).values() for f, _, _, b in spans}
        text = json.dumps(dict(sorted(busy.items(), key=lambda kv: (-kv[1], kv[0]))), indent=1) + "\n"
        tmp = args.write_durations.with_name(args.write_durations.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(args.write_durations)
    for worker, spans in per_worker(records).items():
        busy = sum(b for *_, b in spans)
        end = max(e for _, _, e, _ in spans)
        print(f"{worker}: {len(spans)} files, busy {busy:.0f} s, ends at {end:.0f} s")
        for name, start, stop, b in spans:
            if b >= 5.0:
                print(f"  {start:7.0f} .. {stop:7.0f} s  busy {b:6.1f} s  {name}")
    print(f"slowest {args.top} tests [s]:")
    for r in sorted(records, key=lambda r: r["start"] - r["end"])[: args.top]:
        print(f"  {r['end'] - r['start']:6.1f}  {r['worker']}  {r['test']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
