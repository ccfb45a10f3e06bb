"""What a flow command shows on the terminal, and what it leaves behind when it dies.

* :func:`run_supervised`: the command runs in a child process watched by this one (which imports
  nothing heavy). However the child ends (an exception, an FMU calling ``abort()``, a segfault, a
  signal), the processes it started and left running (the temporary Prefect server, FMU worker
  processes) are stopped, and its temporary folder (extracted FMUs, worker scratch) is removed.
  Linux: orphaned descendants come back to the supervisor (``PR_SET_CHILD_SUBREAPER``), and the child
  dies with the supervisor (``PR_SET_PDEATHSIG``).
* :func:`setup_terminal_logging`: the terminal (stdout) gets the run's progress (Prefect's INFO and
  WARNING lines, no tracebacks); the full log, tracebacks included, goes to :func:`log_path`;
  ``--debug`` restores Prefect's own console output.
* :func:`report_error`: an error reaches the user as ONE ``carparam: error: ...`` line on stderr
  (the traceback in the log, and on screen with ``--debug``).

Nothing here imports Prefect.
"""

from __future__ import annotations

import logging
import logging.handlers
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["SUPERVISED_ENV", "log_path", "report_error", "run_supervised", "setup_terminal_logging"]

#: set in the supervised child's environment (the child then runs the command itself)
SUPERVISED_ENV = "CARPARAM_SUPERVISED"

#: settings (one place)
DEFAULTS: dict[str, Any] = {
    "log_name": "carparam.log",  # in $PREFECT_HOME/logs
    "log_max_bytes": 5_000_000,
    "log_backups": 3,
    "stop_grace_s": 5.0,  # SIGTERM, then SIGKILL after this long [s]
    "temp_prefix": "carparam-run-",
}

_PR_SET_PDEATHSIG = 1
_PR_SET_CHILD_SUBREAPER = 36
_REPO = Path(__file__).resolve().parents[1]


def log_path() -> Path:
    """The run log: ``$PREFECT_HOME/logs/carparam.log`` (``.prefect`` of the project by default)."""
    home = Path(os.environ.get("PREFECT_HOME") or _REPO / ".prefect")
    return home / "logs" / DEFAULTS["log_name"]


