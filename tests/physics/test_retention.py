"""Retention (carparam.runs.retention, ``carparam gc``): what is pruned is exactly what nothing kept references,
and a run in progress (a real other process holding the lock) makes the collector refuse or wait."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time

import pytest

from carparam.runs.artefacts import ArtefactStore
from carparam.runs.retention import RunInProgress, collect_garbage, plan_gc


def _folder(tmp_path):
    """out/<car> with 3 archived runs (old1, old2, latest), each referencing its own table version."""
    out = tmp_path / "out" / "c"
    store = ArtefactStore(out)
    recs = {
        n: store.write_json("static", "parameters", {"version": n}, inputs={"x": n}, code="c")
        for n in ("old1", "old2", "new")
    }
    stray = store.write_json("static", "table", {"unused": True}, inputs={}, code="c")
    (out / "history").mkdir()
    for i, n in enumerate(("old1", "old2", "new")):
        f = out / "history" / f"run-{n}.json"
        f.write_text(json.dumps({"stages": {}, "artefacts": {"static": {"parameters": recs[n]}}}))
        os.utime(f, (1_000_000 + i, 1_000_000 + i))
    (out / "parameters.json").write_text(
        json.dumps({"stages": {}, "artefacts": {"static": {"parameters": recs["new"]}}})
    )
    cache = out / ".cache"
    cache.mkdir()
    for n in ("old1", "new"):  # Prefect's result records: the result is a JSON string inside JSON
        (cache / f"key-{n}").write_text(
            json.dumps(
                {"metadata": {}, "result": json.dumps({"stage": "static", "artefacts": {"parameters": recs[n]}})}
            )
        )
    (cache / "key-plain").write_text(json.dumps({"metadata": {}, "result": "42"}))
    return out, recs, stray


def test_keep_one_prunes_exactly_what_nothing_kept_references(tmp_path):
    out, recs, stray = _folder(tmp_path)
    plan = collect_garbage(out, keep=1)
    assert [p.name for p in plan.kept_runs] == ["run-new.json"]
    assert sorted(p.name for p in plan.history) == ["run-old1.json", "run-old2.json"]
    assert sorted((out / "history").iterdir()) == [out / "history" / "run-new.json"]
    left = sorted(p.relative_to(out).as_posix() for p in (out / "artefacts").rglob("*") if p.is_file())
    assert left == sorted([recs["new"]["path"], recs["new"]["path"] + ".json"])  # the file and its sidecar
    assert not (out / stray["path"]).exists()
    assert sorted(p.name for p in (out / ".cache").iterdir()) == ["key-new", "key-plain"]
    # idempotent; keep=0 still never touches what parameters.json references
    assert collect_garbage(out, keep=1).files == []
    collect_garbage(out, keep=0)
    assert (out / recs["new"]["path"]).is_file() and not (out / "history" / "run-new.json").exists()


def test_keeping_more_runs_keeps_their_artefacts_and_dry_run_removes_nothing(tmp_path):
    out, recs, stray = _folder(tmp_path)
    plan = collect_garbage(out, keep=2, dry_run=True)
    assert sorted(p.name for p in plan.history) == ["run-old1.json"]
    assert {p.relative_to(out).as_posix() for p in plan.artefacts} == {
        recs["old1"]["path"],
        recs["old1"]["path"] + ".json",
        stray["path"],
        stray["path"] + ".json",
    }
    assert [p.name for p in plan.cache] == ["key-old1"]
    assert all(p.exists() for p in plan.files)
    with pytest.raises(ValueError, match="keep = -1; expected an integer >= 0"):
        plan_gc(out, keep=-1)


def test_no_parameters_json_is_refused(tmp_path):
    from carparam.errors import InputFileError

    with pytest.raises(InputFileError, match="no readable parameters.json"):
        plan_gc(tmp_path)


_HOLDER = """
import sys, time
from carparam.runs.retention import run_lock
with run_lock(sys.argv[1], what="run of c"):
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _hold(out, seconds):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out), str(seconds)], stdout=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    return proc


