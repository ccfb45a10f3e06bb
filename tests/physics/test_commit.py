"""carparam.runs.commit: a run's outputs visible together or not at all, even when the writer is SIGKILLed."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from carparam.runs.commit import OUTPUT_NAMES, OutputCommit, clean_stale, commit_outputs, current_run, read_output_set

REPO = Path(__file__).resolve().parents[2]

_WRITER = textwrap.dedent("""
    import os, signal, sys
    import carparam.runs.commit as c

    out, tag, kill_at = sys.argv[1], sys.argv[2], sys.argv[3]
    seen = []

    def checkpoint(step):
        seen.append(step)
        if step == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

    c._checkpoint = checkpoint
    c.commit_outputs(out, {name: f"{tag} {name}\\n" * 1000 for name in c.OUTPUT_NAMES})
    print(" ".join(seen))
""")


def _write(out: Path, tag: str, kill_at: str = "") -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    return subprocess.run(
        [sys.executable, "-c", _WRITER, str(out), tag, kill_at], capture_output=True, text=True, env=env, timeout=60
    )


def _visible(out: Path) -> dict[str, str]:
    """What a reader sees under the stable names, file by file (as a user opens them)."""
    return {name: (out / name).read_text() for name in OUTPUT_NAMES if (out / name).is_file()}


def _tags(out: Path) -> set[str]:
    seen = _visible(out)
    assert set(seen) == set(OUTPUT_NAMES), f"incomplete set: {sorted(seen)}"
    for name, text in seen.items():
        assert text == f"{text.split()[0]} {name}\n" * 1000, f"{name} is not a complete file"
    return {text.split()[0] for text in seen.values()}


def _legacy(out: Path, tag: str) -> None:
    """The older layout: regular files written one by one."""
    out.mkdir(parents=True, exist_ok=True)
    for name in OUTPUT_NAMES:
        (out / name).write_text(f"{tag} {name}\n" * 1000)


def _steps(out: Path, tag: str) -> list[str]:
    probe = out.parent / f"probe-{tag}"
    if out.exists():
        shutil.copytree(out, probe, symlinks=True)
    res = _write(probe, tag)
    assert res.returncode == 0, res.stderr
    return res.stdout.split()


@pytest.mark.parametrize("layout", ["legacy", "committed"])
def test_sigkill_at_every_step_leaves_the_old_or_the_new_set(tmp_path, layout):
    out = tmp_path / "out" / "car"
    if layout == "legacy":
        _legacy(out, "old")
    else:
        assert _write(out, "old").returncode == 0
    steps = _steps(out, "probe")
    expected = {f"wrote:{n}" for n in OUTPUT_NAMES} | {"staged", "renamed", "linked", "swapped", "pruned"}
    if layout == "legacy":
        expected |= {"legacy-staged", "legacy-current"} | {f"link:{n}" for n in OUTPUT_NAMES}
    assert expected <= set(steps), steps
    prev = "old"
    for k, step in enumerate(steps):
        tag = f"new{k}"
        res = _write(out, tag, kill_at=step)
        assert res.returncode == -signal.SIGKILL, (step, res.returncode, res.stderr)
        tags = _tags(out)
        assert len(tags) == 1, (step, tags)  # never a mix of two runs
        now = tags.pop()
        assert now in (prev, tag), (step, now)
        # visible only once `current` was swapped
        assert (now == tag) == (steps.index(step) >= steps.index("swapped")), (step, now)
        prev = now
    # the next run cleans the .partial leftovers and commits normally
    assert _write(out, "final").returncode == 0
    assert _tags(out) == {"final"}
    leftovers = [p for p in out.rglob("*") if p.name.endswith(".partial") or p.name.endswith(".link-tmp")]
    assert leftovers == []
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == 3  # keep = 3
    current = current_run(out)
    assert current is not None and current.name in runs


def test_random_time_kills_never_show_a_mix(tmp_path):
    """Kill the writer at arbitrary instants (not only at the checkpoints)."""
    import time

    out = tmp_path / "car"
    assert _write(out, "r0").returncode == 0
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    for k, delay in enumerate([0.02, 0.05, 0.08, 0.11, 0.14, 0.2]):
        proc = subprocess.Popen(
            [sys.executable, "-c", _WRITER, str(out), f"r{k + 1}", ""],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        assert len(_tags(out)) == 1


def test_failed_run_leaves_previous_set_and_no_staging(tmp_path):
    out = tmp_path / "car"
    commit_outputs(out, {n: f"A {n}" for n in OUTPUT_NAMES})
    with pytest.raises(RuntimeError, match="stage failed"):
        with OutputCommit(out) as staged:
            (staged.folder / "parameters.json").write_text("B")
            raise RuntimeError("stage failed")
    assert read_output_set(out) == {n: f"A {n}".encode() for n in OUTPUT_NAMES}
    assert not any(p.name.endswith(".partial") for p in (out / "runs").iterdir())


def test_a_name_the_new_set_lacks_is_not_visible(tmp_path):
    out = tmp_path / "car"
    commit_outputs(out, {n: f"A {n}" for n in OUTPUT_NAMES})
    commit_outputs(out, {"parameters.json": "B json", "parameters.xlsx": "B xlsx", "report.html": "B html"})
    assert (out / "parameters.json").read_text() == "B json"
    assert not (out / "aero_nn.json").exists()  # the old network is not shown beside the new set


def test_unknown_names_and_stale_partials(tmp_path):
    out = tmp_path / "car"
    with pytest.raises(ValueError, match=r"staged files \['notes.txt'\] are not output names"):
        commit_outputs(out, {"notes.txt": "x"})
    (out / ".parameters.json.abc.partial").write_text("half")
    (out / "runs" / "20260101T000000.000000000-deadbeef.partial").mkdir(parents=True)
    removed = clean_stale(out)
    assert sorted(p.name for p in removed) == [
        ".parameters.json.abc.partial",
        "20260101T000000.000000000-deadbeef.partial",
    ]
    assert not any(p.name.endswith(".partial") for p in out.rglob("*"))


# -- the flow's publisher (carparam.runs.commit.publish_run): real workbook, JSON, network and report --

_PUBLISHER = textwrap.dedent("""
    import os, shutil, signal, sys
    from pathlib import Path
    import carparam.runs.commit as c
    from tests.physics.synthetic_car import synthetic_doc, synthetic_network

    out, tag, kill_at, expected = Path(sys.argv[1]), sys.argv[2], sys.argv[3], Path(sys.argv[4])
    seen = []

    def checkpoint(step):
        seen.append(step)
        if step == "staged":  # the complete new set, as written, before anything of it is visible
            staged = next(p for p in (out / "runs").iterdir() if p.name.endswith(".partial"))
            shutil.copytree(staged, expected)
        if step == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

    c._checkpoint = checkpoint
    doc = synthetic_doc(mu=1.0 + int(tag) / 100)  # each run its own numbers
    out.parent.mkdir(parents=True, exist_ok=True)
    net = out.parent / f"net-{tag}.json"
    synthetic_network(cx=1.0 + int(tag) / 100).save(net)
    c.publish_run(
        out, car="synth", inputs={"vehicle_xml": tag * 64}, code_version="c0de", stages=doc["stages"],
        network=net, previous=None, run_name=f"run-{tag}",
    )
    print(" ".join(seen))
