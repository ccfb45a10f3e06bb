"""``carparam check`` finds every input problem the run stops on, without running anything.

Every bad-input case of the flow tests (``tests/flows/test_bad_input.py``,
``tests/flows/test_strict_flow.py``) is applied to a copy of the reference car and given to
:func:`carparam.carfolder.check.check_car` only; the message the flow test expects from the run must be
among the check's problems. The cases that only a simulation or a fit can reveal are listed in
:data:`NEEDS_A_RUN` with the reason. Further cases: problems the run met that the check used to
pass (an empty ``[signals]``, two signals reading one FMU variable, a signal unit of another
dimension, a stage-result source that does not exist).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from carparam.carfolder.check import check_car
from tests.flows import test_bad_input, test_strict_flow

#: flow cases whose failure needs the FMU simulated or the fit run (not an input problem)
NEEDS_A_RUN = {
    "failed simulation": "the FMU refuses to initialise with the stiffness the mapping gives it",
    "tyre fit does not converge": "max_iter = 1 is a valid option; the fit's outcome needs the fit",
}


def _mapping_edit(name: str, old: str, new: str, *, regex: bool = False):
    def edit(car: Path):
        path = car / "mappings" / f"{name}.toml"
        text = path.read_text()
        new_text, n = (
            re.subn(old, new, text, count=1, flags=re.S) if regex else (text.replace(old, new, 1), old in text)
        )
        assert n, old
        path.write_text(new_text)

    return edit


EXTRA = {
    "empty [signals]": (
        _mapping_edit("static", r"\[signals\]\n.*?\n\[parameters\]", "[signals]\n\n[parameters]", regex=True),
        r"static\.toml: \[signals\] lacks 33 required signal\(s\) of experiment static: total_mass \[kg\], sprung_mass",
    ),
    "two signals read one FMU variable": (
        _mapping_edit("static", 'variable = "wc_fr_z"', 'variable = "wc_fl_z"'),
        r"static\.toml: \[signals\] wheel_centre_fl_z, wheel_centre_fr_z all read FMU variable 'wc_fl_z'",
    ),
    "signal unit of another dimension": (
        _mapping_edit("static", r'(total_mass = \{ variable = "[^"]+", unit = )"kg"', r'\1"mm"', regex=True),
        r"\[signals\] total_mass: unit 'mm' is a length; expected a mass",
    ),
    "stage-result source that does not exist": (
        _mapping_edit("acceleration", 'source = "static:total_mass"', 'source = "static:total_masss"'),
        r"total_masss",
    ),
    "unknown stage in a source": (
        _mapping_edit("acceleration", 'source = "static:wheelbase"', 'source = "statik:wheelbase"'),
        r"statik",
    ),
}

CASES = {
    **{f"bad_input: {k}": v for k, v in test_bad_input.CASES.items() if k not in NEEDS_A_RUN},
    **{f"strict_flow: {k}": v for k, v in test_strict_flow.CASES.items()},
    **{f"issue: {k}": v for k, v in EXTRA.items()},
}


@pytest.fixture(scope="module")
def registry():
    pytest.importorskip("prefect")
    from flows.full_car import STAGES, plan_stages

    return STAGES, plan_stages


@pytest.mark.parametrize("case", list(CASES))
def test_check_finds_what_the_run_stops_on(reference_car_built, registry, tmp_path, case):
    car = tmp_path / "f3-ref"
    shutil.copytree(reference_car_built, car)
    edit, message = CASES[case]
    edit(car)
    result = check_car(car, *registry)
    assert not result.ok, f"{case}: check found nothing"
    assert any(re.search(message, p) for p in result.problems), "\n".join(result.problems)


def test_coverage_count():
    """Every flow case is either covered above or needs a run, with its reason."""
    flow = {**test_bad_input.CASES, **test_strict_flow.CASES}
    covered = [k for k in flow if k not in NEEDS_A_RUN]
    assert set(NEEDS_A_RUN) <= set(flow)
    assert (len(covered), len(flow)) == (14, 16)


def test_a_variable_two_signals_read_is_recorded_once(tmp_path):
    """Two signals on one FMU variable: one output column, both signals read from it (no duplicate field)."""
    import numpy as np

    from carparam.fmu.mapping import read_experiment_mapping

    path = tmp_path / "m.toml"
    path.write_text('[signals]\na = { variable = "x", unit = "mm" }\nb = { variable = "x", unit = "m" }\n')
    mapping = read_experiment_mapping(path)
    assert mapping.output_variables() == ["x"]
    result = np.array([(0.0, 2.0)], dtype=[("time", float), ("x", float)])
    out = mapping.to_semantic(result)
    assert out["a"][0] == pytest.approx(0.002) and out["b"][0] == 2.0


def test_every_problem_of_a_mapping_file_at_once(tmp_path):
    from carparam.errors import InputFileError
    from carparam.fmu.mapping import read_experiment_mapping

    path = tmp_path / "m.toml"
    path.write_text(
        "[experiment]\nstop_tme = 3.0\n"
        '[signals]\na = { variable = "x", unit = "zorkmid" }\nb = { unit = "m" }\n'
        '[parameters]\nk = { source = "nokind" }\n'
    )
    with pytest.raises(InputFileError) as info:
        read_experiment_mapping(path)
    problems = info.value.problems
    assert len(problems) == 4, problems
    assert [
        re.search(p, "\n".join(problems)) is not None
        for p in ("stop_tme", "unknown unit 'zorkmid'", r"\[signals\] b = ", r"\[parameters\] k = ")
    ] == [True] * 4