def _prctl(option: int, arg: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(option, arg, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _die_with_parent() -> None:  # preexec of the child: SIGKILL when the supervisor dies
    _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def _children() -> list[int]:
    """Processes whose parent is this one (orphans re-parented here included), from /proc."""
    me, out = os.getpid(), []
    for d in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (comm) "
        if int(fields[1]) == me and fields[0] != "Z":
            out.append(int(d))
        elif int(fields[1]) == me:  # a zombie: reap it
            try:
                os.waitpid(int(d), os.WNOHANG)
            except ChildProcessError:
                pass
    return out


def _stop_leftovers() -> int:
    """Stop every process left re-parented to this one (SIGTERM, then SIGKILL); how many there were."""
    stopped: set[int] = set()
    deadline = None
    while True:
        left = _children()
        if not left:
            return len(stopped)
        now = time.monotonic()
        if deadline is None:
            deadline = now + DEFAULTS["stop_grace_s"]
        sig = signal.SIGTERM if now < deadline else signal.SIGKILL
        for pid in left:
            if pid not in stopped or sig == signal.SIGKILL:
                try:
                    os.kill(pid, sig)
                except ProcessLookupError:
                    pass
            stopped.add(pid)
        for pid in left:
            try:
                os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                pass
        time.sleep(0.1)


def run_supervised(cmd: list[str], env: dict | None = None) -> int:
    """Run ``cmd`` (the command itself, with :data:`SUPERVISED_ENV` set) in a watched child process.

    Returns
    -------
    int
        The child's exit status; 1 when it died of a signal (then one ``carparam: error:`` line says so).
    """
    subreaper = _prctl(_PR_SET_CHILD_SUBREAPER, 1)
    tmp = tempfile.mkdtemp(prefix=DEFAULTS["temp_prefix"])
    child_env = dict(os.environ if env is None else env)
    child_env.update({SUPERVISED_ENV: "1", "TMPDIR": tmp, "TEMP": tmp, "TMP": tmp})
    try:
        proc = subprocess.Popen(cmd, env=child_env, preexec_fn=_die_with_parent if subreaper else None)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    # Ctrl-C reaches the child directly (same process group); SIGTERM is passed on
    previous_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
    previous_term = signal.signal(signal.SIGTERM, lambda s, f: proc.send_signal(signal.SIGTERM))
    try:
        rc = proc.wait()
    finally:
        signal.signal(signal.SIGINT, previous_int)
        signal.signal(signal.SIGTERM, previous_term)
        stopped = _stop_leftovers() if subreaper else 0
        shutil.rmtree(tmp, ignore_errors=True)
    if rc < 0:
        name = signal.Signals(-rc).name if -rc in signal.Signals._value2member_map_ else str(-rc)
        why = {
            "SIGABRT": " (abort() inside the process, e.g. by an FMU or a library)",
            "SIGSEGV": " (a crash inside the process, e.g. in an FMU's binary)",
        }.get(name, "")
        left = f"; stopped {stopped} process(es) it had started (Prefect server, workers)" if stopped else ""
        print(f"carparam: error: the run died with signal {name}{why}{left}; log: {log_path()}", file=sys.stderr)
        return 1
    return rc


def run_command_supervised(module: str, argv: list[str]) -> int:
    """``python -m <module> <argv>`` under :func:`run_supervised`, with this project on the path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(_REPO), env.get("PYTHONPATH", "")) if p)
    return run_supervised([sys.executable, "-m", module, *argv], env)


class _TerminalHandler(logging.StreamHandler):
    """Progress lines on stdout: below ERROR, without tracebacks (errors get the one final line)."""

    _NOISE = ("Finished in state Failed", "Finished in state Crashed", "Encountered exception")

    def __init__(self, formatter: logging.Formatter | None):
        super().__init__(sys.stdout)
        self.setFormatter(formatter or logging.Formatter("%(asctime)s | %(levelname)-7s | %(message)s", "%H:%M:%S"))

    @property
    def stream(self):
        """The process's stdout at the time of writing (a caller may replace it, e.g. pytest's capture)."""
        return sys.stdout

    @stream.setter
    def stream(self, value) -> None:  # StreamHandler.__init__ and setStream: stdout is always current
        pass

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno >= logging.ERROR or record.exc_info:
            return False
        return not str(record.msg).startswith(self._NOISE)


def setup_terminal_logging(debug: bool = False) -> Path | None:
    """Route the log: full log (tracebacks) to :func:`log_path`; the terminal per the module docstring.

    Call after Prefect is imported (its logging is set up then). Returns the log file (None when it
    cannot be written: the terminal lines stay).
    """
    root = logging.getLogger()
    path: Path | None = log_path()
    try:
        log = log_path()
        log.parent.mkdir(parents=True, exist_ok=True)
        fh = logging.handlers.RotatingFileHandler(
            log, maxBytes=DEFAULTS["log_max_bytes"], backupCount=DEFAULTS["log_backups"], encoding="utf-8"
        )
        fh.setLevel(logging.INFO)
        fh.setFormatter(logging.Formatter("%(asctime)s %(process)d %(levelname)-7s %(name)s - %(message)s"))
        root.addHandler(fh)
        for name in ("prefect._internal",):
            logging.getLogger(name).addHandler(fh)
    except OSError:
        path = None
    logging.captureWarnings(True)
    if debug:
        return path
    for name in ("", "uvicorn", "fastapi", "prefect._internal"):
        lg = logging.getLogger(name)
        for h in list(lg.handlers):
            if isinstance(h, logging.StreamHandler) and getattr(h, "stream", None) in (sys.stderr, sys.__stderr__):
                lg.removeHandler(h)
                if name == "":
                    lg.addHandler(_TerminalHandler(h.formatter))
            elif type(h).__name__ == "PrefectConsoleHandler":
                lg.removeHandler(h)
                if name == "":
                    lg.addHandler(_TerminalHandler(h.formatter))
    return path


def report_error(exc: BaseException, *, debug: bool = False, prog: str = "carparam") -> int:
    """Print ONE ``<prog>: error: ...`` line (the traceback to the log, on screen with ``debug``); exit status 1."""
    from carparam.errors import CarparamError

    logging.getLogger("carparam").error("run failed", exc_info=exc)
    if debug:
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
    text = str(exc) if isinstance(exc, CarparamError) else f"{type(exc).__name__}: {exc}"
    text = " ".join(text.split())  # one line, whatever the message holds
    hint = "" if debug or isinstance(exc, CarparamError) else f" (unexpected; traceback in {log_path()})"
    print(f"{prog}: error: {text}{hint}", file=sys.stderr)
    return 1
