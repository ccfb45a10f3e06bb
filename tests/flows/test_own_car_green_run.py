"""The own-car walkthrough end to end: ``new-car`` -> ``check`` -> ``run`` on the reference car in another
layout (imperial XML ``tests/resources/own_cars/imperial``, FMUs with Dymola-style variable names
``tests/resources/own_cars/dymola/fmu_renames.toml``, the reference tyres), done as a user does it:

1. ``carparam new-car`` with every experiment FMU; every suggestion accepted (each ``# confirm: `` prefix
   deleted);
2. ``carparam check``; each problem answered the way its message asks (an ``ignore`` entry, the FMU
   variable of a required signal the scaffold could not tell, a test-procedure value), then
   ``check`` again, until it is clean;
3. ``carparam run``.

Counted: checks with problems, clean checks, runs (goal: 1, 1, 1). The car is the reference car, so
its workbook must be the reference car's: every published number equals a reference run's within
1e-9 relative, but for :data:`EXPECTED_DIFFERENCES` (run settings the scaffold leaves at the FMU's
own defaults, each with its cause), and its consistency verdict and exit status are the reference
run's. The reference run is the session's ``reference_run`` (tests/flows/conftest.py, read by
test_model_real_workbook.py too); ``CARPARAM_REFERENCE_RUN=out/f3-ref`` takes an existing one instead.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
OWN = REPO / "tests" / "resources" / "own_cars"
RENAMES = OWN / "dymola" / "fmu_renames.toml"
EXPERIMENTS = ("static", "acceleration", "suspension_front", "suspension_rear", "aero_map", "vehicle_dynamics")
CONFIRM = "# confirm: "

#: published numbers that differ from the reference car's, (stage, key prefix) -> why: what the user
#: left as new-car wrote it where the reference car's files say otherwise
EXPECTED_DIFFERENCES: dict[tuple[str, str], str] = {
    ("acceleration", "standing_start_slip"): "the acceleration FMU's own stop_time (30 s, the scaffold's "
    "suggestion) runs past the reference mapping's 20 s: the traction curve comes out the same, "
    "but the standing start's last speed bin of the slip profile holds more samples (its mean speed "
    "69.6255 vs 69.6201 m/s; engine-limited, the slip target in both)",
    ("aero", "lap_"): "no logged lap: [experiments.aero_map] logged_lap is optional and new-car takes none",
    ("reference_lap", ""): "no driven lap: [options.reference_lap] track is optional and new-car names none",
    ("consistency", "lap_"): "no driven lap to compare (no track named)",
    ("consistency", "sector_time_"): "no driven lap to compare (no track named)",
    ("aero", "offgrid_lap_box_"): "no logged lap, so no off-grid check in the lap's box either",
    (
        "reference_manoeuvres",
        "gg_",
    ): "no g-g sweep: gg_speeds_kmh defaults to none; the reference car sets three speeds",
}


def _why(stage: str, key: str) -> str | None:
    return next((why for (s, k), why in EXPECTED_DIFFERENCES.items() if s == stage and key.startswith(k)), None)


def _cli(args: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=f"{REPO / 'src'}{os.pathsep}{REPO}")
    return subprocess.run(
        [sys.executable, "-m", "flows.cli", *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=1800
    )


def _accept_every_suggestion(car: Path) -> None:
    for f in [car / "car.toml", *(car / "mappings").glob("*.toml")]:
        f.write_text("\n".join(ln.removeprefix(CONFIRM) for ln in f.read_text().splitlines()) + "\n")


def _insert_after(path: Path, header: str, lines: list[str]) -> None:
    text = path.read_text()
    assert f"\n{header}\n" in text, (path, header)
    path.write_text(text.replace(f"\n{header}\n", f"\n{header}\n" + "".join(ln + "\n" for ln in lines), 1))


def _toml_value(value) -> str:
    return json.dumps(value)  # numbers and lists of numbers: JSON is TOML


def _answer(car: Path, reference: Path, problems: list[str]) -> None:
    """Do what each problem message asks, with what the user knows: their FMUs' names, their procedure."""
    renames = tomllib.loads(RENAMES.read_text())
    ref_options = tomllib.loads((reference / "car.toml").read_text())
    ignore: list[str] = []
    for problem in problems:
        if m := re.search(r'or list it in ignore: ignore = \["([^"]+)"\]', problem):
            ignore += [m[1]] if m[1] not in ignore else []
        elif m := re.search(
            r"\[(signals|inputs)\] lacks \d+ required \w+\(s\) of experiment (\w+): (.*?); expected", problem
        ):
            section, exp, names = m[1], m[2], re.findall(r"(\w+) \[", m[3])
            ref = tomllib.loads((reference / "mappings" / f"{exp}.toml").read_text())[section]
            entries = []
            for name in names:
                var = renames.get(exp, {}).get(ref[name]["variable"], ref[name]["variable"])
                entries.append(f"{name} = {{ variable = {json.dumps(var)}, unit = {json.dumps(ref[name]['unit'])} }}")
            _insert_after(car / "mappings" / f"{exp}.toml", f"[{section}]", entries)
        elif m := re.search(r"\[groups\] has no '(\w+)'", problem):
            _add_group(car, reference, m[1])
        elif m := re.search(r"\[options\.(\w+)\]: .* needs (\w+) \(", problem):
            value = ref_options["options"][m[1]][m[2]]
            _insert_after(car / "car.toml", f"[options.{m[1]}]", [f"{m[2]} = {_toml_value(value)}"])
        elif "[options.reference_manoeuvres]" in problem and " missing; expected a value" in problem:
            names = re.findall(r"\[options\.reference_manoeuvres\] (\w+) missing", problem)
            procedure = ref_options["options"]["reference_manoeuvres"]
            lines = [f"{n} = {_toml_value(procedure[n])}" for n in names]
            _insert_after(car / "car.toml", "[options.reference_manoeuvres]", lines)
        else:
            pytest.fail(f"a check problem the walkthrough has no answer for: {problem}")
    if ignore:
        mapping = car / "mappings" / "vehicle.toml"
        mapping.write_text(f"ignore = {json.dumps(ignore)}\n" + mapping.read_text())


