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
VERTICAL_STIFFNESS = 200000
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
    assert info.value.path is not None and info.value.path.endswith("MagicFormula61_Parameters.tir")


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
        'TYRESIDE = "right"\r\n'
        "[VERTICAL]\r\n"
        "FNOMIN\t= 4000.0  $Nominal wheel load, FZ0 = FNOMIN\r\n"
        "vertical_stiffness = 2.5D+05\r\n"
        "[SHAPE]\r\n"
        "{radial width}\r\n"
        " 1.0\t0.0\r\n"
        " 0.9  1.0\r\n"
        "[LATERAL_COEFFICIENTS]\r\n"
        "PKY1 = -2.2E+01 $ stiffness = big\r\n"
        "[DIMENSION]\r\nUNLOADED_RADIUS = 0.3\r\n"
    )
    tyre = parse_tir(text, source="x.tir", allow_defaults=True)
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
    tyre = parse_tir(text, source="units.tir", allow_defaults=True)
    p = tyre.params
    assert tyre.fittyp == 21
    assert p["UNLOADED_RADIUS"] == pytest.approx(0.29)
    assert p["WIDTH"] == pytest.approx(0.25)
    assert p["FNOMIN"] == pytest.approx(2000.0)
    assert p["VERTICAL_STIFFNESS"] == pytest.approx(250000.0)  # 0.25 kN/mm = 250 kN/m
    assert p["LONGVL"] == pytest.approx(16.7)  # mm/ms = m/s
    assert p["ALPMAX"] == pytest.approx(15 * math.pi / 180)
    assert p["INFLPRES"] == pytest.approx(160e3) and p["IP"] == pytest.approx(160e3)
    assert p["MASS"] == pytest.approx(9.3)
    # Pacejka coefficients are dimensionless: never scaled
    assert p["PKY1"] == -20.0 and p["PHY1"] == 0.003


def test_defaults_for_missing_keys_are_recorded():
    tyre = parse_tir(MINIMAL, source="min.tir", allow_defaults=True)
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
    with pytest.raises(
        InputFileError,
        match=r"bad\.tir:10: bad\.tir \[LONGITUDINAL_COEFFICIENTS\] "
        r"PKX1 = 'abc'; expected a number",
    ) as info:
        read_tir(path)
    assert info.value.line == 10


@pytest.mark.parametrize("value", ["0", "-3000"])
def test_fnomin_not_positive(value):
    text = MINIMAL.replace("FNOMIN = 4000", f"FNOMIN = {value}")
    with pytest.raises(InputFileError, match=rf"front\.tir \[VERTICAL\] FNOMIN = {value} N; expected > 0"):
        parse_tir(text, source="front.tir", allow_defaults=True)


def test_fnomin_missing():
    with pytest.raises(InputFileError, match="FNOMIN is missing"):
        parse_tir(MINIMAL.replace("FNOMIN = 4000\n", ""), source="t.tir")


@pytest.mark.parametrize(
    "fittyp, pattern",
    [("61", r"FITTYP = 61 is MF6\.1"), ("62", r"FITTYP = 62 is MF6\.2"), ("5", r"FITTYP = 5 is not supported")],
)
def test_other_fittyp_refused(fittyp, pattern):
    with pytest.raises(InputFileError, match=pattern):
        parse_tir(MINIMAL.replace("FITTYP = 6", f"FITTYP = {fittyp}"), source="t.tir", allow_defaults=True)


def test_unknown_unit_refused():
    with pytest.raises(InputFileError, match=r"\[UNITS\] LENGTH = 'zorkmid' is not a known unit"):
        parse_tir("[UNITS]\nLENGTH = 'zorkmid'\n" + MINIMAL, source="t.tir", allow_defaults=True)


def test_missing_file():
    with pytest.raises(InputFileError, match="cannot read tyre property file"):
        read_tir(REPO / "does-not-exist.tir")


