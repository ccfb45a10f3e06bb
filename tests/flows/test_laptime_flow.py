"""The lap-time command (plain Python by default, the Prefect flow with --prefect) on a synthetic workbook."""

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


def _run(*args, env=None, module="flows.laptime"):
    env = dict(env or os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
    return subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=600, env=env, cwd=REPO
    )


def test_laptime_command_line_writes_lap_beside_the_workbook(tmp_path):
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


def test_laptime_missing_parameter_exits_with_one_message(tmp_path):
    folder = _workbook(tmp_path / "out" / "synthetic")
    doc = json.loads((folder / "parameters.json").read_text())
    del doc["stages"]["static"]["yaw_inertia"]
    (folder / "parameters.json").write_text(json.dumps(doc))
    proc = _run("--car", str(folder), "--track", "data/tracks/carparam_park.csv")
    assert proc.returncode == 1
    assert "stages.static.yaw_inertia missing (produced by [experiments.static] (static.fmu))" in proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("carparam: error: ")


def test_bad_track_is_one_line_with_file_and_line_before_any_model_work(tmp_path):
    bad = tmp_path / "comma.csv"
    bad.write_text("# exported with a German locale\n# x_m,y_m,w_tr_right_m,w_tr_left_m\n12,5;3,0;5,0;5,0\n")
    folder = tmp_path / "no-model"
    folder.mkdir()
    (folder / "parameters.json").write_text("{}")  # reading a model from it would fail otherwise
    proc = _run("laptime", "--car", str(folder), "--track", str(bad), module="carparam.command")
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.startswith(f"carparam: error: {bad}:3: 5 fields in '12,5;3,0;5,0;5,0'")
    assert "decimal commas" in proc.stderr and proc.stderr.count("\n") == 1


def test_plain_command_imports_neither_prefect_nor_torch(tmp_path):
    folder = _workbook(tmp_path / "out" / "synthetic")
    code = (
        "import sys; from flows.lap_command import main; "
        f"rc = main(['--car', {str(folder)!r}, '--track', 'data/tracks/carparam_park.csv', '--spacing', '5']); "
        "bad = [m for m in ('prefect', 'torch') if m in sys.modules]; "
        "print('imported', bad); sys.exit(rc or bool(bad))"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
    env.pop("PREFECT_API_URL", None)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env=env, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
    assert "imported []" in proc.stdout


def test_prefect_without_a_server_is_one_line_naming_the_address(tmp_path):
    folder = _workbook(tmp_path / "out" / "synthetic")
    env = dict(os.environ, PREFECT_API_URL="http://127.0.0.1:9/api")
    proc = _run("--car", str(folder), "--track", "data/tracks/carparam_park.csv", "--prefect", env=env)
    assert proc.returncode == 1
    assert proc.stderr.startswith("carparam: error: --prefect: no Prefect server answers at http://127.0.0.1:9/api")
    assert "make server" in proc.stderr and proc.stderr.count("\n") == 1


def test_prefect_flow_on_a_running_server(prefect_server, tmp_path):
    folder = _workbook(tmp_path / "out" / "synthetic")
    proc = _run(
        "laptime",
        "--car",
        str(folder),
        "--track",
        "data/tracks/carparam_park.csv",
        "--spacing",
        "5",
        "--prefect",
        module="carparam.command",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((folder / "laptime" / "carparam_park" / "summary.json").read_text())
    assert f"lap time {summary['lap_time']:.3f} s" in proc.stdout
