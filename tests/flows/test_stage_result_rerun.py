"""A stage-result mapping source in the flow (real Prefect server): the acceleration experiment reads
``static:total_mass`` (and more) from the static stage, so a changed static result reruns it and a
static rerun with the same values does not."""

from __future__ import annotations

import json

import pytest

from tests.flows.test_full_car import _task_states

pytestmark = pytest.mark.slow

EXPECTED = ("static", "engine", "acceleration", "write-outputs")


def _run(car, out):
    from flows.full_car import full_car

    state = full_car(car=str(car), out=str(out), stages=["acceleration"], return_state=True)
    assert state.is_completed(), state
    return _task_states(state, expected=EXPECTED)


def test_acceleration_reruns_when_the_static_result_it_reads_changes(prefect_server, car_copy, tmp_path):
    out = tmp_path / "out"
    states = _run(car_copy, out)  # acceleration alone pulls in static and engine: its mapping reads them
    assert (states["static"], states["engine"], states["acceleration"]) == ("Completed", "Completed", "Completed")
    # a run of selected stages commits its own set beside the full one, which it does not replace
    assert not (out / "f3-ref" / "parameters.json").exists()
    first = json.loads((out / "f3-ref" / "selected_stages" / "parameters.json").read_text())
    assert set(first["stages"]) == {"static", "engine", "acceleration"}
    # the FMU ran with the workbook's numbers and its mapping's aero (the car's map at the static ride
    # heights), so nothing is left to warn about
    warnings = first["warnings"].get("acceleration", [])
    assert warnings == [], warnings
    from openpyxl import load_workbook

    rows = list(load_workbook(out / "f3-ref" / "selected_stages" / "parameters.xlsx")["Provenance"].values)
    assert [r[1] for r in rows if r[0] == "warning:acceleration"] == warnings

    mapping = car_copy / "mappings" / "static.toml"
    text = mapping.read_text()
    # a static rerun with the same results (a comment in its mapping): acceleration stays cached
    mapping.write_text(text + "\n# edited by a test\n")
    states = _run(car_copy, out)
    assert (states["static"], states["acceleration"]) == ("Completed", "Cached")

    # 25 kg of ballast instead of the XML's 10 kg, in the static experiment only (the XML, which the
    # acceleration stage also reads, is unchanged): static.total_mass + 15 kg, acceleration reruns
    line = 'm_ballast = { source = "vehicle:ballast.mass" }'
    assert text.count(line) == 1
    mapping.write_text(text.replace(line, 'm_ballast = { source = "value:25.0" }'))
    states = _run(car_copy, out)
    assert (states["static"], states["engine"], states["acceleration"]) == ("Completed", "Cached", "Completed")
    after = json.loads((out / "f3-ref" / "selected_stages" / "parameters.json").read_text())
    mass = (first["stages"]["static"]["total_mass"]["value"], after["stages"]["static"]["total_mass"]["value"])
    assert mass[1] - mass[0] == pytest.approx(15.0, rel=1e-9)
