"""Issue 14 at flow level: strict inputs stop ``python -m flows.full_car`` with one message, exit 1,
nothing written outside ``--out`` and the previous outputs byte-identical.

The previous outputs are stand-in files with known bytes (every case fails before any stage writes,
so a full good run first would only cost time); the command runs as a subprocess against the test
session's Prefect server.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
OUTPUT_NAMES = ("parameters.xlsx", "parameters.json", "aero_nn.json", "report.html")


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


def _typo_experiment(car: Path):
    _edit(car / "car.toml", "[experiments.suspension_rear]", "[experiments.suspension_raer]")


def _escaping_id(car: Path):
    _edit(car / "car.toml", 'id = "f3-ref"', 'id = "../../x"')


def _tyre_outside(car: Path):
    _edit(car / "vehicle.xml", 'file="tyres/front.tir"', 'file="' + "../" * 24 + 'etc/passwd"')


def _truncated_tyre(car: Path):
    tir = car / "tyres" / "front.tir"
    text = tir.read_text()
    tir.write_text(text[: text.index("\nPEY1 ") + 1])


def _misspelt_xml_element(car: Path):
    _edit(car / "vehicle.xml", "<heave_spring rate_unit", "<heave_sprng rate_unit")


CASES = {
    "experiment typo": (
        _typo_experiment,
        r"no stage runs an experiment named 'suspension_raer'; closest: suspension_rear",
    ),
    "car id escaping --out": (_escaping_id, r"\[car\] id = '\.\./\.\./x'; expected lower-case letters"),
    "tyre path outside the car": (_tyre_outside, r"resolves to /etc/passwd, outside the car folder"),
    "truncated .tir": (
        _truncated_tyre,
        r"front\.tir \(FITTYP 6, MF5\.2\) lacks \d+ required key\(s\): "
        r"\[LATERAL_COEFFICIENTS\] PEY1, ",
    ),
    "misspelt XML element": (
        _misspelt_xml_element,
        r"<heave_sprng>: element not known to the mapping .*"
        r"closest: heave_spring",
    ),
}


def _snapshot(root: Path) -> dict[str, str]:
    """Every path under ``root`` with its sha256, except the stage cache and artefacts of the car's output
    folder (a stage that ran beside the failing one may cache its own result; that is not an output)."""
    skip = ("nest/out/f3-ref/.cache", "nest/out/f3-ref/artefacts")
    return {
        rel: (hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir")
        for p in sorted(root.rglob("*"))
        if not (rel := str(p.relative_to(root))).startswith(skip)
    }


@pytest.mark.parametrize("case", list(CASES))
def test_strict_input_stops_the_flow_and_keeps_the_outputs(prefect_server, car_copy, tmp_path, case):
    import re

    edit, message = CASES[case]
    edit(car_copy)
    out = tmp_path / "nest" / "out"
    previous = out / "f3-ref"
    previous.mkdir(parents=True)
    for name in OUTPUT_NAMES:
        (previous / name).write_bytes(f"previous {name}\n".encode() * 100)
    before = _snapshot(tmp_path)
    env = dict(os.environ, PYTHONPATH=f"{REPO / 'src'}{os.pathsep}{REPO}")
    res = subprocess.run(
        [sys.executable, "-m", "flows.full_car", "--car", str(car_copy), "--out", str(out)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    text = res.stdout + res.stderr
    assert res.returncode == 1, text[-3000:]
    line = next((ln for ln in res.stderr.splitlines() if ln.startswith("carparam: error: ")), None)
    assert line is not None, text[-3000:]
    assert re.search(message, line), line
    assert "root:x:" not in text and "/bin/bash" not in text  # nothing of a foreign file echoed
    assert _snapshot(tmp_path) == before  # previous outputs byte-identical, nothing new
