"""Static stage: the static FMU built from the reference XML, checked against hand calculations."""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from carparam.errors import StageError
from carparam.fmu.mapping import read_experiment_mapping
from carparam.fmu.simulate import simulate_fmu
from carparam.io.sources import make_resolver
from carparam.io.vehicle import read_vehicle
from carparam.stages.static import DEFAULTS, STATIC_SIGNALS, compute_static_parameters
from carparam.tyre import read_tir

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "data" / "cars" / "f3-ref"
G = 9.80665

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="needs gcc")


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    """A copy of the reference car folder with its static FMU built from the XML (refcar.build)."""
    from refcar.build import build_car_fmus

    folder = tmp_path_factory.mktemp("car") / "f3-ref"
    shutil.copytree(CAR, folder, ignore=shutil.ignore_patterns("fmus", "*.fmu"))
    built = build_car_fmus(folder, only=["static"])
    vehicle = read_vehicle(folder / "vehicle.xml", folder / "mappings" / "vehicle.toml")
    tyres = {a: read_tir(vehicle.resolve_path(vehicle[f"{a}.tyre_file"])) for a in ("front", "rear")}
    mapping = read_experiment_mapping(folder / "mappings" / "static.toml")
    resolve = make_resolver(vehicle, tyres, {}, mapping.path)
    return {
        "fmu": built["static"],
        "vehicle": vehicle,
        "tyres": tyres,
        "mapping": mapping,
        "start_values": mapping.start_values(resolve),
    }


def _run(car, **kw):
    m = car["mapping"]
    r = simulate_fmu(
        car["fmu"],
        start_values=car["start_values"],
        output=m.output_variables(STATIC_SIGNALS),
        start_time=m.start_time,
        stop_time=kw.pop("stop_time", m.stop_time),
        step_size=m.step_size,
    )
    signals = m.to_semantic(r, STATIC_SIGNALS)
    return {k: float(v[-1]) for k, v in signals.items() if k != "time"}


@pytest.fixture(scope="module")
def final(car):
    return _run(car)


@pytest.fixture(scope="module")
def result(final):
    return compute_static_parameters(final)


def _masses(v):
    """(mass, x, y, z) of every lumped mass of the car at design, from the XML values."""
    xf, yf, xr, yr = (
        v["front.wheel_centre_x"],
        v["front.wheel_centre_y"],
        v["rear.wheel_centre_x"],
        v["rear.wheel_centre_y"],
    )
    return [
        (v["chassis.mass"], v["chassis.cog_x"], v["chassis.cog_y"], v["chassis.cog_z"]),
        (v["driver.mass"], v["driver.cog_x"], v["driver.cog_y"], v["driver.cog_z"]),
        (v["ballast.mass"], v["ballast.cog_x"], v["ballast.cog_y"], v["ballast.cog_z"]),
        (v["front.unsprung_mass"], xf, -yf, None),
        (v["front.unsprung_mass"], xf, yf, None),
        (v["rear.unsprung_mass"], xr, -yr, None),
        (v["rear.unsprung_mass"], xr, yr, None),
    ]


def test_build_baked_in_the_xml_values(car):
    from fmpy import read_model_description

    starts = {
        v.name: float(v.start) for v in read_model_description(str(car["fmu"])).modelVariables if v.start is not None
    }
    v = car["vehicle"]
    assert starts["m_chassis"] == v["chassis.mass"]
    assert starts["chassis_cog_x"] == pytest.approx(v["chassis.cog_x"], abs=0)
    assert starts["f_k_spring"] == v["front.spring_rate"]
    assert starts["f_tyre_cz"] == car["tyres"]["front"].params["VERTICAL_STIFFNESS"]
    assert starts["r_tyre_fz0"] == car["tyres"]["rear"].params["FNOMIN"]


def test_masses(car, result):
    v = car["vehicle"]
    p = result.parameters
    total = (
        v["chassis.mass"]
        + v["driver.mass"]
        + v["ballast.mass"]
        + 2.0 * v["front.unsprung_mass"]
        + 2.0 * v["rear.unsprung_mass"]
    )
    assert p["total_mass"].value == pytest.approx(total, rel=1e-12)
    assert p["sprung_mass"].value == pytest.approx(v["chassis.mass"] + v["driver.mass"] + v["ballast.mass"], rel=1e-12)
    assert p["unsprung_mass_front"].value == v["front.unsprung_mass"]
    assert p["unsprung_mass_rear"].value == v["rear.unsprung_mass"]
    unsprung = 2.0 * (p["unsprung_mass_front"].value + p["unsprung_mass_rear"].value)
    assert p["sprung_mass"].value + unsprung == pytest.approx(p["total_mass"].value, rel=1e-12)
    assert p["total_mass"].unit == "kg"


def test_geometry_from_wheel_centres(car, result):
    v = car["vehicle"]
    p = result.parameters
    assert p["wheelbase"].value == pytest.approx(v["rear.wheel_centre_x"] - v["front.wheel_centre_x"], abs=1e-3)
    assert p["track_front"].value == pytest.approx(2.0 * v["front.wheel_centre_y"], abs=1e-3)
    assert p["track_rear"].value == pytest.approx(2.0 * v["rear.wheel_centre_y"], abs=1e-3)


def test_cog_x_is_mass_weighted_mean(car, result):
    v = car["vehicle"]
    ms = _masses(v)
    total = sum(m for m, *_ in ms)
    x_cg = sum(m * x for m, x, *_ in ms) / total
    y_cg = sum(m * y for m, _, y, _ in ms) / total
    assert result.parameters["cog_x"].value == pytest.approx(x_cg - v["front.wheel_centre_x"], abs=1e-3)
    assert result.parameters["cog_y"].value == pytest.approx(y_cg, abs=1e-3)
    # the car settles: the CoG is lower than at design, by less than the tyre + spring travel
    r0 = [car["tyres"][a].params["UNLOADED_RADIUS"] for a in ("front", "front", "rear", "rear")]
    z_design = (sum(m * z for m, _, _, z in ms[:3]) + sum(m * r for (m, *_), r in zip(ms[3:], r0))) / total
    assert z_design - 0.05 < result.parameters["cog_height"].value < z_design


