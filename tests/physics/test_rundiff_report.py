"""Run differences (carparam.runs.diff, python -m flows.diff) and the HTML report (carparam.runs.report).

Documents are built by hand here, artefacts written with the real ArtefactStore, so every expected
value (old, new, relative change, which input changed, embedded bytes) is known independently.
"""

from __future__ import annotations

import base64
import copy
import hashlib
import json

import pytest

from carparam.errors import InputFileError
from carparam.runs.artefacts import ArtefactStore
from carparam.runs.diff import (
    archive_run,
    attribute_changes,
    changes_markdown,
    diff_inputs,
    diff_parameters,
    format_diff,
    format_value,
    load_run,
    read_previous_run,
    stage_input_changes,
)
from carparam.runs.report import build_report_html, figure_records, finish_run, write_report

SHA = {k: hashlib.sha256(k.encode()).hexdigest() for k in ("xml-a", "xml-b", "tir-f", "tir-r", "fmu", "map")}

# a 1x1 PNG (valid file signature + IHDR/IDAT/IEND)
PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg=="
)


def _p(value, unit="", description="", source="test"):
    return {"value": value, "unit": unit, "description": description, "source": source}


def _doc(friction=0.45, xml="xml-a", curve=(1.0, 2.0, 3.0), mass=673.0):
    torque = 2 * 0.6 * 120e5 * 4072e-6 * 0.115 * friction
    return {
        "car": "f3-ref",
        "code_version": "c0de",
        "inputs": {
            "vehicle_xml": SHA[xml],
            "tyre_front": SHA["tir-f"],
            "tyre_rear": SHA["tir-r"],
            "static_fmu": SHA["fmu"],
        },
        "stages": {
            "static": {"total_mass": _p(mass, "kg", "total mass"), "wheelbase": _p(2.88, "m")},
            "braking": {
                "max_brake_torque_front": _p(torque, "N.m", "front <max> torque & more"),
                "brake_bias_front": _p(0.6, "1"),
            },
            "tyre": {"front_fy_D": _p(1.6, "1"), "curve": _p(list(curve), "N")},
        },
    }


def _with_artefacts(doc, out, *, xml, static_inputs_fmu=SHA["fmu"]):
    """Write each stage's parameters artefact like the tasks do (sidecar = the inputs the stage read)."""
    store = ArtefactStore(out)
    static_rec = store.write_json(
        "static",
        "parameters",
        doc["stages"]["static"],
        inputs={"fmu": static_inputs_fmu, "vehicle_xml": SHA[xml]},
        code="s1",
    )
    doc["artefacts"] = {
        "static": {"parameters": static_rec},
        "braking": {
            "parameters": store.write_json(
                "braking", "parameters", doc["stages"]["braking"], inputs={"vehicle_xml": SHA[xml]}, code="b1"
            )
        },
        "tyre": {
            "parameters": store.write_json(
                "tyre",
                "parameters",
                doc["stages"]["tyre"],
                inputs={
                    "tyre_front": SHA["tir-f"],
                    "tyre_rear": SHA["tir-r"],
                    "static_parameters": static_rec["sha256"],
                },
                code="t1",
            ),
            "figure:tyre_front_fy": store.write_bytes("tyre", "tyre_front_fy", "png", PNG),
        },
    }
    return doc


# ---------------------------------------------------------------------------------------------- diff


def test_diff_reports_exactly_the_changed_parameters_with_old_new_and_relative_change():
    a, b = _doc(0.45), _doc(0.50)
    changes = diff_parameters(a, b)
    assert [(c.stage, c.name, c.kind) for c in changes] == [("braking", "max_brake_torque_front", "changed")]
    c = changes[0]
    assert c.old == pytest.approx(2 * 0.6 * 120e5 * 4072e-6 * 0.115 * 0.45, rel=1e-15)
    assert c.new == pytest.approx(2 * 0.6 * 120e5 * 4072e-6 * 0.115 * 0.50, rel=1e-15)
    assert c.unit == "N.m"
    assert c.relative_change == pytest.approx(0.50 / 0.45 - 1, rel=1e-12)
    assert diff_parameters(a, copy.deepcopy(a)) == []


