"""Tests of the .tir reader (carparam.tyre.tir)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from carparam.errors import InputFileError
from carparam.tyre import effective_rolling_radius_m, loaded_radius_m, parse_tir, read_tir
from carparam.tyre.tir import MF52_DEFAULTS

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / ".." / "shared" / "tyre-samples"
REFERENCE = REPO / "data" / "cars" / "f3-ref" / "tyres"

# file -> (FNOMIN [N], LFZO, model kind) from ../shared/tyre-samples/SOURCES.md
MF52_SAMPLES = {
    "MagicFormula52_Parameters.tir": (9416.6, 1.0, "MF5.2"),
    "HMMWV_Pac02Tire.tir": (35000.0, 0.580904846, "PAC2002"),
    "UAZBUS_Pac02Tire.tir": (4000.0, 1.449275362, "PAC2002"),
    "mf_185_80R14.tir": (3800.0, 1.0, "PAC2002"),
    "pacejka_tir52.tir": (3000.0, 1.0, "MF5.2"),
}


def sample(name: str) -> Path:
    path = SAMPLES / name
    if not path.is_file():
        pytest.skip(f"shared tyre sample {name} not found in ../shared/tyre-samples (shared material absent)")
    return path


MINIMAL = """[MODEL]
FITTYP = 6
[VERTICAL]
FNOMIN = 4000
[DIMENSION]
UNLOADED_RADIUS = 0.3
"""


# ---------------------------------------------------------------------------- shared samples

@pytest.mark.shared
@pytest.mark.parametrize("name", sorted(MF52_SAMPLES))
def test_reads_every_mf52_sample(name):
    fnomin, lfzo, kind = MF52_SAMPLES[name]
    tyre = read_tir(sample(name))
    assert tyre.fittyp == 6
    assert tyre.model_kind == kind
    assert tyre.fnomin_n == pytest.approx(fnomin)
    assert tyre.params["LFZO"] == pytest.approx(lfzo)
    assert tyre.tyreside == "LEFT"
    assert tyre.source.endswith(name)
    # every coefficient of the force equations is present (from the file or a documented default)
    for key in MF52_DEFAULTS:
        assert np.isfinite(tyre.params[key]), key
    # the file's own values are not replaced by defaults
    assert "PKY1" not in tyre.defaulted and "PCX1" not in tyre.defaulted


@pytest.mark.shared
def test_sample_quirks():
    mf52 = read_tir(sample("MagicFormula52_Parameters.tir"))  # CRLF, [SHAPE] table rows
    assert mf52.tables["SHAPE"] == ((1.0, 0.0), (1.0, 0.4), (1.0, 0.9), (0.9, 1.0))
    assert mf52.params["PHX1"] == pytest.approx(8.731e-5)
    assert mf52.params["LONGVL"] == 15.0
    assert mf52.units["ANGLE"] == "radians"
    hmmwv = read_tir(sample("HMMWV_Pac02Tire.tir"))  # no [MDI_HEADER], IP / IP_NOM, tabs
    assert "MDI_HEADER" not in hmmwv.sections
    assert hmmwv.params["INFLPRES"] == 800000.0 and hmmwv.params["NOMPRES"] == 800000.0
    assert hmmwv.params["VERTICAL_STIFFNESS"] == 1e6
    assert hmmwv.strings["PROPERTY_FILE_FORMAT"] == "PAC2002"
    uaz = read_tir(sample("UAZBUS_Pac02Tire.tir"))
    assert uaz.params["REX1"] == pytest.approx(1.644, abs=1e-3)
    small = read_tir(sample("pacejka_tir52.tir"))
    assert small.params["ALPMAX"] == 0.2 and small.params["RBY1"] == 0.0


@pytest.mark.shared
def test_mf61_sample_refused():
    with pytest.raises(InputFileError, match=r"FITTYP = 61 is MF6\.1; expected 6 or 21") as info:
        read_tir(sample("MagicFormula61_Parameters.tir"))
    assert info.value.line == 14
    assert info.value.path.endswith("MagicFormula61_Parameters.tir")


def test_reference_tyres_read():
    for name, fnomin in (("front.tir", 1800.0), ("rear.tir", 2300.0)):
        tyre = read_tir(REFERENCE / name)
        assert tyre.fittyp == 6 and tyre.model_kind == "MF5.2"
        assert tyre.fnomin_n == fnomin
        assert 0.28 <= tyre.unloaded_radius_m <= 0.30
        assert 200e3 <= tyre.vertical_stiffness_n_per_m <= 300e3
        # every force coefficient is written in the file, none defaulted
        assert not [k for k in tyre.defaulted if k in MF52_DEFAULTS]


# ---------------------------------------------------------------------------- syntax

def test_comments_crlf_tabs_quotes_and_no_header():
    text = (
        "$ a comment line = with an equals sign\r\n"
        "! another comment\r\n"
        "[MODEL]\r\n"
        "PROPERTY_FILE_FORMAT\t=\t'PAC2002'   $ format = Adams\r\n"
        "TYRESIDE = \"right\"\r\n"
        "[VERTICAL]\r\n"
        "FNOMIN\t= 4000.0  $Nominal wheel load, FZ0 = FNOMIN\r\n"
        "vertical_stiffness = 2.5D+05\r\n"
        "[SHAPE]\r\n"
        "{radial width}\r\n"
        " 1.0\t0.0\r\n"
        " 0.9  1.0\r\n"
        "[LATERAL_COEFFICIENTS]\r\n"
        "PKY1 = -2.2E+01 $ stiffness = big\r\n"
    )
    tyre = parse_tir(text, source="x.tir")
    assert tyre.fittyp == 6 and tyre.model_kind == "PAC2002"
    assert tyre.params["FNOMIN"] == 4000.0
    assert tyre.params["VERTICAL_STIFFNESS"] == 250000.0  # Fortran D exponent, lower-case key
    assert tyre.params["PKY1"] == -22.0
    assert tyre.strings["PROPERTY_FILE_FORMAT"] == "PAC2002"
    assert tyre.tyreside == "RIGHT"
    assert tyre.tables["SHAPE"] == ((1.0, 0.0), (0.9, 1.0))
    assert tyre.sections["VERTICAL"] == ("FNOMIN", "VERTICAL_STIFFNESS")


def test_units_section_converts_to_si():
    text = """[UNITS]
