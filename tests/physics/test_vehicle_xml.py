"""carparam.io.vehicle / xmlsafe: the vehicle XML through its mapping, in SI; bad files; other layouts."""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from carparam.errors import InputFileError, VehicleParameterError
from carparam.io.vehicle import PARAMETERS, read_vehicle, read_vehicle_mapping
from carparam.io.xmlsafe import parse_xml
from carparam.units import to_si

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "data" / "cars" / "f3-ref"
XML = CAR / "vehicle.xml"
MAPPING = CAR / "mappings" / "vehicle.toml"


@pytest.fixture(scope="module")
def ref():
    return read_vehicle(XML, MAPPING)


def _copy_with(tmp_path: Path, *edits: tuple[str, str]) -> Path:
    """A copy of the reference XML with regex edits (each must match exactly once)."""
    text = XML.read_text()
    for pattern, repl in edits:
        text, n = re.subn(pattern, repl, text, count=1, flags=re.S)
        assert n == 1, f"pattern {pattern!r} not found in the reference XML"
    out = tmp_path / "vehicle.xml"
    out.write_text(text)
    return out


def _line_of(path: Path, pattern: str) -> int:
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if re.search(pattern, line):
            return i
    raise AssertionError(pattern)


# --- the reference XML in SI -----------------------------------------------------------------------


def test_reference_values_in_si(ref):
    assert ref["chassis.mass"] == 497.0
    assert ref["chassis.cog_x"] == pytest.approx(1.720, abs=1e-15)  # 1720 mm
    assert ref["front.spring_rate"] == pytest.approx(130000.0, rel=1e-15)  # 130 N/mm
    assert ref["rear.spring_rate"] == pytest.approx(110000.0, rel=1e-15)  # 110 N/mm
    assert ref["front.damper_rate"] == pytest.approx(5000.0, rel=1e-15)  # 5 N.s/mm
    assert ref["front.static_camber"] == pytest.approx(-3.0 * math.pi / 180.0, rel=1e-15)
    assert ref["rear.static_camber"] == pytest.approx(-1.5 * math.pi / 180.0, rel=1e-15)
    assert ref["front.arb_rate"] == pytest.approx(40.0 * 180.0 / math.pi, rel=1e-15)  # 40 N.m/deg
    assert ref["front.arb_motion_ratio"] == 1.6
    assert ref["front.brake_piston_area"] == pytest.approx(4072e-6, rel=1e-15)  # 4072 mm2
    assert ref["front.brake_effective_radius"] == pytest.approx(0.115, rel=1e-15)
    assert ref["front.wheel_centre_y"] == pytest.approx(0.800, rel=1e-15)
    assert ref["rear.wheel_centre_x"] == pytest.approx(2.880, rel=1e-15)
    assert ref["front.tyre_file"] == "tyres/front.tir"
    assert ref.resolve_path(ref["front.tyre_file"]).is_file()
    assert len(ref.sha256) == 64


def test_engine_table_shape_and_rpm_conversion(ref):
    torque, speed, throttle = ref["engine.torque"], ref["engine.speed"], ref["engine.throttle"]
    assert torque.shape == (16, 5)
    assert speed.shape == (16,) and throttle.shape == (5,)
    # compare with the XML text read independently (rpm -> rad/s)
    text = XML.read_text()
    speed_text = re.search(r"<speed unit=\"rpm\">([^<]*)</speed>", text)
    assert speed_text is not None
    rpm = [float(x) for x in speed_text.group(1).split()]
    assert_allclose(speed, np.array(rpm) * 2.0 * math.pi / 60.0, rtol=1e-15)
    torque_text = re.search(r"<torque unit=\"N.m\">([^<]*)</torque>", text)
    assert torque_text is not None
    rows = torque_text.group(1).strip().splitlines()
    assert_allclose(torque[0], [float(x) for x in rows[0].split()], rtol=0)
    assert_allclose(torque[-1], [float(x) for x in rows[-1].split()], rtol=0)


def test_defaults_and_groups(ref, tmp_path):
    assert ref.get("no.such.param", 7) == 7
    with pytest.raises(VehicleParameterError, match=r"parameter 'no.such' is not available"):
        ref["no.such"]
    assert ref.group("aero").tag == "aero"
    with pytest.raises(VehicleParameterError, match=r"group 'wings' is not mapped"):
        ref.group("wings")
    # an optional parameter absent from the XML takes its default
    path = _copy_with(tmp_path, (r"\s*<heave_damper unit=\"N.s/mm\" rate=\"[^\"]*\"/>", ""))
    v = read_vehicle(path, MAPPING)
    assert v["front.heave_damper_rate"] == PARAMETERS["front.heave_damper_rate"].default == 0.0
    assert v["rear.heave_damper_rate"] == pytest.approx(2500.0)