""")


def _publish(out: Path, tag: int, kill_at: str, expected: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=f"{REPO / 'src'}{os.pathsep}{REPO}")
    return subprocess.run(
        [sys.executable, "-c", _PUBLISHER, str(out), str(tag), kill_at, str(expected)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def _visible_bytes(out: Path) -> dict[str, bytes]:
    return {name: (out / name).read_bytes() for name in OUTPUT_NAMES if (out / name).is_file()}


@pytest.mark.slow  # one killed publisher process per step (15-30 s)
@pytest.mark.parametrize("layout", ["legacy", "committed"])
def test_publisher_killed_at_each_step_shows_the_complete_old_or_new_set(tmp_path, layout):
    """SIGKILL of the real publisher at every step: the stable names show the previous set or the new
    one, each complete and byte-identical to what its writer produced; the next run removes the
    ``.partial`` leftovers."""
    from carparam.io.workbook import write_outputs
    from carparam.runs.report import write_report
    from tests.physics.synthetic_car import synthetic_doc, synthetic_network

    out = tmp_path / "out" / "synth"
    if layout == "legacy":  # what the publisher before carparam.runs.commit left: regular files, one by one
        doc = synthetic_doc()
        write_outputs(out, car="synth", inputs={}, code_version="old", stages=doc["stages"])
        synthetic_network().save(out / "aero_nn.json")
        write_report(out, doc)
        (out / ".parameters.json.x1y2.partial").write_text("half of a killed atomic write")
        old = _visible_bytes(out)
    else:
        res = _publish(out, 1, "", tmp_path / "exp-1")
        assert res.returncode == 0, res.stderr
        old = {n: (tmp_path / "exp-1" / n).read_bytes() for n in OUTPUT_NAMES}
    assert set(old) == set(OUTPUT_NAMES)
    probe_out = tmp_path / "probe" / "synth"
    shutil.copytree(out, probe_out, symlinks=True)
    probe = _publish(probe_out, 2, "", tmp_path / "exp-probe")
    assert probe.returncode == 0, probe.stderr
    steps = probe.stdout.split()
    for s in ("wrote:parameters", "wrote:aero_nn.json", "wrote:report.html", "staged", "renamed", "swapped"):
        assert s in steps, (s, steps)
    if layout == "legacy":
        assert {"legacy-staged", "legacy-current", *(f"link:{n}" for n in OUTPUT_NAMES)} <= set(steps)
    prev = old
    for k, step in enumerate(steps):
        tag = 10 + k
        expected = tmp_path / f"exp-{tag}"
        res = _publish(out, tag, step, expected)
        assert res.returncode == -signal.SIGKILL, (step, res.returncode, res.stderr)
        seen = _visible_bytes(out)
        new = {n: (expected / n).read_bytes() for n in OUTPUT_NAMES} if expected.is_dir() else None
        assert seen == prev or seen == new, f"killed at {step}: neither the complete previous nor the new set"
        assert (seen == new) == (steps.index(step) >= steps.index("swapped")), step
        prev = seen
    res = _publish(out, 98, "wrote:report.html", tmp_path / "exp-98")  # leaves a staged run folder
    assert res.returncode == -signal.SIGKILL and _visible_bytes(out) == prev
    assert [p.name[-8:] for p in (out / "runs").iterdir() if p.name.endswith(".partial")] == [".partial"]
    res = _publish(out, 99, "", tmp_path / "exp-99")
    assert res.returncode == 0, res.stderr
    assert _visible_bytes(out) == {n: (tmp_path / "exp-99" / n).read_bytes() for n in OUTPUT_NAMES}
    assert [p for p in out.rglob("*") if p.name.endswith((".partial", ".link-tmp"))] == []
    assert all((out / n).is_symlink() for n in OUTPUT_NAMES)
    # readers of the stable names: carparam diff, the model loader (laptime flow), gc
    from carparam.model.parameters import read_model_parameters
    from carparam.runs.diff import load_run
    from carparam.runs.retention import plan_gc

    assert load_run(out)["inputs"] == {"vehicle_xml": "99" * 64}
    assert read_model_parameters(out).mass_kg == pytest.approx(600.0)
    assert plan_gc(out).out_dir == out.resolve()  # reads the latest parameters.json through its link


def test_carparam_report_rewrites_through_the_link(tmp_path):
    """``carparam report`` on the committed layout rewrites the current run's report; the link stays."""
    from carparam.runs.report import write_report
    from tests.physics.synthetic_car import synthetic_doc

    out = tmp_path / "synth"
    assert _publish(out, 1, "", tmp_path / "exp-1").returncode == 0
    before = (out / "report.html").read_bytes()
    doc = synthetic_doc(mu=1.7)
    path = write_report(out, doc, run_info={"rewritten": "by carparam report"})
    assert path == out / "report.html" and path.is_symlink()
    current = current_run(out)
    assert current is not None and (current / "report.html").read_bytes() == path.read_bytes() != before
    assert b"by carparam report" in path.read_bytes()
