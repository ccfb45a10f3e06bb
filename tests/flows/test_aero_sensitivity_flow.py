"""The aero sensitivity flow from its command line: one network per node count, table and plot."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def test_sensitivity_flow_command_line(prefect_server, car_copy, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "flows.aero_sensitivity",
            "--car",
            str(car_copy),
            "--out",
            str(out),
            "--nodes",
            "8",
            "16",
            "--sizes",
            "64",
            "128",
            "--max-iterations",
            "3",
            "--lbfgs-iterations",
            "5",
            "--jobs",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=dict(os.environ),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    folder = out / "f3-ref" / "artefacts" / "aero_sensitivity"
    tables = [p for p in folder.glob("*.csv")]
    assert len(tables) == 1 and list(folder.glob("*.png"))
    rows = list(csv.DictReader(tables[0].open()))
    assert [r["study"] for r in rows] == ["neurons", "neurons", "training_size", "training_size"]
    assert [int(float(r["nodes"])) for r in rows] == [8, 16, 100, 100]  # the size sweep uses car.toml's 2 x 100
    assert [int(float(r["n_interior_points"])) for r in rows] == [16384, 16384, 64, 128]
    assert all(0 < float(r["training_time_s"]) for r in rows)
    assert all(0 < float(r["offgrid_p99_pct"]) <= float(r["offgrid_max_pct"]) for r in rows)


def test_sensitivity_flow_missing_car_folder_exits_non_zero(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "flows.aero_sensitivity", "--car", str(tmp_path / "nope")],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ),
    )
    assert proc.returncode != 0
    assert "car folder does not exist" in proc.stderr
