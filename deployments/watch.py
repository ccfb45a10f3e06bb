"""Watch car folders; emit a Prefect event when the CONTENT of one of a car's files changes.

    python -m deployments.watch [DIR...] [--state FILE] [--poll SECONDS] [--once] [--run [--out out]]
    carparam watch DIR...

DIR is a car folder (with ``car.toml``) or a folder of car folders (e.g. ``data/cars``); without DIR the
cars of the serve configuration (``deployments/serve.toml``, default: every car under ``data/cars/``).
Watched are the files a car's run hashes, wherever they live (:func:`carparam.inputs.car_input_files`:
``car.toml``, the XML and its mapping, the ``.tir`` files the XML names, every experiment's FMU, mapping,
CSV and logged lap, also outside the car folder, e.g. the hybrid car's ``../f3-ref/vehicle.xml``), plus
``*.xml``, ``*.tir``, ``*.fmu``, ``*.toml``, ``*.csv`` under the car folder (hidden files and ``*.partial``
temporaries of atomic writes ignored). A path outside the car folder is named relative to it
(``../f3-ref/vehicle.xml``). The sha256 of each is kept in a state file; an event

    carparam.car.changed   resource {"prefect.resource.id": "carparam.car.<id>", "carparam.car-dir": ...,
                                     "carparam.car-id": <id>}
                           payload  {"changed": [{"path", "old_sha256", "new_sha256"}, ...]}

is emitted only when a sha256 changes (touching a file, or saving it unchanged, emits nothing). The
``on-change`` deployment (``python -m deployments.serve``) has a trigger on this event that starts a
``full-car`` run with the changed car as parameter. At start the state file is compared with the
folders: changes made while the watcher was down are emitted; a car seen for the first time only
records its baseline.

``--run`` is the warm path of one person's edit loop: instead of an event, the watcher runs the
``full-car`` flow itself, in its own process where the flow and carparam are already imported (no
event, automation, worker poll or new interpreter on the way; the run is a flow run in the UI
like any other, named by car). A car's new sha256s are recorded only after its run has ended, so
a watcher killed during a run reruns it when it starts again. Use it instead of the ``on-change``
deployment, not beside it (each edit would run twice).

Stop it with SIGINT (Ctrl-C) or SIGTERM: it finishes the check in progress, flushes the events and exits 0.
A missing folder, or one without any car, is an error (exit status 2) before anything is watched.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from carparam.errors import CarparamError, InputFileError
from carparam.inputs import car_input_files
from carparam.io.atomic import atomic_write_text
from carparam.io.car import sha256_file as _sha256

REPO = Path(__file__).resolve().parents[1]

__all__ = ["DEFAULTS", "EVENT", "CarChange", "find_cars", "car_id", "scan_car", "CarWatcher", "prefect_emitter", "main"]

EVENT = "carparam.car.changed"

#: watcher settings (one place)
DEFAULTS: dict[str, Any] = {
    "suffixes": (".xml", ".tir", ".fmu", ".toml", ".csv"),
    "debounce_ms": 400,  # watchfiles: group the events of one save
    "rust_timeout_ms": 500,  # watchfiles: how often the stop flag is checked
    "poll_s": 1.0,  # polling interval with --poll
    "state_name": "carparam-watch.json",
}


@dataclass(frozen=True)
class CarChange:
    """The files of one car whose sha256 changed in one check."""

    car_id: str
    car_dir: Path
    changed: tuple  # of {"path": relative to the car folder, "old_sha256", "new_sha256"} (None = absent)

    def resource(self) -> dict:
        return {
            "prefect.resource.id": f"carparam.car.{self.car_id}",
            "prefect.resource.name": self.car_id,
            "carparam.car-dir": str(self.car_dir),
            "carparam.car-id": self.car_id,
        }

    def payload(self) -> dict:
        return {"changed": [dict(c) for c in self.changed]}


def find_cars(dirs: list[str | os.PathLike]) -> list[Path]:
    """Car folders (with ``car.toml``) named by ``dirs``: each a car folder or a folder of car folders.

    Raises
    ------
    InputFileError
        A folder does not exist, or holds no car.
    """
    cars = []
    for d in dirs:
        p = Path(d).resolve()
        if not p.is_dir():
            raise InputFileError(
                "folder to watch does not exist; expected a car folder (with car.toml) or a folder of car folders", p
            )
        found = [p] if (p / "car.toml").is_file() else sorted(c.parent for c in p.glob("*/car.toml"))
        if not found:
            raise InputFileError(
                "no car.toml in this folder nor in its subfolders; expected a car folder or a folder of car folders", p
            )
        cars += [c for c in found if c not in cars]
    return cars


def car_id(car_dir: Path) -> str:
    """``[car] id`` of ``car.toml`` (the folder name when unreadable: the flow reports that error)."""
    try:
        cid = tomllib.loads((Path(car_dir) / "car.toml").read_text()).get("car", {}).get("id")
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        cid = None
    return cid if isinstance(cid, str) and cid else Path(car_dir).name


def _watched(path: Path, suffixes=DEFAULTS["suffixes"]) -> bool:
    return path.suffix.lower() in suffixes and not any(part.startswith(".") for part in path.parts)


def watched_files(car_dir: Path, suffixes=DEFAULTS["suffixes"]) -> list[Path]:
    """Absolute paths of the files watched for one car: its run's inputs + car-like files in its folder."""
    car_dir = Path(car_dir).resolve()
    files = set(car_input_files(car_dir).values())
    files |= {f for f in car_dir.rglob("*") if f.is_file() and _watched(f.relative_to(car_dir), suffixes)}
    return sorted(files)