def test_a_run_in_progress_makes_gc_refuse_or_wait(tmp_path):
    out, recs, _ = _folder(tmp_path)
    proc = _hold(out, 30)
    try:
        t0 = time.monotonic()
        with pytest.raises(RunInProgress, match=r"a run of c \(pid \d+, since .*\) holds this output folder"):
            collect_garbage(out, keep=1)
        assert time.monotonic() - t0 < 2
        assert (out / "history" / "run-old1.json").exists()  # nothing removed
        from flows.cli import main

        assert main(["gc", str(out), "--keep", "1"]) == 3
    finally:
        proc.kill()
        proc.wait(10)
    proc = _hold(out, 1.0)  # released after 1 s: a waiting collector goes ahead
    try:
        plan = collect_garbage(out, keep=1, wait_s=20)
        assert len(plan.history) == 2
    finally:
        proc.wait(20)


def test_gc_command_with_car_toml_retention(tmp_path, capsys):
    from flows.cli import main

    out, _, _ = _folder(tmp_path)
    car = tmp_path / "car"
    car.mkdir()
    (car / "car.toml").write_text(
        '[car]\nid = "c"\nvehicle_xml = "v.xml"\nvehicle_mapping = "m.toml"\n[retention]\nkeep_runs = 2\n'
    )
    assert main(["gc", "--car", str(car), "--out", str(tmp_path / "out")]) == 0
    assert "removed 1 archived run(s)" in capsys.readouterr().out
    (car / "car.toml").write_text(
        '[car]\nid = "c"\nvehicle_xml = "v.xml"\nvehicle_mapping = "m.toml"\n[retention]\nkeep_runs = "all"\n'
    )
    assert main(["gc", "--car", str(car), "--out", str(tmp_path / "out")]) == 2
    assert "[retention] keep_runs = 'all'; expected an integer >= 0" in capsys.readouterr().err


def test_gc_prunes_committed_run_folders_too(tmp_path):
    """``runs/<id>/`` beyond the newest ``keep`` go (never the current one), and so do the artefacts
    only those folders referenced."""
    from carparam.runs.commit import commit_outputs, current_run

    out = tmp_path / "out" / "c"
    store = ArtefactStore(out)
    recs = [store.write_json("static", "parameters", {"v": i}, inputs={"x": i}, code="c") for i in range(3)]
    for rec in recs:
        doc = json.dumps({"stages": {}, "artefacts": {"static": {"parameters": rec}}})
        commit_outputs(out, {"parameters.json": doc}, names=("parameters.json",), keep=3)
        time.sleep(0.01)
    folders = sorted(p for p in (out / "runs").iterdir() if p.is_dir())
    assert len(folders) == 3
    plan = collect_garbage(out, keep=1)
    assert sorted(plan.run_folders) == folders[:2]
    assert sorted(p for p in (out / "runs").iterdir() if p.is_dir()) == [current_run(out)]
    assert current_run(out) == folders[2].resolve()
    assert not (out / recs[0]["path"]).exists() and not (out / recs[1]["path"]).exists()
    assert (out / recs[2]["path"]).is_file()
    assert json.loads((out / "parameters.json").read_text())["artefacts"]["static"]["parameters"] == recs[2]


def test_a_run_waiting_for_the_lock_says_so_and_for_whom(tmp_path):
    from carparam.runs.retention import run_lock

    out, _, _ = _folder(tmp_path)
    proc = _hold(out, 1.0)  # another process: "run of c" holds the folder for 1 s
    said: list[str] = []
    try:
        t0 = time.monotonic()
        with run_lock(out, what="run of c (flow run f3-ref 2026-12-23 22:15)", on_wait=said.append):
            waited = time.monotonic() - t0
    finally:
        proc.wait(20)
    assert waited > 0.3  # it did wait for the holder
    assert len(said) == 1
    assert re.fullmatch(
        rf"waiting for {re.escape(str(out))}: a run of c \(pid {proc.pid}, since .*\) holds it; this run starts "
        "when it has finished",
        said[0],
    )
    with run_lock(out, on_wait=said.append):  # free: nothing said
        pass
    assert len(said) == 1
