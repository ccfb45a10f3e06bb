"""What the wheel installs: the library, not the orchestration folders (their names are generic)."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest


@pytest.mark.slow
def test_wheel_holds_the_library_and_no_generic_top_level_packages(repo_root, tmp_path):
    out = tmp_path / "wheel"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(out),
            str(repo_root),
        ],
        check=True,
        capture_output=True,
        timeout=600,
    )
    (wheel,) = out.glob("carparam-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert tops == {"carparam", "refcar"}
    assert "carparam/command.py" in names and "refcar/fmi2/fmi2_cs.c" in names
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "carparam = carparam.command:main" in zipfile.ZipFile(wheel).read(entry).decode()


def test_the_command_finds_the_checkout_and_runs_its_front_end(repo_root, tmp_path):
    from carparam.command import main, project_root

    assert project_root() == repo_root
    res = subprocess.run(
        [sys.executable, "-c", "import sys; from carparam.command import main; sys.exit(main(['--help']))"],
        capture_output=True,
        text=True,
        cwd="/",
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert "carparam new-car" in res.stdout + res.stderr and "carparam check" in res.stdout + res.stderr
    assert callable(main)