def test_missing_stiffness_is_refused_even_with_defaults():
    # the stages use VERTICAL_STIFFNESS; it has no default, so allow_defaults cannot fill it
    with pytest.raises(
        InputFileError,
        match=r"lacks 1 required key\(s\): \[VERTICAL\] VERTICAL_STIFFNESS;.*"
        r"have no default",
    ):
        parse_tir(MINIMAL.replace("VERTICAL_STIFFNESS = 200000\n", ""), source="t.tir", allow_defaults=True)


# ---------------------------------------------------------------------------- radii


def test_effective_rolling_radius_hand_computed():
    text = MINIMAL + "BREFF = 8.0\nDREFF = 0.3\nFREFF = 0.05\n"
    text = text.replace("[DIMENSION]\nUNLOADED_RADIUS = 0.3\n", "") + "[DIMENSION]\nUNLOADED_RADIUS = 0.3\n"
    tyre = parse_tir(text, source="t.tir", allow_defaults=True)
    # Re = R0 - Fz0/Cz (DREFF atan(BREFF Fz/Fz0) + FREFF Fz/Fz0), Fz = 2000 N, Fz0 = 4000 N
    ratio = 2000.0 / 4000.0  # 0.5
    bracket = 0.3 * math.atan(8.0 * ratio) + 0.05 * ratio  # 0.3 atan(4) + 0.025
    expected = 0.3 - (4000.0 / 200000.0) * bracket
    assert effective_rolling_radius_m(tyre, 2000.0) == pytest.approx(expected, rel=1e-12)
    assert loaded_radius_m(tyre, 2000.0) == pytest.approx(0.3 - 0.01)
    np.testing.assert_allclose(effective_rolling_radius_m(tyre, [2000.0, 2000.0]), [expected] * 2)


def test_effective_rolling_radius_fallback_without_breff():
    tyre = parse_tir(MINIMAL, source="t.tir", allow_defaults=True)
    # R0 - Fz/Cz/3 = 0.3 - 3000/200000/3 = 0.3 - 0.005
    assert effective_rolling_radius_m(tyre, 3000.0) == pytest.approx(0.295)


# ---------------------------------------------------------------------------- completeness


def _truncated_front(tmp_path, marker="PEY1"):
    """The reference front.tir cut in the middle of [LATERAL_COEFFICIENTS], just before ``marker``."""
    text = (REFERENCE / "front.tir").read_text()
    cut = text.index(f"\n{marker} ") + 1
    path = tmp_path / "front.tir"
    path.write_text(text[:cut])
    return path


