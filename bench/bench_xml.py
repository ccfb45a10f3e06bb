"""Benchmark of the hardened XML reader (carparam.io.xmlsafe) against stdlib ElementTree.

    python bench/bench_xml.py [--sizes 1 10 50]

For each size (MB) a copy of the reference vehicle.xml whose ``<aero>`` Cx table is grown to that
size (one large element: the case that was quadratic) is parsed by

* ``xml.etree.ElementTree.parse`` (C accelerated, no line numbers, no DTD/entity refusal),
* ``carparam.io.xmlsafe.parse_xml_bytes`` (line numbers kept, DTD/entities refused), cold,
* ``carparam.io.xmlsafe.parse_xml`` a second time on the same file (memo hit: read + sha256 only),

and, on small files only (``--quadratic-sizes``, default 1 2 4 MB), the previous reader's per-chunk
string concatenation (quadratic: its time grows with the square of the element's size).
Every ratio is measured side by side in this one run. Target: 50 MB in under 2 s.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import xml.etree.ElementTree as ET
import xml.parsers.expat as expat
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
XML = REPO / "data" / "cars" / "f3-ref" / "vehicle.xml"


def _grown(size_mb: float, folder: Path) -> Path:
    text = XML.read_text()
    start = text.index('<table name="Cx" unit="m2">') + len('<table name="Cx" unit="m2">')
    end = text.index("</table>", start)
    rows = text[start:end]
    need = int(size_mb * 1e6) - len(text)
    body = rows * max(1, need // len(rows) + 1)
    out = folder / f"vehicle_{size_mb:g}MB.xml"
    out.write_text(text[:start] + body + text[end:])
    return out


def _quadratic_reference(data: bytes):
    """The previous reader's text handling: ``el.text = el.text + chunk`` per expat chunk."""
    stack, root = [], []
    parser = expat.ParserCreate()

    def start(tag, attrs):
        el = ET.Element(tag, attrs)
        (stack[-1].append(el) if stack else root.append(el))
        stack.append(el)

    def chars(text):
        el = stack[-1]
        if len(el):
            el[-1].tail = (el[-1].tail or "") + text
        else:
            el.text = (el.text or "") + text

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: stack.pop()
    parser.CharacterDataHandler = chars
    parser.Parse(data, True)
    return root[0]


def _best(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> int:
    from carparam.io.xmlsafe import clear_xml_cache, parse_xml, parse_xml_bytes

    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=[1.0, 10.0, 50.0])
    ap.add_argument("--quadratic-sizes", type=float, nargs="*", default=[1.0, 2.0, 4.0])
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} CPUs; best of 3 (1 for the quadratic reader)")
    print(f"{'size':>8} {'ElementTree':>12} {'xmlsafe':>10} {'ratio':>7} {'memo hit':>9} {'quadratic':>10}")
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.quadratic_sizes:
            data = _grown(size, Path(tmp)).read_bytes()
            t_et = _best(lambda: ET.fromstring(data))
            t_safe = _best(lambda: parse_xml_bytes(data))
            t0 = time.perf_counter()
            _quadratic_reference(data)
            t_quad = time.perf_counter() - t0
            print(
                f"{len(data) / 1e6:6.1f}MB {t_et:11.3f}s {t_safe:9.3f}s {t_safe / t_et:6.1f}x {'':>9} "
                f"{t_quad:9.2f}s  (previous reader: {t_quad / t_safe:.0f}x xmlsafe)"
            )
        for size in args.sizes:
            path = _grown(size, Path(tmp))
            data = path.read_bytes()
            mb = len(data) / 1e6
            t_et = _best(lambda: ET.parse(path))
            t_safe = _best(lambda: parse_xml_bytes(data, str(path)))
            clear_xml_cache()
            parse_xml(path)
            t_hit = _best(lambda: parse_xml(path))
            quad = "-"
            assert parse_xml_bytes(data).root.find("aero/table").text == ET.fromstring(data).find("aero/table").text
            print(f"{mb:6.1f}MB {t_et:11.3f}s {t_safe:9.3f}s {t_safe / t_et:6.1f}x {t_hit:8.3f}s {quad:>10}")
            if mb >= 49 and t_safe >= 2.0:
                ok = False
                print(f"  target missed: {mb:.0f} MB took {t_safe:.2f} s (target < 2 s)")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
