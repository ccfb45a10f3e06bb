"""SIGKILL in the middle of a sweep, then rerun: finished stages and sweep chunks are reused, the
workbook equals an uninterrupted run's, and nothing half-written is left."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


#: left out of the test car: the aero and full-vehicle stages do not wait for the sweep and would only
#: lengthen each of the three runs
DROPPED = ("experiments.aero_map", "options.aero_", "experiments.vehicle_dynamics", "options.reference_")
#: the stages the test car runs
RUN = ("static", "braking", "tyre", "engine", "acceleration", "traction", "suspension")


def _heavy_suspension_sweep(car: Path) -> None:
    """41 steer x 41 opposite-wheel positions at the front (3,403 runs, ~8 s): room to kill mid-sweep."""
    toml = car / "car.toml"
    text = toml.read_text()
    front = [line for line in text.splitlines() if line.startswith("front = { wheel_travel_min_mm")]
    assert len(front) == 1 and "steer_steps = 5, opposite_steps = 5" in front[0]
    toml.write_text(
        text.replace(
            front[0], front[0].replace("steer_steps = 5, opposite_steps = 5", "steer_steps = 41, opposite_steps = 41")
        )
    )


def _artefacts_intact(out: Path) -> None:
    """Every artefact's content matches the hash in its name (nothing half-written)."""
    files = [
        p
        for p in (out / "artefacts").rglob("*")
        if p.is_file() and not p.name.endswith(".json.json") and "__" in p.name and not p.name.startswith(".")
    ]
    for p in files:
        if p.suffix == ".json" and p.name.count(".json") == 1 and p.with_suffix("").suffix:
            continue  # a sidecar (<name>.<ext>.json)
        stem = p.name.split("__", 1)[1].split(".", 1)[0]
        assert hashlib.sha256(p.read_bytes()).hexdigest().startswith(stem), p


def test_sigkill_mid_sweep_then_rerun_resumes(prefect_server, reference_car_built, tmp_path):
    from tests.flows.test_workpool import _reduced_car

    car_copy = _reduced_car(reference_car_built, tmp_path / "f3-ref", dropped=DROPPED)
    _heavy_suspension_sweep(car_copy)
    out = tmp_path / "out"
    chunks = out / "f3-ref" / ".chunks"
    cmd = [sys.executable, "-m", "flows.full_car", "--car", str(car_copy), "--out", str(out), "--jobs", "1"]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=dict(os.environ)
    )
    try:
        deadline = time.monotonic() + 240
        # independent stages run concurrently: kill once a sweep chunk is done AND the stages that do
        # not wait for the sweep have stored their results (their result artefact is the last write)
        finished = ("static", "braking", "tyre", "engine", "acceleration")

        def stages_done():
            art = out / "f3-ref" / "artefacts"
            done = [d for d in art.iterdir() if any(d.glob("parameters__*.json"))] if art.is_dir() else []
            cached = list((out / "f3-ref" / ".cache").glob("*")) if (out / "f3-ref" / ".cache").is_dir() else []
            # every stage with a result artefact also has its cached result persisted
            return all((art / s).is_dir() and any((art / s).glob("parameters__*.json")) for s in finished) and len(
                cached
            ) >= len(done)

        while not (chunks.is_dir() and any(chunks.glob("*.npz")) and stages_done()):
            assert proc.poll() is None, "the run ended before its sweep could be interrupted"
            assert time.monotonic() < deadline, "no sweep chunk appeared in 240 s"
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    done_before = {p.name: p.stat().st_mtime_ns for p in chunks.glob("*.npz")}
    assert done_before, "killed before any chunk finished"
    assert not (out / "f3-ref" / "parameters.xlsx").exists()  # the killed run never wrote a workbook
    _artefacts_intact(out / "f3-ref")

    from flows.full_car import full_car

    state = full_car(car=str(car_copy), out=str(out), n_jobs=1, return_state=True)
    assert state.is_completed()
    from tests.flows.test_full_car import _task_states

    states = _task_states(state, expected=RUN + ("write-outputs",))
    # the stages that had finished before the kill come from the cache
    for stage in ("static", "braking", "tyre", "engine", "acceleration"):
        assert states[stage] == "Cached", (stage, states)
    assert states["suspension"] == "Completed"
    # the chunks finished before the kill were reused, not recomputed (same files, untouched)
    after = {p.name: p.stat().st_mtime_ns for p in chunks.glob("*.npz")}
    assert all(after[name] == mtime for name, mtime in done_before.items())
    assert len(after) > len(done_before)
    _artefacts_intact(out / "f3-ref")

    # the same workbook as an uninterrupted run
    clean = full_car(car=str(car_copy), out=str(tmp_path / "clean"), n_jobs=1)
    resumed_doc = json.loads((out / "f3-ref" / "parameters.json").read_text())
    clean_doc = json.loads(Path(clean["json"]).read_text())
    assert resumed_doc["stages"] == clean_doc["stages"]
    from carparam.io.workbook import read_workbook

    assert read_workbook(out / "f3-ref" / "parameters.xlsx") == read_workbook(clean["xlsx"])
