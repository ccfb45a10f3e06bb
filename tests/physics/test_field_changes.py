"""Field-level change summaries (carparam.runs.diff), fits in the report, and ``carparam diff`` as a command.

The vehicle snapshot is read from the reference car's real XML and mapping; an edit of one attribute
must come back as exactly that mapping key and XML path, with the values written in the file (converted
to SI by hand here).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from carparam.io.vehicle import read_vehicle
from carparam.runs.diff import changes_markdown, diff_fields, diff_parameters, format_diff, run_label, vehicle_snapshot
from carparam.runs.report import basis_term_unit, build_report_html

EDIT = ('<brake_pad friction="0.45"/>', '<brake_pad friction="0.50"/>')
FRICTION_PATH = "axle[@name='front']/brake_pad@friction"


def _snapshot(car):
    ovr = {"hybrid.motor_max_torque": 800.0}
    return vehicle_snapshot(read_vehicle(car / "vehicle.xml", car / "mappings" / "vehicle.toml", ovr), ovr)


@pytest.fixture
def car(repo_root, tmp_path):
    dst = tmp_path / "car"
    shutil.copytree(repo_root / "data" / "cars" / "f3-ref", dst, ignore=shutil.ignore_patterns("fmus"))
    return dst


def test_snapshot_names_mapping_key_xml_path_si_value_and_unit(car):
    snap = _snapshot(car)
    f = snap["front.brake_pad_friction"]
    assert f == {"path": FRICTION_PATH, "value": 0.45, "unit": "1"}
    # chassis/cog@x is written in mm in the XML: stored in m
    cog = snap["chassis.cog_x"]
    assert cog["path"] == "chassis/cog@x" and cog["unit"] == "m"
    text = (car / "vehicle.xml").read_text()
    assert snap["hybrid.motor_max_torque"] == {"path": "car.toml [vehicle_overrides]", "value": 800.0, "unit": "N.m"}
    json.dumps(snap)  # JSON-able (arrays as lists)
    assert isinstance(snap["engine.torque"]["value"], list)
    assert text.count(EDIT[0]) == 2


def test_one_xml_edit_gives_exactly_that_field(car):
    old = _snapshot(car)
    xml = car / "vehicle.xml"
    xml.write_text(xml.read_text().replace(*EDIT, 1))  # the first occurrence is the front axle
    new = _snapshot(car)
    (f,) = diff_fields({"vehicle_inputs": old}, {"vehicle_inputs": new})
    assert (f.key, f.path, f.old, f.new, f.unit) == ("front.brake_pad_friction", FRICTION_PATH, 0.45, 0.50, "1")
    assert f.relative_change == pytest.approx(0.05 / 0.45, rel=1e-12)
    assert diff_fields({"vehicle_inputs": old}, {"vehicle_inputs": old}) == []
    assert diff_fields({}, {"vehicle_inputs": new}) == []  # an old run without a snapshot: nothing claimed


def _doc(torque, friction, name, time):
    return {
        "car": "c",
        "code_version": "x",
        "inputs": {"vehicle_xml": f"sha-{friction}"},
        "run": {"name": name, "time": time},
        "vehicle_inputs": {"front.brake_pad_friction": {"path": FRICTION_PATH, "value": friction, "unit": "1"}},
        "stages": {
            "braking": {
                "max_brake_torque_front": {"value": torque, "unit": "N.m"},
                "noise": {"value": 1.0, "unit": "1"},
            }
        },
    }


def test_summary_names_previous_run_field_relative_change_and_hides_float_noise():
    a = _doc(3034.4544, 0.45, "brave-otter", "2026-12-15T02:00:00+00:00")
    b = _doc(3371.616, 0.50, "calm-lynx", "2026-12-15T09:00:00+00:00")
    b["stages"]["braking"]["noise"]["value"] = 1.0 + 1e-8  # 1e-6 %: solver noise, hidden by the default
    md = changes_markdown(a, b)
    assert "Previous run: **brave-otter (2026-12-15T02:00:00+00:00)**" in md
    assert f"| front.brake_pad_friction | `{FRICTION_PATH}` | 0.45 | 0.5 | 1 | +11.1 % |" in md
    assert "| braking.max_brake_torque_front | 3034.45 N.m | 3371.62 N.m | +11.1 % |" in md
    assert "noise" not in md
    assert [c.name for c in diff_parameters(a, b, rel_tol=1e-12)] == ["max_brake_torque_front", "noise"]
    assert run_label({}) == "unnamed run"
    html = build_report_html(b, previous=a)
    assert "brave-otter (2026-12-15T02:00:00+00:00)" in html and "+11.1 %" in html
    assert f"<code>{FRICTION_PATH}</code>" in html.replace("&#x27;", "'")


def test_basis_term_units_by_hand():
    assert basis_term_unit("1", "m/rad", {"z": "m"}) == "m/rad"
    assert basis_term_unit("z^2", "m/rad", {"z": "m"}) == "m/rad/m^2"
    assert basis_term_unit("dz*z_avg", "1", {"dz": "m", "z_avg": "m"}) == "1/m^2"
    assert basis_term_unit("z*steer^2", "N", {"z": "m", "steer": "rad"}) == "N/m/rad^2"
    with pytest.raises(ValueError, match="variable 'q' has no unit"):
        basis_term_unit("q", "1", {"z": "m"})


def test_report_shows_fit_coefficients_with_basis_terms_and_units():
    fit = {
        "value": [0.95, -1.8, 3.1],
        "unit": "m/rad",
        "basis": ["1", "z", "z^2"],
        "variables": {"z": "m"},
        "r2": 0.99,
        "source": "sweep",
        "description": "torsion bar motion ratio",
    }
    html = build_report_html(
        {
            "car": "c",
            "stages": {"suspension": {"front_torsion_bar": fit}},
            "artefacts": {"aero_training": {"figure:training_curve": {"path": "t.png"}}},
        }
    )
    assert '<code>front_torsion_bar[1]</code></td><td class="num">-1.8</td><td>m/rad/m</td>' in html
    assert '<code>front_torsion_bar[2]</code></td><td class="num">3.1</td><td>m/rad/m^2</td>' in html
    assert "coefficient of <code>z^2</code>" in html
    # a stage with artefacts only (the aero training curve) gets its section and figure
    assert 'id="stage-aero_training"' in html and 'src="t.png"' in html


def _write_runs(tmp_path):
    out = tmp_path / "out" / "c"
    (out / "history").mkdir(parents=True)
    a = _doc(3034.4544, 0.45, "brave-otter", "t0")
    b = _doc(3371.616, 0.50, "calm-lynx", "t1")
    (out / "history" / "brave-otter.json").write_text(json.dumps(a))
    (out / "history" / "calm-lynx.json").write_text(json.dumps(b))
    return out


def test_diff_command_exit_status_and_field_lines(tmp_path, capsys):
    from flows.diff import main

    out = _write_runs(tmp_path)
    root = str(tmp_path / "out")
    assert main(["brave-otter", "calm-lynx", "--out", root]) == 1
    text = capsys.readouterr().out
    assert text.startswith("old: brave-otter (t0)\nnew: calm-lynx (t1)\n")
    assert f"field front.brake_pad_friction ({FRICTION_PATH}): 0.45 1 -> 0.5 1 (+11.1 %)" in text
    assert main(["brave-otter", "brave-otter", "--out", root]) == 0
    assert main(["nobody", "calm-lynx", "--out", root]) == 2
    err = capsys.readouterr().err
    assert "run 'nobody' not found" in err and "c/brave-otter, c/calm-lynx" in err
    assert main(["brave-otter", "calm-lynx", "--out", root, "--threshold", "-1"]) == 2
    assert out.is_dir()


def test_diff_into_a_closed_pipe_exits_quietly(tmp_path, repo_root):
    _write_runs(tmp_path)
    # many lines, reader closes after the first: no BrokenPipeError traceback, status still 1
    cmd = (
        f"{sys.executable} -m flows.diff brave-otter calm-lynx --out {tmp_path / 'out'} --json | head -n 1; "
        "exit ${PIPESTATUS[0]}"
    )
    proc = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=60, cwd=repo_root)
    assert proc.stdout == "{\n"
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
    assert proc.returncode == 1


def test_format_diff_without_fields_is_unchanged_shape():
    assert format_diff([], []) == "no parameter changed"
