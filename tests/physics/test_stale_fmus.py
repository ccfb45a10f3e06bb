"""Stale reference FMUs: ``carparam check`` (and so the flow) says which FMU was built from older
files than the car's and how to rebuild it; a fresh build, or a user's own FMU, gives no warning."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from carparam.runs.stale import record_path, stale_fmu_warnings

REPO = Path(__file__).resolve().parents[2]
REFERENCE = REPO / "data" / "cars" / "f3-ref"


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    """A copy of the reference car whose static FMU is built (with its build record) for the copy."""
    from refcar.build import build_car_fmus

    folder = tmp_path_factory.mktemp("stale") / "car"
    shutil.copytree(REFERENCE, folder, ignore=shutil.ignore_patterns("fmus"))
    build_car_fmus(folder, only=["static"], kinds=())
    return folder


def _experiments(folder: Path) -> dict:
    from carparam.io.car import load_car

    return {k: v for k, v in load_car(folder).experiments.items() if k == "static"}


def test_a_fresh_build_is_not_stale(car):
    record = json.loads(record_path(car / "fmus" / "static.fmu").read_text())
    assert set(record["builds"]) == {"f3-ref"}
    assert {"vehicle.xml", "car.toml", "mappings/static.toml", "tyres/front.tir"} <= set(
        record["builds"]["f3-ref"]["inputs"]
    )
    assert "fmus/static/model.c" in record["builds"]["f3-ref"]["sources"]
    assert stale_fmu_warnings(car, "f3-ref", _experiments(car)) == {}


def test_an_xml_edit_names_the_fmu_the_file_and_the_rebuild(car, tmp_path):
    from refcar.build import build_car_fmus

    xml = car / "vehicle.xml"
    original = xml.read_text()
    try:
        xml.write_text(original + "\n<!-- edited -->\n")
        found = stale_fmu_warnings(car, "f3-ref", _experiments(car))
        assert list(found) == ["static"]
        message = found["static"]
        assert message.startswith(
            f"{car / 'fmus' / 'static.fmu'}: stale reference FMU: built from another version of {xml}"
        )
        assert f"-m refcar.build --car {car} (or make fmus CAR={car})" in message
        # carparam check reports it as a warning of the static experiment
        from carparam.carfolder.check import check_car

        assert message in check_car(car).warnings["static"]
        build_car_fmus(car, only=["static"], kinds=())  # the rebuild: a comment changes no start value
        assert stale_fmu_warnings(car, "f3-ref", _experiments(car)) == {}
    finally:
        xml.write_text(original)
        build_car_fmus(car, only=["static"], kinds=())


def test_a_source_edit_and_another_cars_build_are_found(car, monkeypatch, tmp_path):
    import carparam.runs.stale as stale

    # src/refcar as the build saw it, with one source edited since
    root = tmp_path / "refcar"
    shutil.copytree(REPO / "src" / "refcar", root, ignore=shutil.ignore_patterns("__pycache__"))
    (root / "fmus" / "static" / "model.c").write_text("/* edited */\n")
    monkeypatch.setattr(stale, "refcar_root", lambda: root)
    (message,) = stale_fmu_warnings(car, "f3-ref", _experiments(car)).values()
    assert "built from another version of src/refcar/fmus/static/model.c;" in message
    monkeypatch.undo()
    # another car id: this FMU was not built for it
    (message,) = stale_fmu_warnings(car, "other-car", _experiments(car)).values()
    assert "reference FMU not built for car other-car" in message


def test_a_users_own_fmu_has_no_record_and_is_not_checked(tmp_path):
    fmu = tmp_path / "mine.fmu"
    shutil.copy(REFERENCE / "fmus" / "static.fmu", fmu)
    assert stale_fmu_warnings(tmp_path, "mine", {"static": {"fmu": fmu}}) == {}


@pytest.mark.slow  # rebuilds the static FMU and runs the static stage (about 30 s on 2 busy cores)
def test_the_flow_rebuilds_a_stale_fmu_so_the_run_uses_the_edited_xml(car):
    """What the flow does before any stage (flows.full_car._rebuild_stale): an XML edit reaches the FMU."""
    import fmpy

    from carparam.runs.stale import rebuild_stale_fmus

    def chassis_mass(fmu):
        md = fmpy.read_model_description(str(fmu))
        return float(next(v.start for v in md.modelVariables if v.name == "m_chassis"))

    xml = car / "vehicle.xml"
    original = xml.read_text()
    assert '<mass unit="kg">497.0</mass>' in original and chassis_mass(car / "fmus" / "static.fmu") == 497.0
    said: list[str] = []
    try:
        xml.write_text(original.replace('<mass unit="kg">497.0</mass>', '<mass unit="kg">507.0</mass>', 1))
        assert rebuild_stale_fmus(car, "f3-ref", _experiments(car), say=said.append) == ["static"]
        assert chassis_mass(car / "fmus" / "static.fmu") == 507.0  # the new XML value is in the FMU
        assert stale_fmu_warnings(car, "f3-ref", _experiments(car)) == {}
        assert len(said) == 1 and said[0].endswith(": rebuilding it now") and "stale reference FMU" in said[0]
        assert rebuild_stale_fmus(car, "f3-ref", _experiments(car), say=said.append) == []  # fresh: nothing run
    finally:
        xml.write_text(original)
        rebuild_stale_fmus(car, "f3-ref", _experiments(car), say=said.append)
