"""carparam.units: engineering units through pint, checked against hand calculations.

Exact definitions used: 1 in = 0.0254 m, 1 ft = 0.3048 m, 1 lb = 0.45359237 kg, g0 = 9.80665 m/s2,
1 lbf = 1 lb x g0 = 4.4482216152605 N, 1 kgf = 9.80665 N, 1 mile = 1609.344 m, 1 bar = 1e5 Pa.
"""

from __future__ import annotations

import math
import re

import pytest

from carparam.errors import InputFileError, VehicleParameterError
from carparam.io.vehicle import read_vehicle
from carparam.tyre import parse_tir
from carparam.units import UNITS, UnitError, dimension, from_si, si_unit, to_si

LBF = 0.45359237 * 9.80665  # N

HAND = [
    ("lb", 0.45359237, "mass"),
    ("lbf", LBF, "force"),
    ("kgf", 9.80665, "force"),
    ("in", 0.0254, "length"),
    ("ft", 0.3048, "length"),
    ("psi", LBF / 0.0254**2, "pressure"),  # 6894.757... Pa
    ("bar", 1e5, "pressure"),
    ("mph", 1609.344 / 3600.0, "speed"),
    ("km/h", 1.0 / 3.6, "speed"),
    ("rpm", 2.0 * math.pi / 60.0, "angular speed"),
    ("deg", math.pi / 180.0, "angle"),
    ("lbf·ft", LBF * 0.3048, "torque or energy"),
    ("lbf.ft", LBF * 0.3048, "torque or energy"),
    ("lbf/in", LBF / 0.0254, "stiffness"),  # 175.1268... N/m
    ("kgf/mm", 9.80665 / 1e-3, "stiffness"),  # 9806.65 N/m
    ("kg.mm2", 1e-6, "inertia"),
    ("kg.mm^2", 1e-6, "inertia"),
    ("lb.in2", 0.45359237 * 0.0254**2, "inertia"),
    ("N.m/rad", 1.0, "torsional stiffness"),
    ("N.m/deg", 180.0 / math.pi, "torsional stiffness"),
    ("lbf.ft/deg", LBF * 0.3048 * 180.0 / math.pi, "torsional stiffness"),
    ("%", 0.01, "dimensionless"),
    ("N.s/mm", 1e3, "damping"),
    ("Nm", 1.0, "torque or energy"),
    ("m/s2", 1.0, "acceleration"),
]


@pytest.mark.parametrize("unit, factor, dim", HAND)
def test_conversion_equals_hand_calculation(unit, factor, dim):
    assert to_si(1.0, unit) == pytest.approx(factor, rel=1e-12)
    assert dimension(unit) == dim
    assert from_si(to_si(3.7, unit), unit) == pytest.approx(3.7, rel=1e-12)


def test_named_figures():
    assert to_si(1.0, "lbf/in") == pytest.approx(175.12683524647638, rel=1e-12)
    assert to_si(1.0, "kgf/mm") == pytest.approx(9806.65, rel=1e-12)
    assert si_unit("lbf/in") == "N/m" and si_unit("kg.mm2") == "kg.m2"


def test_every_listed_unit_has_its_dimension():
    for dim, (si, common) in UNITS.items():
        assert dimension(si) == dim
        assert [u for u in common if dimension(u) != dim] == []


def test_wrong_dimension_and_unknown_and_offset_units_refused():
    with pytest.raises(UnitError, match=r"unit 'kg' is a mass; expected a length \(e.g. 'm'\)"):
        to_si(1.0, "kg", expect="m")
    with pytest.raises(UnitError, match=r"unit 'deg' is an angle; expected a dimensionless"):
        to_si(1.0, "deg", expect="1")  # an angle is not a ratio
    with pytest.raises(UnitError, match="unit 'rpm' is an angular speed; expected a frequency"):
        to_si(1.0, "rpm", expect="Hz")
    with pytest.raises(UnitError, match="unknown unit 'zorkmid'"):
        to_si(1.0, "zorkmid")
    with pytest.raises(UnitError, match="offset"):
        to_si(1.0, "degC")


# ------------------------------------------------------------------ the .tir and the vehicle XML


TIR = """[UNITS]
LENGTH = 'inch'
FORCE = 'lbf'
PRESSURE = 'psi'
MASS = 'pound'
[MODEL]
FITTYP = 6
[DIMENSION]
UNLOADED_RADIUS = 12
[VERTICAL]
FNOMIN = 1000
VERTICAL_STIFFNESS = 1500
[OPERATING_CONDITIONS]
INFLPRES = 20
[INERTIA]
MASS = 20
"""


