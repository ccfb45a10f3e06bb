"""The lap-time flow from its command line, on a synthetic workbook folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "physics"))

from synthetic_car import synthetic_doc, synthetic_network  # noqa: E402


def _workbook(folder: Path) -> Path:
    folder.mkdir(parents=True)
    (folder / "parameters.json").write_text(json.dumps(synthetic_doc()))
    synthetic_network().save(folder / "aero_nn.json")
    return folder


def _run(*args):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
    return subprocess.run(
        [sys.executable, "-m", "flows.laptime", *args], capture_output=True, text=True, timeout=600, env=env, cwd=REPO
    )


def test_laptime_command_line_writes_lap_beside_the_workbook(prefect_server, tmp_path):
    folder = _workbook(tmp_path / "out" / "synthetic")
    proc = _run("--car", str(folder), "--track", "data/tracks/carparam_park.csv", "--sectors", "1500,3500")
    assert proc.returncode == 0, proc.stderr[-3000:]
    lap_dir = folder / "laptime" / "carparam_park"
    summary = json.loads((lap_dir / "summary.json").read_text())
    assert len(summary["sector_times"]) == 3
    assert abs(sum(summary["sector_times"]) - summary["lap_time"]) < 1e-9
    assert summary["sector_boundaries"] == [1500.0, 3500.0]
    assert f"lap time {summary['lap_time']:.3f} s" in proc.stdout
    header = (lap_dir / "lap.csv").read_text().splitlines()[0]
    assert header.startswith("s_m,time_s,speed_m_s,ax_m_s2,ay_m_s2,gear")
    assert (lap_dir / "speed_trace.png").stat().st_size > 1000 and (lap_dir / "ggv.png").stat().st_size > 1000


def test_laptime_missing_parameter_exits_with_one_message(prefect_server, tmp_path):
    folder = _workbook(tmp_path / "out" / "synthetic")
    doc = json.loads((folder / "parameters.json").read_text())
    del doc["stages"]["static"]["yaw_inertia"]
    (folder / "parameters.json").write_text(json.dumps(doc))
    proc = _run("--car", str(folder), "--track", "data/tracks/carparam_park.csv")
    assert proc.returncode == 1
    assert "stages.static.yaw_inertia missing (produced by [experiments.static] (static.fmu))" in proc.stderr