def _name(car_dir: Path, f: Path) -> str:
    return Path(os.path.relpath(f, car_dir)).as_posix()


def scan_car(car_dir: Path, suffixes=DEFAULTS["suffixes"]) -> dict:
    """{path relative to the car folder (``../`` outside it): sha256} of the car's watched files.

    A listed input that does not exist is left out (it shows as removed, or added when it appears).
    """
    car_dir = Path(car_dir).resolve()
    out = {}
    for f in watched_files(car_dir, suffixes):
        try:
            out[_name(car_dir, f)] = _sha256(f)
        except (FileNotFoundError, IsADirectoryError):  # absent, or removed between listing and reading
            pass
    return out


def _rebuilt_since(car_dir: Path, before: dict, since: float) -> dict:
    """{path: sha256} of the car's FMUs a build rewrote since ``since`` (epoch seconds).

    A run started on a stale reference FMU rebuilds it (``refcar.build`` writes the FMU and its build
    record) and runs its stages on the new file: the new content is this run's, not an edit to run
    again. An FMU replaced without a new build record (a user's own export) stays a change.
    """
    from carparam.runs.stale import record_path

    out = {}
    for p, sha in scan_car(car_dir).items():
        if not p.endswith(".fmu") or sha == before.get(p):
            continue
        try:
            if record_path(car_dir / p).stat().st_mtime >= since:
                out[p] = sha
        except FileNotFoundError:
            pass
    return out


