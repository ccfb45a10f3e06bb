"""Issue 14 item 7 at command level: one ``carparam: error:`` line, no Prefect traceback on the terminal,
a read-only ``--out`` refused at once, and nothing left behind (temporary Prefect server, workers,
extracted FMUs) whether the run fails or its process dies of ``SIGABRT``.

Each case runs the real command as a subprocess with ``PREFECT_API_URL`` unset, so the command starts
(and must stop) its own temporary Prefect server; its private ``PREFECT_HOME`` and ``TMPDIR`` tell
which processes and temp folders are its own.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def plain_home(tmp_path_factory) -> Path:
    """A PREFECT_HOME for the plain command (its temporary servers' database is created once)."""
    return tmp_path_factory.mktemp("plain-prefect-home")


@pytest.fixture
def tmp(tmp_path) -> Iterator[Path]:
    """The command's TMPDIR: short (worker processes put AF_UNIX sockets there, 107 bytes at most), own."""
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="cpt-"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


def _env(home: Path, tmp: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=f"{REPO / 'src'}{os.pathsep}{REPO}", PREFECT_HOME=str(home), TMPDIR=str(tmp))
    env.pop("PREFECT_API_URL", None)  # no server given: the command starts a temporary one
    env.pop("CARPARAM_SUPERVISED", None)
    return env


def _no_core():  # SIGABRT must not leave a core file
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _own_processes(home: Path) -> list[str]:
    """Live processes started for this PREFECT_HOME (the temporary server, workers): their command lines."""
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            environ = Path(f"/proc/{d}/environ").read_bytes()
            stat = Path(f"/proc/{d}/stat").read_text()
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if stat[stat.rindex(")") + 2] == "Z":
            continue
        if f"PREFECT_HOME={home}\0".encode() in environ:
            found.append(f"{d}: {cmd}")
    return found


def _leftovers(tmp: Path) -> list[str]:
    return sorted(p.name for p in tmp.iterdir())


def _run(cmd: list[str], home: Path, tmp: Path, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run(
        cmd, cwd=REPO, env=_env(home, tmp), capture_output=True, text=True, timeout=timeout, preexec_fn=_no_core
    )


def _assert_one_error_line(res: subprocess.CompletedProcess, *needles: str) -> str:
    assert res.returncode == 1, (res.returncode, res.stderr[-3000:])
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr[-3000:]  # one line, no traceback, no Prefect log noise
    line = lines[0]
    assert line.startswith("carparam: error: "), line
    for n in needles:
        assert n in line, (n, line)
    assert "Traceback" not in res.stdout, res.stdout[-3000:]
    return line


def _bad_number(car: Path) -> None:
    toml = car / "car.toml"
    text = toml.read_text()
    assert "brake_bias_front = 0.60" in text
    toml.write_text(text.replace("brake_bias_front = 0.60", 'brake_bias_front = "sixty"'))


FLOW = [sys.executable, "-m", "flows.full_car"]
COMMAND = [sys.executable, "-c", "import sys; from carparam.command import main; sys.exit(main())", "run"]


@pytest.mark.parametrize("cmd", [FLOW, COMMAND], ids=["flows.full_car", "carparam run"])
def test_bad_value_is_one_line_and_the_temporary_server_stops(car_copy, tmp_path, tmp, plain_home, cmd):
    _bad_number(car_copy)
    res = _run([*cmd, "--car", str(car_copy), "--out", str(tmp_path / "out")], plain_home, tmp)
    _assert_one_error_line(res, "car.toml", "[options.braking] brake_bias_front = 'sixty'", "valid number")
    assert "starting the temporary Prefect server on 127.0.0.1:" in res.stdout  # the flow did start (and its server)
    assert _own_processes(plain_home) == []
    assert _leftovers(tmp) == []
    # --debug: the traceback on the terminal too
    res = _run([*cmd, "--car", str(car_copy), "--out", str(tmp_path / "out"), "--debug"], plain_home, tmp)
    assert res.returncode == 1 and "Traceback (most recent call last)" in res.stderr
    assert sum(ln.startswith("carparam: error: ") for ln in res.stderr.splitlines()) == 1
    log = plain_home / "logs" / "carparam.log"
    assert "brake_bias_front = 'sixty'" in log.read_text() and "Traceback" in log.read_text()


def test_missing_fmu_is_one_line(car_copy, tmp_path, tmp, plain_home):
    (car_copy / "fmus" / "static.fmu").unlink()
    res = _run([*FLOW, "--car", str(car_copy), "--out", str(tmp_path / "out")], plain_home, tmp)
    _assert_one_error_line(res, "static.fmu")
    assert _own_processes(plain_home) == [] and _leftovers(tmp) == []


def test_read_only_out_is_refused_before_anything_runs(car_copy, tmp_path, tmp, plain_home):
    out = tmp_path / "ro-out"
    out.mkdir()
    args = [*FLOW, "--car", str(car_copy), "--out", str(out)]
    if os.geteuid() == 0:  # root writes through permission bits: a read-only bind mount in a namespace
        if shutil.which("unshare") is None:
            pytest.skip("running as root without unshare: no way to make a read-only folder")
        script = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" && exec "$@"'
        args = ["unshare", "-rm", "sh", "-c", script, str(out), *args]
    else:
        out.chmod(0o555)
    t0 = time.monotonic()
    res = _run(args, plain_home, tmp)
    elapsed = time.monotonic() - t0
    out.chmod(0o755)
    _assert_one_error_line(
        res, str(out), "output folder not writable", "Read-only file system" if os.geteuid() == 0 else ""
    )
    assert "Starting temporary server" not in res.stdout  # refused before the flow (and its server) started
    assert elapsed < 60, elapsed  # measured ~5 s (imports) on the loaded 2-core machine; the run takes minutes
    assert list(out.iterdir()) == []


def _children(pid: int) -> list[int]:
    kids = []
    for d in os.listdir("/proc"):
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except (OSError, ValueError):
            continue
        if d.isdigit() and int(stat[stat.rindex(")") + 2 :].split()[1]) == pid:
            kids.append(int(d))
    return kids


def test_a_run_dying_of_sigabrt_leaves_no_server_workers_or_temp_folders(car_copy, tmp_path, tmp, plain_home):
    """The flow process dies as an FMU calling abort() kills it (SIGABRT, no Python cleanup): one line,
    and its temporary server, FMU workers and extracted FMUs are gone."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*FLOW, "--car", str(car_copy), "--out", str(out), "--jobs", "2"],
        cwd=REPO,
        env=_env(plain_home, tmp),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_no_core,
    )
    try:
        deadline = time.monotonic() + 240
        # stages are running once the lock exists and FMUs are extracted into the run's temp folder
        while not ((out / "f3-ref" / ".run.lock").exists() and list(tmp.glob("carparam-run-*/carparam-fmu-*"))):
            assert proc.poll() is None, proc.communicate()[1][-3000:]
            assert time.monotonic() < deadline, "no stage started in 240 s"
            time.sleep(0.2)
        time.sleep(1.0)
        assert len(_own_processes(plain_home)) >= 3  # the run, its temporary server, FMU workers
        (flow_pid,) = _children(proc.pid)
        os.kill(flow_pid, signal.SIGABRT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    res = subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
    line = _assert_one_error_line(res, "the run died with signal SIGABRT", "abort()")
    assert "stopped" in line  # the server and the workers were left by the dead process, and stopped
    assert _own_processes(plain_home) == []
    assert _leftovers(tmp) == []
    assert not (out / "f3-ref" / "parameters.json").exists()