LENGTH = 'mm'
FORCE = 'kN'
ANGLE = 'deg'
MASS = 'gram'
TIME = 'ms'
PRESSURE = 'kPa'
[MODEL]
FITTYP = 21
LONGVL = 16.7     $ mm/ms = m/s
[DIMENSION]
UNLOADED_RADIUS = 290
WIDTH = 250
[VERTICAL]
FNOMIN = 2.0
VERTICAL_STIFFNESS = 0.25   $ kN/mm
[SLIP_ANGLE_RANGE]
ALPMAX = 15
[OPERATING_CONDITIONS]
INFLPRES = 160
[INERTIA]
MASS = 9300
[LATERAL_COEFFICIENTS]
PKY1 = -20
PHY1 = 0.003
"""
    tyre = parse_tir(text, source="units.tir")
    p = tyre.params
    assert tyre.fittyp == 21
    assert p["UNLOADED_RADIUS"] == pytest.approx(0.29)
    assert p["WIDTH"] == pytest.approx(0.25)
    assert p["FNOMIN"] == pytest.approx(2000.0)
    assert p["VERTICAL_STIFFNESS"] == pytest.approx(250000.0)       # 0.25 kN/mm = 250 kN/m
    assert p["LONGVL"] == pytest.approx(16.7)                       # mm/ms = m/s
    assert p["ALPMAX"] == pytest.approx(15 * math.pi / 180)
    assert p["INFLPRES"] == pytest.approx(160e3) and p["IP"] == pytest.approx(160e3)
    assert p["MASS"] == pytest.approx(9.3)
    # Pacejka coefficients are dimensionless: never scaled
    assert p["PKY1"] == -20.0 and p["PHY1"] == 0.003


def test_defaults_for_missing_keys_are_recorded():
    tyre = parse_tir(MINIMAL, source="min.tir")
    assert tyre.params["LMUX"] == 1.0 and "LMUX" in tyre.defaulted
    assert tyre.params["RBX1"] == 20.0 and tyre.params["RBX2"] == 15.0 and "RBX1" in tyre.defaulted
    assert tyre.params["PKY1"] == -20.0 and tyre.params["RVY4"] == 20.0
    assert tyre.params["FZMAX"] == 10000.0 and tyre.params["CAMMAX"] == 0.175
    assert tyre.params["INFLPRES"] == 220000.0 and tyre.params["NOMPRES"] == 220000.0
    assert "FNOMIN" not in tyre.defaulted


# ---------------------------------------------------------------------------- bad input

def test_non_numeric_value_names_file_line_key(tmp_path):
    path = tmp_path / "bad.tir"
    path.write_text(MINIMAL + "[LONGITUDINAL_COEFFICIENTS]\nPCX1 = 1.6\nPKX1 = abc $ typo\n")
    with pytest.raises(InputFileError, match=r"bad\.tir:9: bad\.tir \[LONGITUDINAL_COEFFICIENTS\] "
                                             r"PKX1 = 'abc'; expected a number") as info:
        read_tir(path)
    assert info.value.line == 9


@pytest.mark.parametrize("value", ["0", "-3000"])
def test_fnomin_not_positive(value):
    text = MINIMAL.replace("FNOMIN = 4000", f"FNOMIN = {value}")
    with pytest.raises(InputFileError, match=rf"front\.tir \[VERTICAL\] FNOMIN = {value} N; expected > 0"):
        parse_tir(text, source="front.tir")


def test_fnomin_missing():
    with pytest.raises(InputFileError, match="FNOMIN is missing"):
        parse_tir(MINIMAL.replace("FNOMIN = 4000\n", ""), source="t.tir")


@pytest.mark.parametrize("fittyp, pattern", [
    ("61", r"FITTYP = 61 is MF6\.1"), ("62", r"FITTYP = 62 is MF6\.2"), ("5", r"FITTYP = 5 is not supported")])
def test_other_fittyp_refused(fittyp, pattern):
    with pytest.raises(InputFileError, match=pattern):
        parse_tir(MINIMAL.replace("FITTYP = 6", f"FITTYP = {fittyp}"), source="t.tir")


def test_unknown_unit_refused():
    with pytest.raises(InputFileError, match=r"\[UNITS\] LENGTH = 'furlong' is not a known unit"):
        parse_tir("[UNITS]\nLENGTH = 'furlong'\n" + MINIMAL, source="t.tir")


def test_missing_file():
    with pytest.raises(InputFileError, match="cannot read tyre property file"):
        read_tir(REPO / "does-not-exist.tir")


def test_missing_radius_is_a_clear_error():
    tyre = parse_tir(MINIMAL, source="t.tir")
    with pytest.raises(InputFileError, match="VERTICAL_STIFFNESS is missing"):
        tyre.vertical_stiffness_n_per_m


# ---------------------------------------------------------------------------- radii

def test_effective_rolling_radius_hand_computed():
    text = MINIMAL + "VERTICAL_STIFFNESS = 200000\nBREFF = 8.0\nDREFF = 0.3\nFREFF = 0.05\n"
    text = text.replace("[DIMENSION]\nUNLOADED_RADIUS = 0.3\n", "") + "[DIMENSION]\nUNLOADED_RADIUS = 0.3\n"
    tyre = parse_tir(text, source="t.tir")
    # Re = R0 - Fz0/Cz (DREFF atan(BREFF Fz/Fz0) + FREFF Fz/Fz0), Fz = 2000 N, Fz0 = 4000 N
    ratio = 2000.0 / 4000.0                      # 0.5
    bracket = 0.3 * math.atan(8.0 * ratio) + 0.05 * ratio   # 0.3 atan(4) + 0.025
    expected = 0.3 - (4000.0 / 200000.0) * bracket
    assert effective_rolling_radius_m(tyre, 2000.0) == pytest.approx(expected, rel=1e-12)
    assert loaded_radius_m(tyre, 2000.0) == pytest.approx(0.3 - 0.01)
    np.testing.assert_allclose(effective_rolling_radius_m(tyre, [2000.0, 2000.0]), [expected] * 2)


def test_effective_rolling_radius_fallback_without_breff():
    tyre = parse_tir(MINIMAL.replace("FNOMIN = 4000", "FNOMIN = 4000\nVERTICAL_STIFFNESS = 200000"),
                     source="t.tir")
    # R0 - Fz/Cz/3 = 0.3 - 3000/200000/3 = 0.3 - 0.005
    assert effective_rolling_radius_m(tyre, 3000.0) == pytest.approx(0.295)