def test_loads_balance_weight_and_moments(car, result):
    v = car["vehicle"]
    p = result.parameters
    m_total = p["total_mass"].value
    loads = 2.0 * (p["wheel_load_front"].value + p["wheel_load_rear"].value)
    assert loads == pytest.approx(m_total * G, rel=1e-3)
    assert result.metrics["load_balance_error"] == pytest.approx(loads / (m_total * G) - 1.0, abs=1e-12)
    wheelbase = v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]
    ms = _masses(v)
    a = sum(m * x for m, x, *_ in ms) / sum(m for m, *_ in ms) - v["front.wheel_centre_x"]
    assert p["weight_distribution_front"].value == pytest.approx((wheelbase - a) / wheelbase, rel=2e-3)
    assert p["wheel_load_front"].value * 2.0 / loads == pytest.approx(p["weight_distribution_front"].value, rel=1e-12)


def test_inertias_parallel_axis_by_hand(car, result):
    v = car["vehicle"]
    ms = _masses(v)
    total = sum(m for m, *_ in ms)
    x_cg = sum(m * x for m, x, *_ in ms) / total
    y_cg = sum(m * y for m, _, y, _ in ms) / total
    izz = v["chassis.izz"] + sum(m * ((x - x_cg) ** 2 + (y - y_cg) ** 2) for m, x, y, _ in ms)
    assert result.parameters["yaw_inertia"].value == pytest.approx(izz, rel=5e-3)
    sprung = ms[:3]
    msum = sum(m for m, *_ in sprung)
    xs, ys, zs = (sum(m * c[i] for m, *c in sprung) / msum for i in range(3))
    ixx = v["chassis.ixx"] + sum(m * ((y - ys) ** 2 + (z - zs) ** 2) for m, _, y, z in sprung)
    iyy = v["chassis.iyy"] + sum(m * ((x - xs) ** 2 + (z - zs) ** 2) for m, x, _, z in sprung)
    assert result.parameters["roll_inertia"].value == pytest.approx(ixx, rel=5e-3)
    assert result.parameters["pitch_inertia"].value == pytest.approx(iyy, rel=5e-3)


def test_loaded_and_rolling_radius_from_tir(car, final, result):
    p = result.parameters
    for axle, corners in (("front", ("fl", "fr")), ("rear", ("rl", "rr"))):
        tir = car["tyres"][axle].params
        r0, cz, fz0 = tir["UNLOADED_RADIUS"], tir["VERTICAL_STIFFNESS"], tir["FNOMIN"]
        for c in corners:
            fz = final[f"wheel_load_{c}"]
            assert final[f"wheel_centre_{c}_z"] == pytest.approx(r0 - fz / cz, abs=1e-4)
        fz = p[f"wheel_load_{axle}"].value
        loaded = r0 - fz / cz
        assert p[f"loaded_radius_{axle}"].value == pytest.approx(loaded, abs=1e-4)
        # MF-Tyre 5.2 effective rolling radius, by hand
        rho0 = fz0 / cz
        rho_d = (fz / cz) / rho0
        re = r0 - rho0 * (tir["DREFF"] * math.atan(tir["BREFF"] * rho_d) + tir["FREFF"] * rho_d)
        assert p[f"rolling_radius_{axle}"].value == pytest.approx(re, abs=1e-4)
        assert loaded < p[f"rolling_radius_{axle}"].value < r0


def test_settled_and_symmetric(final, result):
    assert result.metrics["settle_residual"] <= DEFAULTS["settle_tolerance_m_per_s"]
    assert final["wheel_load_fl"] == pytest.approx(final["wheel_load_fr"], rel=1e-6)
    assert final["wheel_load_rl"] == pytest.approx(final["wheel_load_rr"], rel=1e-6)
    assert 0.0 < result.parameters["ride_height_front"].value < 0.1


# --- errors ---------------------------------------------------------------------------------------


def test_not_settled_raises_stage_error(car):
    short = _run(car, stop_time=0.05)
    with pytest.raises(StageError, match=r"did not settle: largest DOF speed .* expected <= 0\.001"):
        compute_static_parameters(short)
    # a loose enough tolerance accepts the same state
    assert compute_static_parameters(short, settle_tolerance_m_per_s=10.0).parameters["total_mass"].value > 0


def test_missing_or_bad_signals_raise_stage_error(final):
    s = dict(final)
    del s["cog_x"], s["wheel_load_rr"]
    with pytest.raises(StageError, match=r"signals missing: cog_x, wheel_load_rr"):
        compute_static_parameters(s)
    with pytest.raises(StageError, match=r"non-finite values for yaw_inertia"):
        compute_static_parameters({**final, "yaw_inertia": np.nan})
    with pytest.raises(StageError, match=r"sprung .* kg \+ unsprung .* kg != total"):
        compute_static_parameters({**final, "total_mass": final["total_mass"] + 1.0})
    swapped = {
        **final,
        "wheel_centre_rl_x": final["wheel_centre_fl_x"] - 1.0,
        "wheel_centre_rr_x": final["wheel_centre_fr_x"] - 1.0,
    }
    with pytest.raises(StageError, match=r"wheelbase -?[0-9.]+ m from wheel centres; expected > 0"):
        compute_static_parameters(swapped)