def test_truncated_file_refused_naming_section_and_keys(tmp_path):
    path = _truncated_front(tmp_path)
    with pytest.raises(InputFileError) as info:
        read_tir(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: front.tir (FITTYP 6, MF5.2) lacks ")
    # [LATERAL_COEFFICIENTS] from PEY1 on is gone (and every section after it)
    assert "[LATERAL_COEFFICIENTS] PEY1, PEY2, PEY3, PEY4, PKY1," in msg
    # written before the cut: not listed
    for kept in ("PCY1", "PDY1", "PDY3", "PCX1", "FZMAX"):
        assert f" {kept}," not in msg and f" {kept};" not in msg
    assert "[options.tyre] allow_tir_defaults" in msg  # the car.toml option that lets defaults in


def test_truncated_file_with_defaults_lists_them(tmp_path):
    path = _truncated_front(tmp_path)
    tyre = read_tir(path, allow_defaults=True)
    assert "PEY1" in tyre.defaulted and "RVY4" in tyre.defaulted
    assert tyre.params["RVY4"] == MF52_DEFAULTS["RVY4"] == 20.0
    assert "PDY1" not in tyre.defaulted  # read from the file
    assert tyre.defaulted_required[:4] == ("PEY1", "PEY2", "PEY3", "PEY4")
    assert not [k for k in tyre.defaulted_required if k.startswith("L")]  # scaling factors are not "required"
    full = read_tir(REFERENCE / "front.tir")
    assert tyre.params["PDY1"] == full.params["PDY1"] == 1.75


def test_only_named_defaults_are_allowed(tmp_path):
    path = _truncated_front(tmp_path, marker="RVY6")  # only RVY6 (the file's last lateral key) cut off
    text = path.read_text()
    assert "RVY5" in text and "\nRVY6" not in text
    with pytest.raises(InputFileError, match=r"lacks 1 required key\(s\): \[LATERAL_COEFFICIENTS\] RVY6;"):
        read_tir(path, allow_defaults=["PEY1"])
    tyre = read_tir(path, allow_defaults=["rvy6"])
    assert tyre.params["RVY6"] == 10.0 and "RVY6" in tyre.defaulted


@pytest.mark.parametrize(
    "edit, pattern",
    [
        (("LONGVL                   = 16.7", "LONGVL = -16.7"), r"\[MODEL\] LONGVL = -16\.7 m/s; expected > 0"),
        (("UNLOADED_RADIUS", "UNLOADED_RADIUS = 0 $"), r"\[DIMENSION\] UNLOADED_RADIUS = 0 m; expected > 0 m"),
        (
            ("VERTICAL_STIFFNESS       = 240000", "VERTICAL_STIFFNESS = -1"),
            r"\[VERTICAL\] VERTICAL_STIFFNESS = -1 N/m; expected > 0",
        ),
        (
            ("FZMAX                    = 6000", "FZMAX = 100"),
            r"\[VERTICAL_FORCE_RANGE\] FZMAX = 100 N; expected > FZMIN = 150 N",
        ),
        (("ALPMAX                   = 0.40", "ALPMAX = -0.5"), r"ALPMAX = -0\.5 rad; expected > ALPMIN = -0\.4 rad"),
    ],
)
def test_sign_and_range_checks(tmp_path, edit, pattern):
    text = (REFERENCE / "front.tir").read_text()
    old, new = edit
    assert old in text
    line = text[: text.index(old)].count("\n") + 1
    path = tmp_path / "front.tir"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(InputFileError, match=pattern) as info:
        read_tir(path)
    assert info.value.line == line


def test_several_range_problems_reported_at_once(tmp_path):
    text = (REFERENCE / "front.tir").read_text()
    text = text.replace("LONGVL                   = 16.7", "LONGVL = -1").replace(
        "FZMAX                    = 6000", "FZMAX = 10"
    )
    path = tmp_path / "front.tir"
    path.write_text(text)
    with pytest.raises(InputFileError, match=r"LONGVL = -1 m/s; expected > 0.*; .*FZMAX = 10 N; expected > FZMIN"):
        read_tir(path)


def test_binary_file_refused_without_echo(tmp_path):
    path = tmp_path / "front.tir"
    secret = b"root:x:0:0:SECRET-FIRST-LINE"
    path.write_bytes(secret + b"\x00\x01\x02" * 10)
    with pytest.raises(InputFileError, match="not a .tir text file") as info:
        read_tir(path)
    assert "SECRET" not in str(info.value)


# ---------------------------------------------------------------------------- operating range


def test_operating_range_inside_passes():
    from carparam.tyre.tir import check_operating_range

    tyre = read_tir(REFERENCE / "front.tir")  # FZMIN/FZMAX 150/6000 N, KPU +-1, ALP +-0.4, CAM +-0.105
    assert (
        check_operating_range(
            tyre,
            loads_n=[150.0, 6000.0],
            kappa_range=(-1.0, 1.0),
            alpha_range_rad=(-0.4, 0.4),
            inclination_rad=[-0.105, 0.105],
        )
        == ()
    )


def test_operating_range_load_above_fzmax_refused_or_warned():
    from carparam.tyre.tir import check_operating_range

    tyre = read_tir(REFERENCE / "front.tir")
    with pytest.raises(
        InputFileError,
        match=r"wheel load 6500 N used by the stage lies outside "
        r"\[FZMIN, FZMAX\] = \[150, 6000\] N",
    ):
        check_operating_range(tyre, loads_n=[1000.0, 6500.0])
    msgs = check_operating_range(
        tyre,
        loads_n=[100.0],
        kappa_range=(-0.3, 1.2),
        alpha_range_rad=(-0.5, 0.2),
        inclination_rad=[0.2, -0.2],
        policy="warn",
    )
    assert len(msgs) == 4
    assert "wheel load 100 N" in msgs[0] and "longitudinal slip 1.2" in msgs[1]
    assert "slip angle -0.5 rad" in msgs[2] and "inclination angle -0.2 rad" in msgs[3]
    with pytest.raises(InputFileError, match="tyre range policy = 'clip'"):
        check_operating_range(tyre, loads_n=[1000.0], policy="clip")


def test_tyre_stage_refuses_fzmax_below_the_loads_it_fits(tmp_path):
    """FZMAX below 1.4 x the static load: the stage stops before any (clipped) fit."""
    from carparam.stages.tyre import compute_tyre_parameters
    from carparam.tyre.fit import TyreFitOptions

    text = (REFERENCE / "front.tir").read_text().replace("FZMAX                    = 6000", "FZMAX = 1500")
    path = tmp_path / "front.tir"
    path.write_text(text)
    front = read_tir(path)
    rear = read_tir(REFERENCE / "rear.tir")
    with pytest.raises(InputFileError, match=r"front\.tir: wheel load 1680 N .* \[150, 1500\] N"):
        compute_tyre_parameters(
            front,
            rear,
            wheel_load_front_n=1200.0,
            wheel_load_rear_n=1800.0,
            camber_front_rad=-0.05,
            camber_rear_rad=-0.03,
            options=TyreFitOptions(),
        )
    with pytest.raises(ValueError, match="out_of_range = 'ignore'"):
        TyreFitOptions(out_of_range="ignore")


def test_tyre_stage_warn_policy_lists_the_out_of_range_load(tmp_path):
    """out_of_range = "warn": the fits run, and the clipped load is listed, not hidden."""
    from carparam.stages.tyre import compute_tyre_parameters
    from carparam.tyre.fit import TyreFitOptions

    text = (REFERENCE / "front.tir").read_text().replace("FZMAX                    = 6000", "FZMAX = 1500")
    path = tmp_path / "front.tir"
    path.write_text(text)
    result = compute_tyre_parameters(
        read_tir(path),
        read_tir(REFERENCE / "rear.tir"),
        wheel_load_front_n=1200.0,
        wheel_load_rear_n=1800.0,
        camber_front_rad=-0.05,
        camber_rear_rad=-0.03,
        options=TyreFitOptions(out_of_range="warn"),
    )
    assert len(result.notes) == 1
    assert "wheel load 1680 N" in result.notes[0] and "[150, 1500] N" in result.notes[0]
    assert result.value("fx_D_front") > 0
    # and in the tyre sheet: a count with the messages in the description
    p = result.parameters["tir_range_warnings_front"]
    assert p.value == 1.0 and "wheel load 1680 N" in p.description
    assert result.value("tir_range_warnings_rear") == 0.0
    d = result.parameters["tir_defaulted_coefficients_front"]
    assert (d.value, d.unit, d.description) == (
        0.0,
        "1",
        "required coefficients absent from front.tir and taken from MFeval defaults ([options.tyre] allow_tir_defaults): "
        "none",
    )


# ------------------------------------------------ [options.tyre] allow_tir_defaults


def test_allow_tir_defaults_option_validates_the_names():
    from carparam.stages.tyre import TyreOptions

    assert TyreOptions.from_table({}, stage="tyre").allow_tir_defaults is False
    assert TyreOptions.from_table({"allow_tir_defaults": ["rvy6"]}, stage="tyre").allow_tir_defaults == ("rvy6",)
    assert "allow_tir_defaults" not in vars(TyreOptions.from_table({}, stage="tyre").fit_options())
    with pytest.raises(InputFileError, match=r"allow_tir_defaults: 'RVY66' \(closest: RVY6.*not a coefficient"):
        TyreOptions.from_table({"allow_tir_defaults": ["RVY66"]}, stage="tyre", path="car.toml")
    with pytest.raises(InputFileError, match=r"\[options\.tyre\] allow_tir_defaults = 'yes'"):
        TyreOptions.from_table({"allow_tir_defaults": "yes"}, stage="tyre", path="car.toml")


def test_allow_tir_defaults_lets_named_defaults_through_and_lists_them(tmp_path):
    """A front .tir lacking PKY1: refused by default; with the option the stage runs, and the tyre sheet
    of the workbook and the run summary list PKY1 with the MFeval default used."""
    from carparam.io.workbook import read_workbook, write_outputs
    from carparam.stages.tyre import TyreOptions, compute_tyre_parameters
    from tasks.publish import _summary_markdown

    text = (REFERENCE / "front.tir").read_text()
    line = next(ln for ln in text.splitlines(keepends=True) if ln.startswith("PKY1 "))
    path = tmp_path / "front.tir"
    path.write_text(text.replace(line, ""))
    with pytest.raises(InputFileError, match=r"lacks 1 required key\(s\): \[LATERAL_COEFFICIENTS\] PKY1;"):
        read_tir(path, allow_defaults=TyreOptions().allow_tir_defaults)
    opts = TyreOptions.from_table({"allow_tir_defaults": ["PKY1"]}, stage="tyre")
    front = read_tir(path, allow_defaults=opts.allow_tir_defaults)
    full = read_tir(REFERENCE / "front.tir")
    default = MF52_DEFAULTS["PKY1"]
    assert front.params["PKY1"] == default and full.params["PKY1"] == -50.0 != default  # the default is used
    assert front.defaulted_required == ("PKY1",)
    listed = f"PKY1 = {default:g}"
    result = compute_tyre_parameters(
        front,
        read_tir(REFERENCE / "rear.tir", allow_defaults=opts.allow_tir_defaults),
        wheel_load_front_n=1200.0,
        wheel_load_rear_n=1800.0,
        camber_front_rad=-0.05,
        camber_rear_rad=-0.03,
        options=opts.fit_options(),
    )
    table = result.parameter_table()
    assert table["tir_defaulted_coefficients_front"]["value"] == 1.0
    assert table["tir_defaulted_coefficients_front"]["description"].endswith(f"allow_tir_defaults): {listed}")
    assert table["tir_defaulted_coefficients_rear"]["value"] == 0.0
    xlsx, _ = write_outputs(tmp_path / "out", car="c", inputs={}, stages={"tyre": table}, code_version="x")
    assert read_workbook(xlsx)["tyre"]["tir_defaulted_coefficients_front"] == (1.0, "1")
    from openpyxl import load_workbook

    rows = {r[0]: r for r in load_workbook(xlsx)["tyre"].iter_rows(values_only=True)}
    assert any(listed in str(c) for c in rows["tir_defaulted_coefficients_front"])  # the keys, in the sheet
    assert result.defaults_used == (f"tyre front: {table['tir_defaulted_coefficients_front']['description']}",)
    summary = _summary_markdown(
        "c", {"tyre": table}, defaulted={"front.heave_damper_rate": 0.0}, results=[{"result": result.to_json()}]
    )
    defaults = summary.split("## defaults used", 1)[1].split("##", 1)[0]
    assert "tyre front: " in defaults and listed in defaults and "tyre rear" not in defaults
    assert "`front.heave_damper_rate` absent, documented default 0.0 used" in defaults


def test_check_car_honours_allow_tir_defaults(tmp_path):
    import shutil

    from carparam.carfolder.check import check_car
    from flows.full_car import STAGES, plan_stages

    car = tmp_path / "f3-ref"
    shutil.copytree(REFERENCE.parent, car, ignore=shutil.ignore_patterns("fmus"))
    text = (car / "tyres" / "front.tir").read_text()
    (car / "tyres" / "front.tir").write_text(text[: text.index("\nRVY6 ") + 1])

    def tyre_problems():
        return [p for p in check_car(car, STAGES, plan_stages).problems if "front.tir" in p]

    assert len(tyre_problems()) == 1 and "RVY6" in tyre_problems()[0]
    toml = car / "car.toml"
    body = toml.read_text()
    assert "[options.tyre]" in body
    toml.write_text(body.replace("[options.tyre]", '[options.tyre]\nallow_tir_defaults = ["RVY6"]', 1))
    assert tyre_problems() == []
