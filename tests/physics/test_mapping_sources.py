"""Mapping sources that name list elements and whole lists (``gear_ratios[1]``, ``gear_ratio[1..6]``)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from carparam.errors import InputFileError
from carparam.fmu.description import check_variables
from carparam.fmu.mapping import read_experiment_mapping
from carparam.fmu.simulate import simulate_fmu
from carparam.io.sources import make_resolver
from carparam.io.vehicle import read_vehicle

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "data" / "cars" / "f3-ref"
#: <drivetrain><gear_ratios> of data/cars/f3-ref/vehicle.xml, typed here from the file
XML_GEARS = [2.92, 2.17, 1.76, 1.49, 1.30, 1.16]


@pytest.fixture(scope="module")
def vehicle():
    return read_vehicle(CAR / "vehicle.xml", CAR / "mappings" / "vehicle.toml")


def _mapping(tmp_path, text, name="acc.toml"):
    p = tmp_path / name
    p.write_text(text)
    return read_experiment_mapping(p)


def test_list_element_sources_take_the_element_counting_from_one(tmp_path, vehicle):
    m = _mapping(
        tmp_path,
        """
[parameters]
first = { source = "vehicle:drivetrain.gear_ratios[1]" }
top = { source = "vehicle:drivetrain.gear_ratios[6]" }
fd = { source = "vehicle:drivetrain.final_drive" }
""",
    )
    sv = m.start_values(make_resolver(vehicle, mapping_path=m.path))
    assert sv == {"first": 2.92, "top": 1.16, "fd": 3.10}
    assert m.parameters["top"].source == "vehicle:drivetrain.gear_ratios[6]"


def test_a_whole_list_goes_onto_an_fmu_array_range(tmp_path, vehicle):
    m = _mapping(tmp_path, '[parameters]\n"gear_ratio[1..6]" = { source = "vehicle:drivetrain.gear_ratios" }\n')
    assert list(m.parameters) == [f"gear_ratio[{i}]" for i in range(1, 7)]
    sv = m.start_values(make_resolver(vehicle, mapping_path=m.path))
    assert sv == {f"gear_ratio[{i}]": g for i, g in enumerate(XML_GEARS, start=1)}


def test_a_range_may_start_anywhere_in_the_fmu_array(tmp_path, vehicle):
    m = _mapping(tmp_path, '[parameters]\n"gear_ratio[3..8]" = { source = "vehicle:drivetrain.gear_ratios" }\n')
    sv = m.start_values(make_resolver(vehicle))
    assert sv == {f"gear_ratio[{i}]": g for i, g in zip(range(3, 9), XML_GEARS)}


@pytest.mark.slow  # builds and runs the acceleration FMU (about 8 s)
@pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="needs gcc (refcar.build)")
def test_list_start_values_reach_the_real_acceleration_fmu(tmp_path):
    """An edited gear list (a car variant's override) arrives in the FMU's gear_ratio[k] parameters."""
    from refcar.build import build_car_fmus

    folder = tmp_path / "f3-ref"
    shutil.copytree(CAR, folder, ignore=shutil.ignore_patterns("fmus", "*.fmu"))
    fmu = build_car_fmus(folder, only=["acceleration"])["acceleration"]
    gears = [3.1, 2.3, 1.8, 1.5, 1.31, 1.17]
    vehicle = read_vehicle(
        folder / "vehicle.xml", folder / "mappings" / "vehicle.toml", {"drivetrain.gear_ratios": gears}
    )
    m = _mapping(
        tmp_path,
        """
[parameters]
"gear_ratio[1..6]" = { source = "vehicle:drivetrain.gear_ratios" }
fourth_again = { source = "vehicle:drivetrain.gear_ratios[4]" }
""",
    )
    sv = m.start_values(make_resolver(vehicle, mapping_path=m.path))
    fourth = sv.pop("fourth_again")
    names = list(sv)
    check_variables(fmu, names, mapping_file=m.path)  # every expanded name exists in the FMU
    r = simulate_fmu(
        fmu, start_values={**sv, "vehicle_speed_start": 35.0}, output=names, stop_time=0.01, step_size=0.001
    )
    assert [float(r[n][-1]) for n in names] == gears
    assert fourth == 1.5


def test_an_index_out_of_range_names_the_mapping_the_entry_the_index_and_the_length(tmp_path, vehicle):
    m = _mapping(tmp_path, '[parameters]\nseventh = { source = "vehicle:drivetrain.gear_ratios[7]" }\n')
    with pytest.raises(InputFileError) as exc:
        m.start_values(make_resolver(vehicle, mapping_path=m.path))
    msg = str(exc.value)
    assert msg.startswith(str(tmp_path / "acc.toml") + ":2: ")  # the file and the entry's line
    assert "[parameters] seventh = vehicle:drivetrain.gear_ratios[7]: index 7 out of range" in msg
    assert "has 6 elements (indices 1..6)" in msg


def test_a_range_longer_than_the_list_is_refused_not_partly_filled(tmp_path, vehicle):
    m = _mapping(tmp_path, '[parameters]\n"gear_ratio[1..8]" = { source = "vehicle:drivetrain.gear_ratios" }\n')
    with pytest.raises(
        InputFileError,
        match=r"acc\.toml:2: \[parameters\] gear_ratio\[1\.\.8\] = "
        r"vehicle:drivetrain\.gear_ratios: the list has 6 elements; "
        r"the FMU range takes 8",
    ):
        m.start_values(make_resolver(vehicle))


def test_a_list_where_one_number_is_expected_says_how_to_map_it(tmp_path, vehicle):
    m = _mapping(tmp_path, '[parameters]\ngear_ratio = { source = "vehicle:drivetrain.gear_ratios" }\n')
    with pytest.raises(
        InputFileError,
        match=r"is a list of 6 values; expected one number: map one element "
        r"\(vehicle:drivetrain\.gear_ratios\[1\]\) or .*\"gear_ratio\[1\.\.6\]\"",
    ):
        m.start_values(make_resolver(vehicle))


def test_an_index_on_a_number_is_refused(tmp_path, vehicle):
    m = _mapping(tmp_path, '[parameters]\nfd = { source = "vehicle:drivetrain.final_drive[1]" }\n')
    with pytest.raises(InputFileError, match=r"drivetrain\.final_drive is a single number; expected a list"):
        m.start_values(make_resolver(vehicle))


@pytest.mark.parametrize(
    "entry, match",
    [
        ('g = { source = "vehicle:drivetrain.gear_ratios[0]" }', r"index \[0\]; expected a whole number >= 1"),
        ('g = { source = "vehicle:drivetrain.gear_ratios[x]" }', r"index \[x\]; expected a whole number >= 1"),
        ('"g[3..1]" = { source = "vehicle:drivetrain.gear_ratios" }', r"range 3\.\.1; expected first <= last"),
        ('"g[1..k]" = { source = "vehicle:drivetrain.gear_ratios" }', r"range \[1\.\.k\]; expected \[first\.\.last\]"),
        ('"g[0..]" = { source = "vehicle:drivetrain.gear_ratios" }', r"range starts at 0; expected a first index >= 1"),
        ('"g[1..]" = { source = "vehicle:drivetrain.gear_ratios[2]" }', r"a range key takes a whole list"),
        ('m = { source = "Static:total_mass" }', r"source kind 'Static'; expected vehicle, .* or a stage name"),
        ('"g[1..2]" = { source = "vehicle:drivetrain.gear_ratios[1]" }', r"a range key takes a whole list"),
        ('"g[1..2]" = 1.5', r"a range key takes a whole list"),
        (
            '"g[1..2]" = { source = "vehicle:drivetrain.gear_ratios" }\n"g[2]" = { source = "value:1" }',
            r"g\[2\] set twice",
        ),
    ],
)
def test_malformed_index_and_range_entries_are_refused_when_read(tmp_path, entry, match):
    with pytest.raises(InputFileError, match=match):
        _mapping(tmp_path, f"[parameters]\n{entry}\n")


def test_a_list_option_can_be_indexed_too(tmp_path):
    m = _mapping(tmp_path, '[parameters]\nv2 = { source = "option:speeds_m_s[2]", unit = "km/h" }\n')
    sv = m.start_values(make_resolver(options={"speeds_m_s": [10.0, 20.0]}))
    assert sv["v2"] == pytest.approx(72.0, rel=1e-15)  # 20 m/s = 72 km/h
    assert np.asarray(make_resolver(options={"x": [1, 2]})("option", "x")).tolist() == [1.0, 2.0]


def test_an_open_range_takes_its_length_from_the_list(tmp_path, vehicle):
    """``gear_ratio[1..]`` and ``gear_ratio[1..n]``: as many FMU variables as the list has (6 here)."""
    for key in ("gear_ratio[1..]", "gear_ratio[1..n]"):
        m = _mapping(tmp_path, f'[parameters]\n"{key}" = {{ source = "vehicle:drivetrain.gear_ratios" }}\n')
        assert m.fmu_variables == ["gear_ratio[1]"]  # known before resolving: the first one
        sv = m.start_values(make_resolver(vehicle))
        assert sv == {f"gear_ratio[{i}]": g for i, g in enumerate(XML_GEARS, start=1)}
    m = _mapping(tmp_path, '[parameters]\n"up[3..]" = { source = "option:rpm", unit = "rpm" }\n')
    sv = m.start_values(make_resolver(options={"rpm": [100.0, 200.0]}))  # rad/s -> rpm: x 60 / 2 pi
    assert sv == pytest.approx({"up[3]": 100.0 * 60 / (2 * np.pi), "up[4]": 200.0 * 60 / (2 * np.pi)}, rel=1e-14)


def test_an_open_range_of_a_number_is_refused(tmp_path, vehicle):
    m = _mapping(tmp_path, '\n[parameters]\n"fd[1..]" = { source = "vehicle:drivetrain.final_drive" }\n')
    with pytest.raises(InputFileError, match=r"acc\.toml:3: .*is a single number; expected a list"):
        m.start_values(make_resolver(vehicle))


def test_an_open_range_longer_than_the_fmu_array_is_refused_by_the_fmu_check(tmp_path):
    """The reference acceleration FMU's gear_ratio has 8 elements: a list of 9 names gear_ratio[9]."""
    from carparam.errors import FmuError
    from carparam.fmu.description import check_variables

    fmu = CAR / "fmus" / "acceleration.fmu"
    if not fmu.is_file():
        pytest.skip("reference FMUs not built (python -m refcar.build)")
    m = _mapping(tmp_path, '[parameters]\n"gear_ratio[1..]" = { source = "option:g" }\n')
    sv = m.start_values(make_resolver(options={"g": [3.0, 2.5, 2.1, 1.8, 1.6, 1.4, 1.3, 1.2, 1.1]}))
    check_variables(fmu, m.fmu_variables)
    with pytest.raises(FmuError, match=r"1 mapped variable\(s\).*'gear_ratio\[9\]'"):
        check_variables(fmu, list(sv))
