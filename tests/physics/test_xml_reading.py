"""Quiet, exact vehicle-XML reading: one message per unknown subtree, ignore entries that must match,
nested [groups] paths."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from carparam.errors import VehicleParameterError
from carparam.io.vehicle import read_vehicle

CAR = Path(__file__).resolve().parents[2] / "data" / "cars" / "f3-ref"


def _car(tmp_path, xml_edits=(), mapping_edits=()):
    xml, mapping = (CAR / "vehicle.xml").read_text(), (CAR / "mappings" / "vehicle.toml").read_text()
    for a, b in xml_edits:
        xml, n = re.subn(a, b, xml, count=1, flags=re.S)
        assert n == 1, a
    for a, b in mapping_edits:
        mapping, n = re.subn(a, b, mapping, count=1, flags=re.S)
        assert n == 1, a
    (tmp_path / "vehicle.xml").write_text(xml)
    (tmp_path / "vehicle.toml").write_text(mapping)
    return tmp_path / "vehicle.xml", tmp_path / "vehicle.toml"


TELEMETRY = (
    "<telemetry>\n"
    + "".join(f'    <channel id="c{k}"><rate>100</rate></channel>\n' for k in range(25))
    + "  </telemetry>\n  <driver>"
)


def test_unknown_subtree_is_one_message_with_its_path_and_size(tmp_path):
    xml, mapping = _car(tmp_path, [(r"<driver>", TELEMETRY)])
    with pytest.raises(VehicleParameterError) as info:
        read_vehicle(xml, mapping)
    assert len(info.value.problems) == 1  # not one per element (51 of them)
    assert re.search(
        r"vehicle\.xml:17 <telemetry>: element not known to the mapping vehicle\.toml \(path 'telemetry', "
        r"a subtree of 51 elements, none read: .*ignore = \[\"telemetry\"\]",
        info.value.problems[0],
    ), info.value.problems[0]
    # listing it in ignore reads the rest
    xml, mapping = _car(tmp_path, [(r"<driver>", TELEMETRY)], [(r"\A", 'ignore = ["telemetry"]\n')])
    assert read_vehicle(xml, mapping)["chassis.mass"] == 497.0


def test_known_tag_in_an_unknown_place_points_at_the_mapped_one(tmp_path):
    xml, mapping = _car(tmp_path, [(r"<driver>", '<occupants><mass unit="kg">3</mass></occupants>\n  <driver>')])
    with pytest.raises(VehicleParameterError) as info:
        read_vehicle(xml, mapping)
    (problem,) = info.value.problems
    assert "<occupants>" in problem and "a subtree of 2 elements" in problem
    assert "closest: mass" not in problem  # never the element's own tag as a suggestion


def test_ignore_entry_matching_nothing_is_an_error_naming_the_closest_path(tmp_path):
    nested = "<occupants><seat>1</seat></occupants>"
    xml, mapping = _car(
        tmp_path,
        [(r"(<driver>)", r"\1" + nested)],
        [(r"\A", 'ignore = ["occupants", "telemetri"]\n')],
    )
    with pytest.raises(VehicleParameterError) as info:
        read_vehicle(xml, mapping)
    text = "\n".join(info.value.problems)
    # a bare nested name matches nothing (paths start at the root's children): named, with the path
    assert re.search(r"ignore entry 'occupants' matches no element of the XML .*closest: driver/occupants", text), text
    assert "ignore entry 'telemetri' matches no element" in text
    xml, mapping = _car(tmp_path, [(r"(<driver>)", r"\1" + nested)], [(r"\A", 'ignore = ["driver/occupants"]\n')])
    assert read_vehicle(xml, mapping)["driver.mass"] == 80.0


def test_nested_group_needs_no_ignore_of_its_parent(tmp_path):
    xml, mapping = _car(
        tmp_path,
        [(r"(<aero source=.*?</aero>)", r"<bodywork>\1</bodywork>")],
        [(r'aero = "aero"', 'aero = "bodywork/aero"')],
    )
    v = read_vehicle(xml, mapping)
    assert v.group("aero").tag == "aero"
