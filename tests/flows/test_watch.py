"""The car watcher (python -m deployments.watch): an event only when a file's sha256 changes.

Detection logic is tested in-process with a recording emitter; one test runs the real watcher process
against the session's Prefect server and reads the events back from the API.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from carparam.errors import InputFileError
from deployments.watch import CarWatcher, car_id, find_cars, scan_car

EDIT = ('<brake_pad friction="0.45"/>', '<brake_pad friction="0.50"/>')


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _mini_car(root: Path, name="car-a", cid="car-a") -> Path:
    car = root / name
    (car / "tyres").mkdir(parents=True)
    (car / "car.toml").write_text(f'[car]\nid = "{cid}"\nvehicle_xml = "vehicle.xml"\nvehicle_mapping = "m.toml"\n')
    (car / "vehicle.xml").write_text("<vehicle><mass>1</mass></vehicle>\n")
    (car / "tyres" / "front.tir").write_text("[MODEL]\nFITTYP = 61\n")
    (car / "notes.txt").write_text("not a car input\n")
    return car


def _watcher(cars, tmp_path):
    seen: list = []
    return CarWatcher(cars, tmp_path / "state.json", seen.append), seen


def test_find_cars_and_bad_folders(tmp_path):
    a, b = _mini_car(tmp_path / "cars", "car-a"), _mini_car(tmp_path / "cars", "car-b", "b-id")
    assert find_cars([tmp_path / "cars"]) == [a, b]
    assert find_cars([a, tmp_path / "cars"]) == [a, b]  # no duplicates
    assert (car_id(a), car_id(b)) == ("car-a", "b-id")
    with pytest.raises(InputFileError, match="nope: folder to watch does not exist"):
        find_cars([tmp_path / "nope"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputFileError, match="empty: no car.toml in this folder nor in its subfolders"):
        find_cars([tmp_path / "empty"])
    assert set(scan_car(a)) == {"car.toml", "vehicle.xml", "tyres/front.tir"}


def test_event_only_when_content_changes(tmp_path):
    car = _mini_car(tmp_path)
    w, seen = _watcher([car], tmp_path)
    assert w.check() == [] and seen == []  # first sight: baseline only
    xml = car / "vehicle.xml"
    os.utime(xml, (time.time() + 5, time.time() + 5))  # touch
    xml.write_text(xml.read_text())  # saved unchanged
    (car / "notes.txt").write_text("edited, but not watched\n")
    (car / ".vehicle.xml.123.partial").write_text("temporary of an atomic write\n")
    assert w.check() == [] and seen == []
    old = _sha(xml)
    xml.write_text("<vehicle><mass>2</mass></vehicle>\n")
    (change,) = w.check()
    assert seen == [change]
    assert change.changed == ({"path": "vehicle.xml", "old_sha256": old, "new_sha256": _sha(xml)},)
    assert change.resource() == {
        "prefect.resource.id": "carparam.car.car-a",
        "prefect.resource.name": "car-a",
        "carparam.car-dir": str(car.resolve()),
        "carparam.car-id": "car-a",
    }
    assert w.check() == []  # reported once


def test_added_removed_files_and_changes_while_down(tmp_path):
    car = _mini_car(tmp_path)
    _watcher([car], tmp_path)[0].check()
    (car / "tyres" / "rear.tir").write_text("[MODEL]\n")  # while no watcher runs
    (car / "tyres" / "front.tir").unlink()
    w, seen = _watcher([car], tmp_path)  # a new watcher reads the state file
    w.check()
    assert [(c["path"], c["old_sha256"] is None, c["new_sha256"] is None) for c in seen[0].changed] == [
        ("tyres/front.tir", False, True),
        ("tyres/rear.tir", True, False),
    ]


def test_run_loop_with_file_notifications_stops_on_event(tmp_path):
    car = _mini_car(tmp_path)
    w, seen = _watcher([car], tmp_path)
    stop, ready = threading.Event(), threading.Event()
    t = threading.Thread(target=w.run, args=(stop,), kwargs={"on_ready": ready.set}, daemon=True)
    t.start()
    try:
        assert ready.wait(20)
        time.sleep(0.5)
        (car / "tyres" / "front.tir").write_text("[MODEL]\nFITTYP = 62\n")
        deadline = time.monotonic() + 20
        while not seen and time.monotonic() < deadline:
            time.sleep(0.1)
        assert [c["path"] for c in seen[0].changed] == ["tyres/front.tir"]
    finally:
        stop.set()
        t.join(10)
    assert not t.is_alive()


def test_cli_missing_folder_fails_with_clear_message(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "deployments.watch", str(tmp_path / "no-such-car")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert f"carparam watch: error: {tmp_path / 'no-such-car'}: folder to watch does not exist" in proc.stderr
    assert "Traceback" not in proc.stderr


def _events_for(car: Path) -> list:
    import anyio
    from prefect.client.orchestration import get_client
    from prefect.events.filters import EventFilter, EventNameFilter, EventResourceFilter
    from prefect.events.schemas.events import ResourceSpecification

    label = ResourceSpecification({"carparam.car-dir": str(car.resolve())})
    flt = EventFilter(event=EventNameFilter(name=["carparam.car.changed"]), resource=EventResourceFilter(labels=label))

    async def read():
        async with get_client() as client:
            page = await client.read_events(flt, limit=50)
            return [e for e in page.events if e.resource.get("carparam.car-dir") == str(car.resolve())]

    return anyio.run(read)


@pytest.mark.slow
def test_watcher_process_emits_one_prefect_event_per_content_change(prefect_server, car_copy, tmp_path):
    log = tmp_path / "watch.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "deployments.watch", str(car_copy), "--state", str(tmp_path / "state.json")],
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=dict(os.environ),
        )
    try:
        deadline = time.monotonic() + 60
        while "watching 1 car(s)" not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.2)
        xml = car_copy / "vehicle.xml"
        os.utime(xml)  # touch: nothing
        xml.write_bytes(xml.read_bytes())  # same content: nothing
        time.sleep(1.5)
        old = _sha(xml)
        text = xml.read_text()
        assert EDIT[0] in text
        xml.write_text(text.replace(*EDIT, 1))
        events: list = []
        deadline = time.monotonic() + 60
        while not events and time.monotonic() < deadline:  # the server persists events within seconds
            time.sleep(1)
            events = _events_for(car_copy)
        time.sleep(2)
        events = _events_for(car_copy)
        assert len(events) == 1, (events, log.read_text())
        e = events[0]
        assert e.resource.id == "carparam.car.f3-ref"
        assert e.payload["changed"] == [{"path": "vehicle.xml", "old_sha256": old, "new_sha256": _sha(xml)}]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
    assert proc.returncode == 0, log.read_text()  # SIGTERM: clean exit


# ------------------------------------------------------------- every hashed input, wherever it lives


@pytest.fixture
def two_cars(repo_root, tmp_path):
    """Copies of both reference cars (without FMUs): the hybrid reads ../f3-ref/vehicle.xml and more."""
    import shutil

    root = tmp_path / "cars"
    for name in ("f3-ref", "f3-ref-hybrid"):
        shutil.copytree(repo_root / "data" / "cars" / name, root / name, ignore=shutil.ignore_patterns("fmus"))
    return root / "f3-ref", root / "f3-ref-hybrid"


def test_every_file_a_run_hashes_is_watched(two_cars):
    from carparam.inputs import car_input_files

    ref, hybrid = two_cars
    files = car_input_files(hybrid)
    assert files["vehicle_xml"] == (ref / "vehicle.xml").resolve()
    assert files["static_fmu"] == (ref / "fmus" / "static.fmu").resolve()
    assert files["tyre_front"] == (ref / "tyres" / "front.tir").resolve()
    assert car_input_files(ref)["aero_map_logged_lap"] == (ref / "logged_lap.csv").resolve()
    assert {"../f3-ref/vehicle.xml", "../f3-ref/tyres/rear.tir", "car.toml"} <= set(scan_car(hybrid))
    assert "logged_lap.csv" in scan_car(ref)


def test_edits_of_a_logged_lap_and_of_a_shared_xml_emit_for_the_right_cars(two_cars, tmp_path):
    ref, hybrid = two_cars
    w, seen = _watcher([ref, hybrid], tmp_path)
    w.check()
    lap = ref / "logged_lap.csv"
    lap.write_text(lap.read_text() + "\n")
    got = {ch.car_id: [x["path"] for x in ch.changed] for ch in w.check()}
    # the hybrid validates its aero against f3-ref's logged lap: one event per car that reads the file
    assert got == {"f3-ref": ["logged_lap.csv"], "f3-ref-hybrid": ["../f3-ref/logged_lap.csv"]}
    xml = ref / "vehicle.xml"
    xml.write_text(xml.read_text().replace(*EDIT, 1))
    got = {ch.car_id: [x["path"] for x in ch.changed] for ch in w.check()}
    assert got == {"f3-ref": ["vehicle.xml"], "f3-ref-hybrid": ["../f3-ref/vehicle.xml"]}
    assert w.cars_of(xml) == [ref.resolve(), hybrid.resolve()]


def test_notifications_reach_a_file_outside_the_car_folder(two_cars, tmp_path):
    import shutil

    ref, hybrid = two_cars
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    shutil.copy(ref / "vehicle.xml", outside / "vehicle.xml")
    toml = hybrid / "car.toml"
    text = toml.read_text().replace(
        'vehicle_xml = "../f3-ref/vehicle.xml"', f'vehicle_xml = "{outside / "vehicle.xml"}"'
    )
    # a file outside the car folder must lie in a declared allowed root
    toml.write_text(text.replace('allowed_roots = ["../f3-ref"]', f'allowed_roots = ["../f3-ref", "{outside}"]'))
    w, seen = _watcher([hybrid], tmp_path)
    assert outside.resolve() in w.watch_roots()
    stop, ready = threading.Event(), threading.Event()
    t = threading.Thread(target=w.run, args=(stop,), kwargs={"on_ready": ready.set}, daemon=True)
    t.start()
    try:
        assert ready.wait(20)
        time.sleep(0.5)
        xml = outside / "vehicle.xml"
        xml.write_text(xml.read_text().replace(*EDIT, 1))
        deadline = time.monotonic() + 20
        while not seen and time.monotonic() < deadline:
            time.sleep(0.1)
        assert seen and [c["path"] for c in seen[0].changed] == ["../../elsewhere/vehicle.xml"]
    finally:
        stop.set()
        t.join(10)
    assert not t.is_alive()


def test_serve_configuration_lists_every_car_by_default(repo_root, tmp_path):
    from deployments.config import read_serve_config

    cfg = read_serve_config()
    assert cfg["cars"] == sorted(p.parent.resolve() for p in (repo_root / "data" / "cars").glob("*/car.toml"))
    assert [c.name for c in cfg["cars"]] == ["f3-ref", "f3-ref-hybrid", "gt-ref"]
    bad = tmp_path / "serve.toml"
    bad.write_text('cars = ["data/cars/no-such-car"]\n')
    with pytest.raises(InputFileError, match="cars entry 'data/cars/no-such-car' matches no folder with car.toml"):
        read_serve_config(bad)
    bad.write_text('cars = ["data/cars/*"]\nnightly = true\n')
    with pytest.raises(InputFileError, match="unknown key"):
        read_serve_config(bad)