def test_diff_added_removed_unit_change_curves_and_tolerance():
    a, b = _doc(), _doc(curve=(1.0, 2.5, 3.0))
    del b["stages"]["static"]["wheelbase"]
    b["stages"]["static"]["track"] = _p(1.5, "m")
    b["stages"]["braking"]["brake_bias_front"]["unit"] = "-"  # unit alone
    b["stages"]["tyre"]["front_fy_D"]["value"] = 1.6 * (1 + 1e-15)  # below rel_tol: equal
    got = {(c.stage, c.name): c for c in diff_parameters(a, b)}
    assert set(got) == {
        ("static", "wheelbase"),
        ("static", "track"),
        ("braking", "brake_bias_front"),
        ("tyre", "curve"),
    }
    assert (got["static", "wheelbase"].kind, got["static", "wheelbase"].old, got["static", "wheelbase"].new) == (
        "removed",
        2.88,
        None,
    )
    assert (got["static", "track"].kind, got["static", "track"].new) == ("added", 1.5)
    assert (got["braking", "brake_bias_front"].old_unit, got["braking", "brake_bias_front"].unit) == ("1", "-")
    assert got["tyre", "curve"].relative_change is None
    assert "max |change| 0.5" in format_diff([got["tyre", "curve"]])
    # a looser tolerance hides a small change, a strict one shows it
    c = _doc(mass=673.0 * (1 + 1e-9))
    assert diff_parameters(_doc(), c, rel_tol=1e-6) == []
    assert len(diff_parameters(_doc(), c, rel_tol=1e-12)) == 1


def test_diff_inputs_lists_changed_shas():
    a, b = _doc(xml="xml-a"), _doc(xml="xml-b")
    b["inputs"]["new_file"] = SHA["map"]
    got = diff_inputs(a, b)
    assert [(i.name, i.old_sha256, i.new_sha256) for i in got] == [
        ("vehicle_xml", SHA["xml-a"], SHA["xml-b"]),
        ("new_file", None, SHA["map"]),
    ]


def test_stage_input_changes_reads_the_stage_sidecars(tmp_path):
    a = _with_artefacts(_doc(0.45, "xml-a"), tmp_path, xml="xml-a")
    b = _with_artefacts(_doc(0.50, "xml-b"), tmp_path, xml="xml-b")
    got = stage_input_changes(a, b, out_dir=tmp_path)
    # the XML changed: static and braking read it; static's output is the same content -> same artefact,
    # whose (shared) sidecar now lists the new XML: no change seen for static, nor for tyre (same upstream)
    assert got == {"static": [], "braking": ["vehicle_xml"], "tyre": []}
    # without the sidecars every stage gets the run's changed inputs
    assert stage_input_changes(a, b) == {"static": ["vehicle_xml"], "braking": ["vehicle_xml"], "tyre": ["vehicle_xml"]}


def test_upstream_artefact_and_local_names_are_attributed(tmp_path):
    a = _with_artefacts(_doc(mass=673.0), tmp_path, xml="xml-a")
    b = _doc(mass=680.0)
    b["inputs"]["static_fmu"] = SHA["map"]  # the FMU changed -> static output changed -> tyre's upstream
    b["stages"]["tyre"]["front_fy_D"]["value"] = 1.59  # ... and the tyre fit with it
    b = _with_artefacts(b, tmp_path, xml="xml-a", static_inputs_fmu=SHA["map"])
    got = stage_input_changes(a, b, out_dir=tmp_path)
    assert got["static"] == ["static_fmu"]  # local name "fmu" reported under the run's input name
    assert got["tyre"] == ["static_parameters"]
    assert got["braking"] == []
    got = {c.name: c.causes for c in attribute_changes(a, b, out_dir=tmp_path)}
    assert got == {"total_mass": ("static_fmu",), "front_fy_D": ("static_parameters",)}


