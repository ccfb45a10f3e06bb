"""``carparam new-car`` suggestions measured on own-car layouts whose right mapping is known.

``tests/resources/own_cars/<layout>/racecar.xml`` hold the reference car's values in three other
layouts (imperial units and nesting with hardpoints and occupants; Dymola-style names in one flat
list; metric with other words), ``truth.toml`` the right mapping of each (checked here: it reads
the reference car's values back). ``dymola/static_variables.toml`` is a static FMU's outputs named
the Dymola way, each with the signal it is. Each suggestion counts as right or wrong (its first
candidate against the truth), confident or not; a parameter the layout has but gets no suggestion
is missing. The goal: no wrong suggestion marked confident.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from carparam.carfolder.scaffold import FmuVariable, suggest_fmu_variables, suggest_xml_paths
from carparam.io.vehicle import HYBRID_DEPLOYMENT, PARAMETERS, _split_attr, read_vehicle
from carparam.io.xmlsafe import parse_xml
from carparam.signals import EXPERIMENT_SIGNALS

REPO = Path(__file__).resolve().parents[2]
OWN = REPO / "tests" / "resources" / "own_cars"
REF = REPO / "data" / "cars" / "f3-ref"

#: measured: (right confident, right not confident, wrong confident, wrong not confident, missing)
MEASURED = {
    "imperial": (63, 0, 0, 0, 0),
    "dymola": (62, 3, 0, 0, 0),  # three wheel-centre coordinates: a hardpoint or ride-height point scores as high
    "nested": (63, 0, 0, 0, 1),  # powertrain.method as <Powertrain type=...>: no word in common
}


def _resolve(doc, path: str):
    el, attr = _split_attr(path)
    found = doc.root.findall(el) if el not in ("", ".") else [doc.root]
    return tuple((id(e), attr) for e in found)


def _tally(pairs) -> tuple[int, ...]:
    """(right confident, right not, wrong confident, wrong not, missing) of (truth, candidates, same)."""
    counts = [0, 0, 0, 0, 0]
    for truth, cands, same in pairs:
        if not cands:
            counts[4] += truth is not None
            continue
        right = truth is not None and same(cands[0].name, truth)
        counts[(0 if right else 2) + (0 if cands[0].confident else 1)] += 1
    return tuple(counts)


@pytest.fixture(scope="module")
def ref():
    return read_vehicle(REF / "vehicle.xml", REF / "mappings" / "vehicle.toml")


@pytest.mark.parametrize("layout", list(MEASURED))
def test_truth_mapping_reads_the_reference_values(ref, layout):
    v = read_vehicle(OWN / layout / "racecar.xml", OWN / layout / "truth.toml")
    for name, want in ref.values.items():
        if name in HYBRID_DEPLOYMENT:  # the layouts have no motor and no rule; the reference writes one (unused)
            assert name not in v.values, name
        elif isinstance(want, str):
            assert v[name] == want, name
        else:
            np.testing.assert_allclose(v[name], want, rtol=1e-12, atol=1e-15, err_msg=name)


@pytest.mark.parametrize("layout", list(MEASURED))
def test_xml_suggestions_no_wrong_one_confident(layout):
    xml = OWN / layout / "racecar.xml"
    truth = tomllib.loads((OWN / layout / "truth.toml").read_text())["parameters"]
    doc = parse_xml(xml)
    sugg = suggest_xml_paths(xml)

    def same(a, b):
        return _resolve(doc, a) == _resolve(doc, b)

    got = _tally((truth.get(n, {}).get("path"), sugg[n], same) for n in PARAMETERS)
    assert got[2] == 0, "a wrong suggestion marked confident"
    assert got == MEASURED[layout]


def test_dymola_static_fmu_suggestions():
    doc = tomllib.loads((OWN / "dymola" / "static_variables.toml").read_text())
    variables = [FmuVariable(v["name"], v["causality"], v["unit"], v["description"]) for v in doc["variables"]]
    truth = {v["signal"]: v["name"] for v in doc["variables"] if "signal" in v}
    sugg = suggest_fmu_variables(EXPERIMENT_SIGNALS["static"], variables)
    got = _tally((truth.get(name), cands, str.__eq__) for (_s, name), cands in sugg.items())
    # the loaded radius is not the rolling radius; the driver's CoG is not the vehicle's
    assert sugg[("signals", "rolling_radius_fl")][0].name == "tyreFL.rEff"
    assert sugg[("signals", "cog_x")][0].name == "vehicle.r_CM[1]"
    assert got == (33, 0, 0, 0, 0)


def test_low_confidence_is_left_unset_with_its_candidates(tmp_path):
    from carparam.carfolder.scaffold import CONFIRM, scaffold_car

    scaffold_car(tmp_path / "car", xml=OWN / "dymola" / "racecar.xml")
    text = (tmp_path / "car" / "mappings" / "vehicle.toml").read_text()
    block = text.split("# front.wheel_centre_x:")[1].split("\n# front.wheel_centre_y:")[0]
    assert "# low confidence (" in block and "scores as high" in block
    assert "#   Real[@name='wheelFL.r_0[1]']@value (line" in block
    assert CONFIRM not in block and '"front.wheel_centre_x" = { path = "?"' in block
    assert f'{CONFIRM}"chassis.mass" = {{ path = "Real[@name=\'chassis.m\']@value"' in text
    assert "confidence high: clear lead" in text


def test_one_xml_value_for_two_parameters_is_confident_for_neither(tmp_path):
    xml = tmp_path / "car.xml"
    xml.write_text('<car>\n  <mass unit="kg">80</mass>\n</car>\n')
    sugg = suggest_xml_paths(xml)
    for name in ("chassis.mass", "driver.mass"):
        best = sugg[name][0]
        assert best.name == "mass" and not best.confident, name
        assert "is also the best match of" in best.reason


def test_a_cog_outside_the_wheelbase_or_below_the_floor_is_implausible():
    from carparam.carfolder.scaffold import _plausible_place

    wheelbase = {"front.wheel_centre_x": 0.0, "rear.wheel_centre_x": 2.88}
    assert _plausible_place(PARAMETERS["driver.cog_x"], 1.3, wheelbase) == ""
    assert "outside the wheelbase [0, 2.88] m" in _plausible_place(PARAMETERS["driver.cog_x"], 3.5, wheelbase)
    assert "not above the floor" in _plausible_place(PARAMETERS["ballast.cog_z"], -0.02, wheelbase)
    assert _plausible_place(PARAMETERS["front.unsprung_mass"], 20.0, wheelbase) == ""


def test_the_scaffold_names_the_required_parameters_it_left_unset(tmp_path):
    from carparam.carfolder.scaffold import scaffold_car

    result = scaffold_car(tmp_path / "car", xml=OWN / "dymola" / "racecar.xml")
    (note,) = [n for n in result.notes if "left unset" in n]
    assert note.endswith("front.wheel_centre_x, rear.wheel_centre_x, rear.wheel_centre_y")