def _add_group(car: Path, reference: Path, group: str) -> None:
    """The whole element a stage reads (the aero map) into the user's XML, and its ``[groups]`` entry.

    The imperial layout carries no aero map: the user adds the car's (the reference car's, as written
    in its vehicle.xml) at the end of their XML.
    """
    path = tomllib.loads((reference / "mappings" / "vehicle.toml").read_text())["groups"][group]
    text = (reference / "vehicle.xml").read_text()
    begin = text.index(f"<{path} ")
    end = text.index(f"</{path}>", begin) + len(f"</{path}>")
    xml = car / "racecar.xml"
    mine = xml.read_text()
    close = mine.rindex("</")
    xml.write_text(mine[:close] + "  " + text[begin:end] + "\n" + mine[close:])
    _insert_after(car / "mappings" / "vehicle.toml", "[groups]", [f"{group} = {json.dumps(path)}"])


def _published(path: Path) -> dict[tuple[str, str], object]:
    stages = json.loads(path.read_text())["stages"]
    return {(s, k): e.get("value") for s, entries in stages.items() for k, e in entries.items()}


def _differs(a, b, key: str = "") -> bool:
    """Beyond 1e-9 relative; a relative error (``*_rel_error``, a fraction that sits near 0 when the
    model agrees) beyond 1e-9 absolute: where an expected difference above reaches the model the times
    it compares still agree to 1e-12 relative, which a fraction of -7e-5 turns into 2e-9 of itself."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        scale = 1.0 if key.endswith("_rel_error") else max(abs(a), abs(b))
        return not (a == b or (math.isfinite(a) and abs(a - b) <= 1e-9 * scale))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) != len(b) or any(_differs(x, y, key) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() != b.keys() or any(_differs(a[k], b[k], key) for k in a)
    return a != b


def test_own_car_from_new_car_to_a_run(prefect_server, reference_car_built, reference_run, tmp_path):
    from carparam.carfolder.check import check_car
    from flows.full_car import STAGES, plan_stages
    from refcar.build import build_car_fmus, read_renames

    exported = build_car_fmus(
        reference_car_built, only=list(EXPERIMENTS), renames=read_renames(RENAMES), out_dir=tmp_path / "export"
    )
    start = time.monotonic()
    car, tyres = tmp_path / "my-car", reference_car_built / "tyres"
    args = ["new-car", str(car), "--xml", str(OWN / "imperial" / "racecar.xml")]
    args += [a for e in EXPERIMENTS for a in ("--fmu", f"{e}={exported[e]}")]
    args += ["--tir", f"front={tyres / 'front.tir'}", "--tir", f"rear={tyres / 'rear.tir'}"]
    res = _cli(args)
    assert res.returncode == 0, res.stderr
    _accept_every_suggestion(car)
    with_problems = clean = 0
    while with_problems < 3:
        res = _cli(["check", str(car)])
        if res.returncode == 0:
            clean += 1
            break
        with_problems += 1
        _answer(car, reference_car_built, [str(p) for p in check_car(car, STAGES, plan_stages).problems])
    run = _cli(["run", "--car", str(car), "--out", str(tmp_path / "out")])
    elapsed = time.monotonic() - start
    print(
        f"walkthrough: {with_problems} check(s) with problems, {clean} clean, 1 run, {elapsed:.0f} s to the run's end"
    )
    assert (with_problems, clean) == (1, 1), res.stderr[-3000:]

    assert (tmp_path / "out" / "my-car" / "parameters.json").exists(), (run.returncode, run.stderr[-3000:])
    got = json.loads((tmp_path / "out" / "my-car" / "parameters.json").read_text())
    want = json.loads((reference_run / "parameters.json").read_text())
    # the same verdict as the reference car's (docs/consistency.md: its checks)
    assert got["checks_failed"] == want["checks_failed"], run.stderr[-3000:]
    assert run.returncode == (3 if want["checks_failed"] else 0), run.stderr[-3000:]
    mine, theirs = (
        _published(tmp_path / "out" / "my-car" / "parameters.json"),
        _published(reference_run / "parameters.json"),
    )
    differ = sorted(k for k in theirs.keys() | mine.keys() if _differs(mine.get(k), theirs.get(k), k[1]))
    listing = "\n".join(
        f"{s}.{k}: {str(mine.get((s, k)))[:60]} vs reference {str(theirs.get((s, k)))[:60]} ({_why(s, k)})"
        for s, k in differ
    )
    print(listing)
    assert [k for k in differ if _why(*k) is None] == [], listing  # every other number within 1e-9
    assert {r for r in EXPECTED_DIFFERENCES if not any(_why(*k) == EXPECTED_DIFFERENCES[r] for k in differ)} == set()