def test_tir_imperial_units():
    p = parse_tir(TIR, source="imperial.tir", allow_defaults=True).params
    assert p["UNLOADED_RADIUS"] == pytest.approx(12 * 0.0254, rel=1e-12)
    assert p["FNOMIN"] == pytest.approx(1000 * LBF, rel=1e-12)
    assert p["VERTICAL_STIFFNESS"] == pytest.approx(1500 * LBF / 0.0254, rel=1e-12)
    assert p["INFLPRES"] == pytest.approx(20 * LBF / 0.0254**2, rel=1e-12)
    assert p["MASS"] == pytest.approx(20 * 0.45359237, rel=1e-12)


def test_tir_unit_names_in_any_case():
    p = parse_tir(
        TIR.replace("'lbf'", "'kn'").replace("'inch'", "'MILLIMETER'"), source="t.tir", allow_defaults=True
    ).params
    assert p["FNOMIN"] == pytest.approx(1e6)  # kn as a force: kilonewton, not knot
    assert p["UNLOADED_RADIUS"] == pytest.approx(0.012)
    with pytest.raises(InputFileError, match=r"\[UNITS\] FORCE = 'mm' is not a known unit of force"):
        parse_tir(TIR.replace("'lbf'", "'mm'"), source="t.tir", allow_defaults=True)


def _car(tmp_path, xml_edits=(), mapping_edits=()):
    from pathlib import Path

    car = Path(__file__).resolve().parents[2] / "data" / "cars" / "f3-ref"
    xml, mapping = (car / "vehicle.xml").read_text(), (car / "mappings" / "vehicle.toml").read_text()
    for a, b in xml_edits:
        xml, n = re.subn(a, b, xml, count=1)
        assert n == 1, a
    for a, b in mapping_edits:
        mapping, n = re.subn(a, b, mapping, count=1)
        assert n == 1, a
    (tmp_path / "vehicle.xml").write_text(xml)
    (tmp_path / "vehicle.toml").write_text(mapping)
    return tmp_path / "vehicle.xml", tmp_path / "vehicle.toml"


def test_vehicle_xml_in_imperial_units(tmp_path):
    xml, mapping = _car(
        tmp_path,
        [
            (r'<mass unit="kg">497.0</mass>', '<mass unit="lb">1000</mass>'),
            (r'rate_unit="N/mm" rate="130"', 'rate_unit="lbf/in" rate="130"'),
        ],
    )
    v = read_vehicle(xml, mapping)
    assert v["chassis.mass"] == pytest.approx(453.59237, rel=1e-12)
    assert v["front.spring_rate"] == pytest.approx(130 * LBF / 0.0254, rel=1e-12)


def test_mapping_unit_is_a_fallback_unless_it_overrides(tmp_path):
    edit = [
        (
            r'"chassis.mass" = \{ path = "chassis/mass", unit = "kg" \}',
            '"chassis.mass" = { path = "chassis/mass", unit = "lb" }',
        )
    ]
    xml, mapping = _car(tmp_path, [], edit)
    assert read_vehicle(xml, mapping)["chassis.mass"] == 497.0  # the XML's unit="kg" wins
    edit = [
        (
            r'"chassis.mass" = \{ path = "chassis/mass", unit = "kg" \}',
            '"chassis.mass" = { path = "chassis/mass", unit = "lb", unit_override = true }',
        )
    ]
    xml, mapping = _car(tmp_path, [], edit)
    assert read_vehicle(xml, mapping)["chassis.mass"] == pytest.approx(497 * 0.45359237, rel=1e-12)


def test_wrong_dimension_names_parameter_unit_and_dimension(tmp_path):
    xml, mapping = _car(tmp_path, [(r'<mass unit="kg">497.0</mass>', '<mass unit="in">497.0</mass>')])
    with pytest.raises(
        VehicleParameterError, match=r"chassis.mass given in 'in', a length; expected a mass \(e.g. 'kg'\)"
    ):
        read_vehicle(xml, mapping)


def test_unit_override_needs_a_unit(tmp_path):
    edit = [
        (
            r'"chassis.mass" = \{ path = "chassis/mass", unit = "kg" \}',
            '"chassis.mass" = { path = "chassis/mass", unit_override = true }',
        )
    ]
    xml, mapping = _car(tmp_path, [], edit)
    with pytest.raises(VehicleParameterError, match=r"chassis.mass: unit_override = True; expected a unit"):
        read_vehicle(xml, mapping)