def test_changes_markdown_table(tmp_path):
    assert "First run" in changes_markdown(None, _doc())
    a = _with_artefacts(_doc(0.45, "xml-a"), tmp_path, xml="xml-a")
    b = _with_artefacts(_doc(0.50, "xml-b"), tmp_path, xml="xml-b")
    md = changes_markdown(a, b, out_dir=tmp_path)
    old, new = (2 * 0.6 * 120e5 * 4072e-6 * 0.115 * f for f in (0.45, 0.50))
    assert f"| vehicle_xml | `{SHA['xml-a'][:12]}` | `{SHA['xml-b'][:12]}` |" in md
    assert f"| braking.max_brake_torque_front | {old:.6g} N.m | {new:.6g} N.m | +11.1 % | vehicle_xml |" in md
    assert md.count("| braking.") == 1 and "static.total_mass" not in md
    assert "No parameter changed." in changes_markdown(a, copy.deepcopy(a), out_dir=tmp_path)


def test_format_value():
    assert format_value(3034.4544000000005, "N.m") == "3034.45 N.m"
    assert format_value([3.0, 1.0, 2.0], "N") == "[3 values, 1 .. 3] N"
    assert format_value(None) == "-"
    assert format_value("engine") == "engine"


def test_load_run_forms_and_errors(tmp_path):
    car = tmp_path / "out" / "f3-ref"
    car.mkdir(parents=True)
    (car / "parameters.json").write_text(json.dumps(_doc()))
    for form in (car / "parameters.json", car, tmp_path / "out"):
        assert load_run(form)["car"] == "f3-ref"
    with pytest.raises(InputFileError, match="run not found"):
        load_run(tmp_path / "nope")
    (tmp_path / "out" / "other").mkdir()
    (tmp_path / "out" / "other" / "parameters.json").write_text(json.dumps(_doc()))
    with pytest.raises(InputFileError, match=r"2 car folders \(f3-ref, other\); name one"):
        load_run(tmp_path / "out")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputFileError, match="bad.json: not valid JSON"):
        load_run(bad)
    bad.write_text('{"car": "x"}')
    with pytest.raises(InputFileError, match="no 'stages' object"):
        load_run(bad)
    previous = read_previous_run(car)
    assert previous is not None and previous["car"] == "f3-ref"
    assert read_previous_run(tmp_path / "first-run") is None
    (car / "parameters.json").write_text("{trunc")
    assert read_previous_run(car) is None