# --- malformed and unsafe XML ----------------------------------------------------------------------


def test_malformed_xml_reports_line(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text(
        '<?xml version="1.0"?>\n<vehicle>\n  <chassis>\n    <mass unit="kg">497</mass>\n'
        '    <cog x="1" y="0" </cog>\n  </chassis>\n</vehicle>\n'
    )
    with pytest.raises(InputFileError, match=r"bad\.xml:5: malformed XML") as info:
        parse_xml(bad)
    assert info.value.line == 5
    bad.write_text("<vehicle>\n  <chassis>\n    <mass>1</masss>\n  </chassis>\n</vehicle>\n")
    with pytest.raises(InputFileError, match=r"bad\.xml:3: malformed XML: mismatched tag") as info:
        read_vehicle(bad, MAPPING)
    assert info.value.line == 3
    with pytest.raises(InputFileError, match=r"file not found"):
        parse_xml(tmp_path / "absent.xml")


BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
 <!ENTITY lol5 "&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;">
 <!ENTITY lol6 "&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;">
 <!ENTITY lol7 "&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;">
 <!ENTITY lol8 "&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;">
 <!ENTITY lol9 "&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;">
]>
<vehicle><chassis><mass unit="kg">&lol9;</mass></chassis></vehicle>
"""


@pytest.mark.parametrize(
    "text",
    [
        BILLION_LAUGHS,
        '<?xml version="1.0"?>\n<!DOCTYPE v [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>\n<vehicle>&xxe;</vehicle>\n',
        '<?xml version="1.0"?>\n<!DOCTYPE vehicle SYSTEM "http://example.invalid/vehicle.dtd">\n<vehicle/>\n',
    ],
    ids=["billion-laughs", "xxe", "external-dtd"],
)
def test_dtd_and_entities_are_refused(tmp_path, text):
    path = tmp_path / "evil.xml"
    path.write_text(text)
    t0 = time.perf_counter()
    with pytest.raises(InputFileError, match=r"evil\.xml:2: DTD or entity declaration found") as info:
        read_vehicle(path, MAPPING)
    assert time.perf_counter() - t0 < 1.0  # refused before any expansion
    assert info.value.line == 2


# --- bad values: every problem named, all at once ----------------------------------------------------


def test_required_parameter_missing_is_named(tmp_path):
    path = _copy_with(tmp_path, (r"(<driver>\s*)<mass unit=\"kg\">[^<]*</mass>", r"\1"))
    with pytest.raises(
        VehicleParameterError,
        match=r"required parameter driver\.mass missing: no element "
        r"'driver/mass'",
    ) as info:
        read_vehicle(path, MAPPING)
    assert len(info.value.problems) == 1
    path = _copy_with(tmp_path, (r"(<driver>.*?<cog unit=\"mm\") x=\"[^\"]*\"", r"\1"))
    with pytest.raises(VehicleParameterError, match=r"<cog> @x: driver\.cog_x has no value"):
        read_vehicle(path, MAPPING)


def test_wrong_unit_names_field_unit_and_dimension(tmp_path):
    path = _copy_with(tmp_path, (r"(<chassis>.*?)<cog unit=\"mm\"", r'\1<cog unit="kg"'))
    line = _line_of(path, r'<cog unit="kg"')
    with pytest.raises(VehicleParameterError) as info:
        read_vehicle(path, MAPPING)
    probs = info.value.problems
    assert len(probs) == 3  # x, y and z of the chassis CoG
    assert probs[0] == (
        f"vehicle.xml:{line} <cog> @x: chassis.cog_x given in 'kg', a mass; expected a length (e.g. 'm')"
    )
    assert any("chassis.cog_z given in 'kg'" in p for p in probs)
    path = _copy_with(tmp_path, (r"<mass unit=\"kg\">497", '<mass unit="zorkmid">497'))
    with pytest.raises(VehicleParameterError, match=r"chassis\.mass: unknown unit 'zorkmid'"):
        read_vehicle(path, MAPPING)


def test_out_of_range_and_not_numeric(tmp_path):
    path = _copy_with(tmp_path, (r"(<chassis>\s*<mass unit=\"kg\">)[^<]*(</mass>)", r"\g<1>-5.0\2"))
    line = _line_of(path, r"<mass unit=\"kg\">-5.0")
    with pytest.raises(
        VehicleParameterError,
        match=rf"vehicle\.xml:{line} <mass>: chassis\.mass = -5 kg \(SI\) out of physical range; "
        r"expected 1 \.\. 5000 kg",
    ):
        read_vehicle(path, MAPPING)
    path = _copy_with(tmp_path, (r"(<driver>\s*<mass unit=\"kg\">)[^<]*(</mass>)", r"\g<1>eighty\2"))
    with pytest.raises(VehicleParameterError, match=r"driver\.mass = 'eighty' is not numeric"):
        read_vehicle(path, MAPPING)
    path = _copy_with(tmp_path, (r"(<driver>\s*<mass unit=\"kg\">)[^<]*(</mass>)", r"\g<1>nan\2"))
    with pytest.raises(VehicleParameterError, match=r"driver\.mass contains NaN"):
        read_vehicle(path, MAPPING)
    # a value in range only after conversion: 130 N/mm is fine, 130 N/m would be too (>= 0); 2e4 N/mm is not
    path = _copy_with(
        tmp_path, (r"<corner_spring rate_unit=\"N/mm\" rate=\"[^\"]*\"", '<corner_spring rate_unit="N/mm" rate="20000"')
    )
    with pytest.raises(VehicleParameterError, match=r"front\.spring_rate = 2e\+07 N/m \(SI\) out of physical range"):
        read_vehicle(path, MAPPING)


def test_several_problems_reported_at_once(tmp_path):
    path = _copy_with(
        tmp_path,
        (r"(<chassis>\s*<mass unit=\"kg\">)[^<]*(</mass>)", r"\g<1>-5.0\2"),
        (r"(<driver>\s*)<mass unit=\"kg\">[^<]*</mass>", r"\1"),
        (r"<unsprung_mass unit=\"kg\">", '<unsprung_mass unit="mm">'),
    )
    with pytest.raises(VehicleParameterError, match=r"^.*vehicle\.xml: 3 problems:\n  - ") as info:
        read_vehicle(path, MAPPING)
    probs = info.value.problems
    assert len(probs) == 3
    assert "chassis.mass = -5 kg" in probs[0]
    assert "required parameter driver.mass missing" in probs[1]
    assert "front.unsprung_mass given in 'mm', a length; expected a mass" in probs[2]


def test_bad_vehicle_mapping(tmp_path):
    text = MAPPING.read_text()
    m = tmp_path / "map.toml"
    line = '"chassis.mass" = { path = "chassis/mass", unit = "kg" }\n'
    assert line in text
    m.write_text(text.replace(line, ""))
    bad = tmp_path / "map2.toml"
    bad.write_text(
        '[parameters]\n"chassis.masss" = { path = "chassis/mass" }\n'
        '"chassis.cog_x" = { path = "chassis/cog@x", unit = "kg" }\n'
    )
    with pytest.raises(VehicleParameterError) as info:
        read_vehicle_mapping(bad)
    probs = info.value.problems
    assert "[parameters] 'chassis.masss' is not a carparam parameter" in probs[0]
    assert "[parameters] chassis.cog_x: unit 'kg'" in probs[1] and "expected a length" in probs[1]
    assert any("'chassis.mass' not mapped; it is required" in p for p in probs)
    with pytest.raises(VehicleParameterError, match=r"'chassis\.mass' not mapped; it is required"):
        read_vehicle(XML, m)


def test_a_mapping_path_elementtree_cannot_parse_is_one_problem_naming_the_entry(tmp_path):
    """``chassis/[mass`` makes ElementTree raise TypeError (not SyntaxError) when the XML is read: the
    mapping names the entry and the path instead, for a parameter, a group and an ignore entry."""
    text = MAPPING.read_text()
    line = '"chassis.mass" = { path = "chassis/mass", unit = "kg" }\n'
    assert line in text and "[groups]\n" in text
    m = tmp_path / "map.toml"
    m.write_text(
        'ignore = ["chassis/(x"]\n'
        + text.replace(line, '"chassis.mass" = { path = "chassis/[mass", unit = "kg" }\n').replace(
            "[groups]\n", '[groups]\nbroken = "aero/[x"\n'
        )
    )
    with pytest.raises(VehicleParameterError) as info:
        read_vehicle_mapping(m)
    probs = info.value.problems
    assert any(
        p.startswith("[parameters] chassis.mass: path 'chassis/[mass' is not a valid element path") for p in probs
    )
    assert any(p.startswith("[groups] broken: path 'aero/[x' is not a valid element path") for p in probs)
    assert any(p.startswith("ignore entry 'chassis/(x' is not a valid element path") for p in probs), probs
    assert not any("not mapped; it is required" in p for p in probs)  # the bad entry is named, not "missing"


# --- another layout, another mapping, same values ---------------------------------------------------

# unit written for each SI unit in the alternative file (deliberately not the reference's units)
_ALT_UNITS = {
    "m": "cm",
    "kg": "g",
    "kg.m2": "kg.mm2",
    "N/m": "kN/m",
    "N.s/m": "N.s/m",
    "N.m/rad": "N.m/rad",
    "rad": "rad",
    "m2": "cm2",
    "rad/s": "rad/s",
    "N.m": "kN.m",
    "W": "kW",
    "J": "kJ",
    "m/s": "km/h",
    "s": "ms",
    "1": "1",
}


def _fmt(x: float) -> str:
    return repr(float(x))


def _write_alternative(ref, tmp_path: Path) -> tuple[Path, Path]:
    """A flat ``<param name=...>`` layout: units in the XML for every second entry, else in the mapping."""
    (tmp_path / "tyres").mkdir()
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<setup>", '  <meta team="test"/>', "  <parameters>"]
    mapping = ['ignore = ["meta"]             # carparam reads nothing from <meta>', "[parameters]"]
    for k, name in enumerate(n for n in ref.mapping.entries):
        p = PARAMETERS[name]
        value = ref[name]
        key = name.replace(".", "__")
        if p.kind == "text":
            lines.append(f'    <param name="{key}" text="{value}"/>')
            mapping.append(f'"{name}" = {{ path = "parameters/param[@name=\'{key}\']@text" }}')
            continue
        unit = _ALT_UNITS[p.unit]
        factor = to_si(1.0, unit)
        if p.kind == "scalar":
            body = _fmt(value / factor)
        elif p.kind == "list":
            body = " ".join(_fmt(x / factor) for x in value)
        else:
            body = "\n" + "\n".join("      " + ", ".join(_fmt(x / factor) for x in row) for row in value) + "\n    "
        if k % 2:
            lines.append(f'    <param name="{key}" unit="{unit}">{body}</param>')
            mapping.append(f'"{name}" = {{ path = "parameters/param[@name=\'{key}\']" }}')
        else:
            lines.append(f'    <param name="{key}">{body}</param>')
            mapping.append(f'"{name}" = {{ path = "parameters/param[@name=\'{key}\']", unit = "{unit}" }}')
    lines += ["  </parameters>", "</setup>"]
    xml = tmp_path / "setup.xml"
    xml.write_text("\n".join(lines) + "\n")
    mp = tmp_path / "setup_mapping.toml"
    mp.write_text("\n".join(mapping) + "\n")
    return xml, mp


def test_other_layout_through_other_mapping_gives_same_values(ref, tmp_path):
    xml, mp = _write_alternative(ref, tmp_path)
    alt = read_vehicle(xml, mp)
    assert set(alt.values) == set(ref.values)
    for name, value in ref.values.items():
        if isinstance(value, str):
            assert alt[name] == value, name
        else:
            assert_allclose(alt[name], value, rtol=1e-12, atol=1e-15, err_msg=name)
    # and the literal figures, read from a file that never states them in these units
    assert alt["front.spring_rate"] == pytest.approx(130000.0, rel=1e-12)
    assert alt["front.static_camber"] == pytest.approx(math.radians(-3.0), rel=1e-12)
    assert alt["chassis.mass"] == pytest.approx(497.0, rel=1e-12)
    assert alt["engine.torque"].shape == (16, 5)
    assert '<param name="front__spring_rate"' in xml.read_text()
    # without the ignore entry the <meta> element is unknown to the mapping: refused, naming its line
    mp.write_text(mp.read_text().replace('ignore = ["meta"]', ""))
    with pytest.raises(
        VehicleParameterError,
        match=r"setup\.xml:3 <meta>: element not known to the mapping "
        r"setup_mapping\.toml",
    ) as info:
        read_vehicle(xml, mp)
    assert len(info.value.problems) == 1
