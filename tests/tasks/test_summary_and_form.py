"""What the UI shows: the summary opens with the consistency verdict and what changed, runs are named by
car, and the Run form's descriptions hold no ``<...>`` that the UI would take for an HTML tag."""

from __future__ import annotations

import pytest

from carparam.comparison.manoeuvres import TARGETS, verdict_markdown


def _table(**errors) -> dict:
    return {f"max_rel_error_{g}": {"value": v, "unit": "1"} for g, v in errors.items()}


def test_verdict_names_each_target_and_what_missed():
    assert set(TARGETS) == {"acceleration", "acceleration_trace", "braking", "cornering"}
    ok = verdict_markdown(_table(acceleration=0.0042, acceleration_trace=0.005, braking=0.0105, cornering=0.019))
    assert ok == (
        "**consistency: all 4 targets met**: acceleration 0.42 % (target 1 %), acceleration_trace 0.50 % "
        "(target 1 %), braking 1.05 % (target 2 %), cornering 1.90 % (target 2 %)"
    )
    missed = verdict_markdown(_table(acceleration=0.0042, acceleration_trace=0.005, braking=0.046, cornering=None))
    assert missed.startswith("**consistency: 2 of 4 targets missed**: acceleration 0.42 % (target 1 %), ")
    assert "**braking 4.60 % (target 2 %, missed)**" in missed and "**cornering: no model value (missed)**" in missed
    assert verdict_markdown(None) == "**consistency: not checked** (the stage did not run)"


def test_summary_opens_with_its_head():
    from tasks.publish import _summary_markdown

    text = _summary_markdown(
        "f3-ref", {"static": {"total_mass": {"value": 673.0, "unit": "kg"}}}, head="VERDICT\n\n## changes"
    )
    assert text.splitlines()[:4] == ["# f3-ref: parameters", "", "VERDICT", ""]
    assert text.index("## changes") < text.index("## static")


def test_run_form_descriptions_render():
    from prefect.utilities.callables import parameter_schema

    from flows.full_car import full_car
    from flows.parameters import check_descriptions

    schema = parameter_schema(full_car.fn).model_dump()
    descriptions = [p.get("description", "") for p in schema["properties"].values()]
    assert len(descriptions) == 7 and all(descriptions)
    assert check_descriptions(descriptions) == []
    assert "OUT/CAR_ID/" in schema["properties"]["out"]["description"]
    assert check_descriptions(["results go to <out>/<car id>/"]) == ["results go to <out>/<car id>/"]


def test_runs_are_named_by_car(monkeypatch):
    import re

    import prefect.runtime.flow_run as flow_run

    from flows.full_car import run_name

    monkeypatch.setattr(flow_run, "parameters", {"car": "data/cars/f3-ref-hybrid"}, raising=False)
    assert re.fullmatch(r"f3-ref-hybrid \d{4}-\d\d-\d\d \d\d:\d\d", run_name())
    monkeypatch.setattr(flow_run, "parameters", {"car": "no/such/car"}, raising=False)
    assert run_name().startswith("car ")  # the folder's name; the run itself reports the missing car.toml


@pytest.mark.parametrize("value", [0.02])
def test_a_target_met_exactly_is_met(value):
    table = _table(acceleration=0.01, acceleration_trace=0.01, braking=value, cornering=value)
    assert "all 4 targets met" in verdict_markdown(table)


def test_verdict_counts_the_driven_lap_where_it_ran():
    base = dict(acceleration=0.004, acceleration_trace=0.005, braking=0.01, cornering=0.01)
    met = verdict_markdown(_table(**base) | {"lap_time_rel_error": {"value": -0.0099, "unit": "1"}})
    assert met.startswith("**consistency: all 5 targets met**") and met.endswith("lap_time 0.99 % (target 1 %)")
    missed = verdict_markdown(_table(**base) | {"lap_time_rel_error": {"value": -0.028, "unit": "1"}})
    assert missed.startswith("**consistency: 1 of 5 targets missed**")
    assert "**lap_time 2.80 % (target 1 %, missed)**" in missed
    failed = verdict_markdown(_table(**base) | {"lap_time_rel_error": {"value": None, "unit": "1"}})
    assert "**lap_time: not compared (missed)**" in failed


def test_stages_card_lists_the_stages_in_the_flows_order(tmp_path):
    """Results given out of order, a skipped stage and a failed check: one row each, in STAGES order."""
    from carparam.registry import STAGES
    from tasks.publish import _stages_markdown

    def result(name, publish_as=None, **artefacts):
        params = {"x": {"value": 1.0, "unit": "m"}}
        return {
            "stage": name,
            "publish_as": publish_as or name,
            "result": {"parameters": params},
            "artefacts": artefacts,
        }

    rec = {"path": "artefacts/static/loads__0123.csv"}
    results = [
        result("consistency", **{"figure:overlay": {"path": "artefacts/consistency/overlay__ab.png"}}),
        result("static", loads=rec, parameters={"path": "artefacts/static/parameters__9.json"}),
        result("aero_validation", "aero"),
    ]
    text = _stages_markdown(
        "f3-ref", results, str(tmp_path), {"suspension": "no suspension experiment"}, {"consistency": "missed"}
    )
    rows = [line.split(" | ") for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    order = [s.name for s in STAGES if s.name in {"static", "suspension", "aero_validation", "consistency"}]
    assert [r[1] for r in rows] == [n if n != "aero_validation" else "aero_validation (as aero)" for n in order]
    assert [r[0] for r in rows] == ["| 1", "| 2", "| 3", "| 4"]
    static, suspension, _aero, consistency = rows
    assert static[2] == "1 parameter " and static[3].startswith("[loads](") and "parameters__9" not in static[3]
    assert static[3].endswith("artefacts/static/loads__0123.csv) |")
    assert suspension[2] == "skipped: no suspension experiment"
    assert "**check failed**: missed" in consistency[2] and consistency[3].startswith("[overlay](")