class CarWatcher:
    """Content-change detector for a set of car folders, with a persistent sha256 state.

    Parameters
    ----------
    cars : list of Path
        Car folders (see :func:`find_cars`).
    state_path : path
        JSON file ``{"cars": {car dir: {relative path: sha256}}}``, written atomically after each check.
    emit : callable
        ``emit(change: CarChange)``, called once per car whose files changed.
    """

    def __init__(self, cars: list[Path], state_path: str | os.PathLike, emit):
        self.cars = [Path(c).resolve() for c in cars]
        self.state_path = Path(state_path)
        self.emit = emit
        try:
            self.state = json.loads(self.state_path.read_text()).get("cars", {})
        except (OSError, ValueError):
            self.state = {}

    def _save(self) -> None:
        atomic_write_text(self.state_path, json.dumps({"cars": self.state}, indent=1, sort_keys=True))

    def check(self, cars: list[Path] | None = None) -> list[CarChange]:
        """Rescan ``cars`` (default all); emit and return one :class:`CarChange` per car whose content changed."""
        changes = []
        for car in self.cars if cars is None else cars:
            key = str(car)
            new = scan_car(car)
            old = self.state.get(key)
            self.state[key] = new
            if old is None:  # first sight: baseline only
                continue
            diff = tuple(
                {"path": p, "old_sha256": old.get(p), "new_sha256": new.get(p)}
                for p in sorted(set(old) | set(new))
                if old.get(p) != new.get(p)
            )
            if diff:
                change = CarChange(car_id(car), car, diff)
                started = time.time()
                self.emit(change)
                changes.append(change)
                self.state[key] = {**new, **_rebuilt_since(car, new, started)}
        self._save()
        self._refresh_files()  # an edit of car.toml or the XML may name other files
        return changes

    def _refresh_files(self) -> None:
        self.files = {car: set(watched_files(car)) for car in self.cars}

    def cars_of(self, path: str | os.PathLike) -> list[Path]:
        """The watched cars a file path belongs to (a shared file belongs to several; [] when none)."""
        p = Path(path).resolve()
        if not hasattr(self, "files"):
            self._refresh_files()
        return [
            car for car in self.cars if p in self.files[car] or (p.is_relative_to(car) and _watched(p.relative_to(car)))
        ]

    def car_of(self, path: str | os.PathLike) -> Path | None:
        """The first watched car a file path belongs to (None when none)."""
        cars = self.cars_of(path)
        return cars[0] if cars else None

    def watch_roots(self) -> list[Path]:
        """Folders to watch: every car folder and the folder of each input outside them (deduplicated)."""
        if not hasattr(self, "files"):
            self._refresh_files()
        roots = set(self.cars)
        for files in self.files.values():
            for f in files:
                if not any(f.is_relative_to(r) for r in self.cars) and f.parent.is_dir():
                    roots.add(f.parent)
        return sorted(r for r in roots if not any(r != o and r.is_relative_to(o) for o in roots))

    def run(self, stop: threading.Event, *, poll_s: float | None = None, on_ready=None) -> None:
        """Check once, then on every file-system change (watchfiles) or every ``poll_s`` seconds, until ``stop``.

        ``on_ready`` is called once changes are being watched: with notifications, after the watch is
        registered and a catch-up check has covered the moments before (an edit made right after
        start is never lost).
        """
        self.check()
        if poll_s:
            if on_ready:
                on_ready()
            while not stop.wait(poll_s):
                self.check()
            return
        import watchfiles

        ready = False
        while not stop.is_set():
            roots = self.watch_roots()
            first = True
            for batch in watchfiles.watch(
                *roots,
                stop_event=stop,
                debounce=DEFAULTS["debounce_ms"],
                rust_timeout=DEFAULTS["rust_timeout_ms"],
                raise_interrupt=False,
                yield_on_timeout=True,
                watch_filter=lambda _c, p: bool(self.cars_of(p)),
            ):
                if first:  # notifications are live from here: catch up on what changed while registering
                    first = False
                    self.check()
                    if not ready and on_ready:
                        on_ready()
                    ready = True
                    continue
                cars = sorted({c for _kind, p in batch for c in self.cars_of(p)})
                if cars:
                    self.check(cars)
                if self.watch_roots() != roots:  # the set of folders changed: watch the new set
                    break


def prefect_emitter(change: CarChange) -> None:
    """Send the change as a Prefect event ``carparam.car.changed`` (prints one line)."""
    from prefect.events import emit_event

    emit_event(event=EVENT, resource=change.resource(), payload=change.payload())
    files = ", ".join(c["path"] for c in change.changed)
    print(f"{time.strftime('%H:%M:%S')} {change.car_id}: changed {files} -> event {EVENT}", flush=True)