def test_diff_cli_prints_old_new_and_cause(tmp_path, capsys):
    from flows.diff import main

    out = tmp_path / "out" / "f3-ref"
    a = _with_artefacts(_doc(0.45, "xml-a"), out, xml="xml-a")
    b = _with_artefacts(_doc(0.50, "xml-b"), out, xml="xml-b")
    archive_run(out, a, "run-one")
    (out / "parameters.json").write_text(json.dumps(b))
    assert main(["run-one", str(out), "--out", str(tmp_path / "out")]) == 1  # differ: 1, like diff
    text = capsys.readouterr().out
    old, new = (2 * 0.6 * 120e5 * 4072e-6 * 0.115 * f for f in (0.45, 0.50))
    assert f"braking.max_brake_torque_front: {old:.6g} N.m -> {new:.6g} N.m  (+11.1 %; input: vehicle_xml)" in text
    assert f"input vehicle_xml: {SHA['xml-a'][:12]} -> {SHA['xml-b'][:12]}" in text
    assert main([str(out), str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["parameters"] == []
    assert main([str(tmp_path / "missing"), str(out), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "not found" in err and "archived runs under" in err and "f3-ref/run-one" in err


# -------------------------------------------------------------------------------------------- report


def test_report_has_every_stage_parameter_figure_and_provenance(tmp_path):
    doc = _with_artefacts(_doc(), tmp_path, xml="xml-a")
    assert [w for w, _ in figure_records(doc)["tyre"]] == ["tyre_front_fy"]
    html = build_report_html(doc, out_dir=tmp_path, run_info={"flow run": "brave-otter"})
    for stage, params in doc["stages"].items():
        assert f'<h2 id="stage-{stage}">{stage}</h2>' in html
        for name in params:
            assert f"<code>{name}</code>" in html
    rec = doc["artefacts"]["tyre"]["figure:tyre_front_fy"]
    # links by URL (file:// here, no file server): they hold from the run folder's copy too
    url = (tmp_path / rec["path"]).resolve().as_uri()
    assert f'<a href="{url}"><img src="data:image/png;base64,{base64.b64encode(PNG).decode()}"' in html
    assert "front &lt;max&gt; torque &amp; more" in html  # escaped
    assert f"<code>{SHA['xml-a']}</code>" in html and "<code>brave-otter</code>" in html
    table = (tmp_path / doc["artefacts"]["braking"]["parameters"]["path"]).resolve().as_uri()
    assert f'href="{table}"' in html  # non-figure artefact linked
    linked = build_report_html(doc, out_dir=tmp_path, embed_figures=False)
    assert f'<img src="{url}"' in linked and "base64" not in linked


def test_report_marks_changes_and_is_written_atomically(tmp_path):
    a = _with_artefacts(_doc(0.45, "xml-a"), tmp_path, xml="xml-a")
    b = _with_artefacts(_doc(0.50, "xml-b"), tmp_path, xml="xml-b")
    path = write_report(tmp_path, b, previous=a)
    assert path == tmp_path / "report.html"
    html = path.read_text()
    assert html.startswith("<!DOCTYPE html>") and html.rstrip().endswith("</html>")
    assert '<tr class="changed"><td><code>max_brake_torque_front</code>' in html
    assert html.count('class="changed"') == 1
    assert "<td>vehicle_xml</td></tr>" in html
    assert not list(tmp_path.glob(".report.html.*"))  # no temporary left behind


def test_finish_run_writes_report_archive_and_markdown(tmp_path, capsys):
    from flows.diff import main

    a = _with_artefacts(_doc(0.45, "xml-a"), tmp_path / "f3-ref", xml="xml-a")
    first = finish_run(tmp_path / "f3-ref", a, previous=None, run_name="brave-otter")
    assert "First run" in first.changes_markdown
    b = _with_artefacts(_doc(0.50, "xml-b"), tmp_path / "f3-ref", xml="xml-b")
    second = finish_run(tmp_path / "f3-ref", b, previous=a, run_name="calm-lynx", run_info={"flow run": "calm-lynx"})
    assert second.report_path.read_text().count('class="changed"') == 1
    assert "| braking.max_brake_torque_front |" in second.changes_markdown
    assert second.archive_path is not None and json.loads(second.archive_path.read_text()) == b
    assert main(["brave-otter", "calm-lynx", "--out", str(tmp_path), "--json"]) == 1
    (change,) = json.loads(capsys.readouterr().out)["parameters"]
    assert (change["name"], change["causes"]) == ("max_brake_torque_front", ["vehicle_xml"])


def test_carparam_command_dispatch(tmp_path, capsys):
    from flows.cli import main

    assert main(["--help"]) == 0 and "carparam diff" in capsys.readouterr().out
    assert main(["frobnicate"]) == 2 and "unknown command 'frobnicate'" in capsys.readouterr().err
    out = tmp_path / "f3-ref"
    doc = _with_artefacts(_doc(), out, xml="xml-a")
    (out / "parameters.json").write_text(json.dumps(doc))
    assert main(["report", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out / "report.html")
    assert "<code>total_mass</code>" in (out / "report.html").read_text()
    assert main(["diff", str(out), str(out)]) == 0 and "no parameter changed" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "nothing")]) == 2 and "run not found" in capsys.readouterr().err


def test_two_runs_of_one_name_keep_two_archives(tmp_path):
    """Run names are per minute (``f3-ref 2026-12-24 01:43``): a second run of the same name is archived beside the first."""
    from carparam.runs.diff import archive_run

    first = archive_run(tmp_path, {"run": 1}, "f3-ref 2026-12-24 01:43")
    second = archive_run(tmp_path, {"run": 2}, "f3-ref 2026-12-24 01:43")
    assert first != second and first.exists() and second.exists()
    assert json.loads(first.read_text()) == {"run": 1} and json.loads(second.read_text()) == {"run": 2}
