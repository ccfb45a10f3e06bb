"""The plain lap pipeline on a synthetic workbook folder: envelope cache, --compare, outputs."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from synthetic_car import synthetic_doc, synthetic_network

from carparam.errors import InputFileError
from carparam.laptime.pipeline import LapOptions, run_laptime

TRACK = "data/tracks/carparam_park.csv"
FAST = LapOptions(spacing_m=5.0, n_speeds=12, n_directions=24)


@pytest.fixture()
def workbook(tmp_path):
    folder = tmp_path / "out" / "synthetic"
    folder.mkdir(parents=True)
    doc = synthetic_doc()
    doc["stages"]["engine"]["drivetrain_efficiency"] = {"value": 0.92, "unit": "1"}
    (folder / "parameters.json").write_text(json.dumps(doc))
    synthetic_network().save(folder / "aero_nn.json")
    return folder


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_second_call_reads_the_envelope_from_the_cache(workbook):
    first = run_laptime(workbook, TRACK, FAST)
    cache = sorted((workbook / "laptime" / "envelope-cache").glob("*.npz"))
    assert first.envelope_cache_hits == (False,) and len(cache) == 1
    stamp, digest = cache[0].stat().st_mtime_ns, _sha(cache[0])
    second = run_laptime(workbook, TRACK, FAST)
    assert second.envelope_cache_hits == (True,)
    assert sorted((workbook / "laptime" / "envelope-cache").glob("*.npz")) == cache
    assert cache[0].stat().st_mtime_ns == stamp and _sha(cache[0]) == digest  # not rebuilt, not rewritten
    assert second.lap.lap_time_s == first.lap.lap_time_s
    # a changed workbook (content, not path) is a new key: rebuilt
    doc = json.loads((workbook / "parameters.json").read_text())
    doc["stages"]["static"]["total_mass"]["value"] = 620.0
    (workbook / "parameters.json").write_text(json.dumps(doc))
    third = run_laptime(workbook, TRACK, FAST)
    assert third.envelope_cache_hits == (False,) and third.lap.lap_time_s > first.lap.lap_time_s
    assert len(list((workbook / "laptime" / "envelope-cache").glob("*.npz"))) == 2


def test_summary_has_energy_maps_and_only_finite_numbers(workbook):
    run = run_laptime(workbook, TRACK, FAST)
    text = (workbook / "laptime" / "carparam_park" / "summary.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    summary = json.loads(text)
    e = summary["energy"]
    assert e["traction_work"] > 0 and e["engine_energy"] == pytest.approx(e["driveline_work"] / 0.92, rel=1e-12)
    assert e["fuel"] is None and "no fuel-consumption map" in e["fuel_note"]
    for name in ("track_map_speed", "track_map_gear", "speed_trace", "ggv"):
        assert (workbook / "laptime" / "carparam_park" / f"{name}.png").stat().st_size > 1000, name
    assert run.paths["summary"].endswith("summary.json")


def test_compare_overlays_the_same_track_and_gives_the_delta(workbook, tmp_path):
    run_laptime(workbook, TRACK, FAST)
    import shutil

    before = tmp_path / "before"
    shutil.copytree(workbook, before)
    doc = json.loads((workbook / "parameters.json").read_text())
    doc["stages"]["static"]["total_mass"]["value"] = 640.0  # the "setup change": heavier
    (workbook / "parameters.json").write_text(json.dumps(doc))
    after = run_laptime(workbook, TRACK, LapOptions(**{**FAST.__dict__, "compare": str(before)}))
    summary = json.loads((workbook / "laptime" / "carparam_park" / "summary.json").read_text())
    old = json.loads((before / "laptime" / "carparam_park" / "summary.json").read_text())
    assert summary["compare"]["lap_time_delta"] == pytest.approx(after.lap.lap_time_s - old["lap_time"], abs=1e-12)
    assert summary["compare"]["lap_time_delta"] > 0  # heavier: slower
    delta = np.genfromtxt(workbook / "laptime" / "carparam_park" / "compare.csv", delimiter=",", names=True)
    assert delta["time_delta_s"][0] == 0.0 and delta["time_delta_s"][-1] > 0
    assert (workbook / "laptime" / "carparam_park" / "compare.png").stat().st_size > 1000


def test_compare_with_a_lap_on_another_track_is_refused(workbook, tmp_path):
    other_track = tmp_path / "other_circuit.csv"
    th = 2 * np.pi * np.arange(300) / 300
    rows = [f"{150 * np.cos(t):.4f},{150 * np.sin(t):.4f},6,6" for t in th]
    other_track.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n")
    run_laptime(workbook, other_track, FAST)
    with pytest.raises(InputFileError, match=r"--compare: its laps are on 'other_circuit', not on 'carparam_park'"):
        run_laptime(workbook, TRACK, LapOptions(**{**FAST.__dict__, "compare": str(workbook)}))
    lap_folder = workbook / "laptime" / "other_circuit"
    with pytest.raises(InputFileError, match=r"--compare: its lap is on track 'other_circuit' \(\d+\.\d m\), this one"):
        run_laptime(workbook, TRACK, LapOptions(**{**FAST.__dict__, "compare": str(lap_folder)}))


def test_track_errors_come_before_any_model_work(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,5,5\n1;5,0,5,5\n")
    # the folder has no workbook files beyond parameters.json: a model read would fail differently
    folder = tmp_path / "car"
    folder.mkdir()
    (folder / "parameters.json").write_text("{}")
    with pytest.raises(InputFileError, match=rf"^{bad}:3: "):
        run_laptime(folder, bad, FAST)


def test_a_racing_line_on_a_track_file_without_widths_is_refused_first(tmp_path):
    """A distance/curvature file has no widths: a line option names the file and the missing columns
    before the workbook is read (the folder's empty parameters.json would fail otherwise)."""
    curv = tmp_path / "curvature_only.csv"
    s = np.linspace(0.0, 2 * np.pi * 80.0, 101)
    curv.write_text("s_m,kappa_1pm\n" + "\n".join(f"{x:.6f},{1 / 80.0:.9f}" for x in s) + "\n")
    folder = tmp_path / "car"
    folder.mkdir()
    (folder / "parameters.json").write_text("{}")
    for line in ("min-curvature", "min-time"):
        with pytest.raises(
            InputFileError,
            match=rf"^{curv}: the track has no widths \(no columns w_tr_right_m, w_tr_left_m: a distance/curvature "
            rf"file\); line '{line}' needs a centre-line file x_m,y_m,w_tr_right_m,w_tr_left_m",
        ):
            run_laptime(folder, curv, LapOptions(**{**FAST.__dict__, "line": line}))


def test_bad_lap_options_are_one_error_listing_each():
    from carparam.errors import StageError

    with pytest.raises(StageError, match=r"2 sector grip factors for 3 sectors; .*grip factor 0\.0; expected a factor"):
        LapOptions(grip_scale=0.0, sector_grip=(1.0, 0.9))
    with pytest.raises(StageError, match=r"line 'racing'; expected one of centre"):
        LapOptions(line="racing")


def test_cache_keeps_its_newest_entries(tmp_path):
    import os

    from carparam.laptime.envelope import _prune

    for i in range(4):
        f = tmp_path / f"e{i}.npz"
        f.write_bytes(b"x")
        os.utime(f, ns=(10**18 + i, 10**18 + i))
    _prune(tmp_path, keep=2)
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == ["e2.npz", "e3.npz"]


def test_a_racing_line_is_published_with_its_offsets(workbook):
    run = run_laptime(workbook, TRACK, LapOptions(**{**FAST.__dict__, "line": "min-curvature", "line_margin_m": 1.5}))
    folder = Path(run.paths["summary"]).parent
    doc = json.loads((folder / "summary.json").read_text())
    assert doc["line"] == "min-curvature" and doc["line_margin_m"] == 1.5
    rows = np.loadtxt(folder / "line.csv", delimiter=",", skiprows=2)
    offset = rows[:, 3]
    # the offsets stay inside the 6 m half widths less the margin, and the summary gives the largest
    assert np.all(np.abs(offset) <= 6.0 - 1.5 + 1e-4)
    assert doc["line_max_offset_m"] == pytest.approx(np.abs(offset).max(), abs=1e-4)
    assert (folder / "line_map.png").stat().st_size > 0
    centre = run_laptime(workbook, TRACK, FAST)
    assert run.lap.lap_time_s < centre.lap.lap_time_s