def flow_runner(out: str | os.PathLike):
    """An emitter that runs the ``full-car`` flow for the changed car in this process (``--run``).

    The flow module is imported here, once: each run then starts in an already warm process, on
    the FMU workers of the previous run (:func:`carparam.fmu.pool.keep_run_pools`). A run that
    fails prints its one-line error and the watcher goes on.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as flows.full_car sets it (before numpy loads)
    from carparam.fmu.pool import keep_run_pools
    from flows.full_car import full_car

    keep_run_pools()  # each run's FMU workers (and the FMUs they opened) serve the next run too

    out = str(Path(out).resolve())

    def run(change: CarChange) -> None:
        files = ", ".join(c["path"] for c in change.changed)
        print(f"{time.strftime('%H:%M:%S')} {change.car_id}: changed {files} -> running full-car here", flush=True)
        t0 = time.perf_counter()
        state = full_car(car=str(change.car_dir), out=out, return_state=True)
        took = time.perf_counter() - t0
        why = "" if state.is_completed() else f": {' '.join(str(state.message or '').split())}"
        print(f"{time.strftime('%H:%M:%S')} {change.car_id}: run {state.name} in {took:.1f} s{why}", flush=True)

    return run


def _flush_events(timeout_s: float = 10.0) -> None:
    try:
        from prefect.events.worker import EventsWorker

        EventsWorker.drain_all(timeout=timeout_s)
    except Exception:  # noqa: BLE001 - best effort at exit
        pass


def default_state_path() -> Path:
    return Path(os.environ.get("PREFECT_HOME", REPO / ".prefect")) / DEFAULTS["state_name"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m deployments.watch", description=__doc__.splitlines()[0])
    ap.add_argument(
        "dirs",
        nargs="*",
        metavar="DIR",
        help="car folder, or folder of car folders (default: the cars of deployments/serve.toml)",
    )
    ap.add_argument(
        "--state", default=None, help=f"sha256 state file (default: $PREFECT_HOME/{DEFAULTS['state_name']})"
    )
    ap.add_argument(
        "--poll",
        type=float,
        default=None,
        metavar="SECONDS",
        help="poll every SECONDS instead of file-system notifications",
    )
    ap.add_argument("--once", action="store_true", help="check once (emit for changes since the last check), exit")
    ap.add_argument(
        "--run",
        action="store_true",
        help="run the full-car flow here, in this warm process, instead of emitting an event (the warm path)",
    )
    ap.add_argument("--out", default="out", help="output root of --run (default: %(default)s)")
    args = ap.parse_args(argv)
    try:
        if args.dirs:
            cars = find_cars(args.dirs)
        else:
            from deployments.config import read_serve_config

            cars = read_serve_config()["cars"]
    except CarparamError as exc:
        print(f"carparam watch: error: {exc}", file=sys.stderr)
        return 2
    if not os.environ.get("PREFECT_API_URL") and args.run:
        print("carparam watch: error: --run needs PREFECT_API_URL (start a server: make server)", file=sys.stderr)
        return 2
    if not os.environ.get("PREFECT_API_URL"):
        print("carparam watch: warning: PREFECT_API_URL is not set; events go to no server", file=sys.stderr)
    else:
        from deployments.server import talking_to

        print(f"carparam watch: events: {talking_to()}", flush=True)
    emit = flow_runner(args.out) if args.run else prefect_emitter
    watcher = CarWatcher(cars, args.state or default_state_path(), emit)
    try:
        if args.once:
            watcher.check()
            return 0
        stop = threading.Event()

        def _stop(signum, _frame):
            print(f"carparam watch: {signal.Signals(signum).name} received, stopping", flush=True)
            stop.set()

        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
        watcher.run(
            stop,
            poll_s=args.poll,
            on_ready=lambda: print(
                f"watching {len(cars)} car(s): " + ", ".join(f"{car_id(c)} ({c})" for c in cars), flush=True
            ),
        )
        return 0
    finally:
        _flush_events()


if __name__ == "__main__":
    sys.exit(main())
