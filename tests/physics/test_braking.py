"""Braking stage: the thesis formula M = 2 BB p A R mu per axle, by hand for the reference car."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from carparam.errors import InputFileError
from carparam.io.car import load_car
from carparam.io.vehicle import read_vehicle
from carparam.stages.braking import BrakeAxle, compute_braking_parameters
from carparam.units import to_si

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "data" / "cars" / "f3-ref"

FRONT = BrakeAxle(piston_area_m2=4072e-6, effective_radius_m=0.115, pad_friction=0.45)
REAR = BrakeAxle(piston_area_m2=2463e-6, effective_radius_m=0.110, pad_friction=0.45)


def test_reference_car_by_hand():
    # 120 bar, BB 0.6, figures of data/cars/f3-ref/vehicle.xml
    r = compute_braking_parameters(FRONT, REAR, max_pressure_pa=120e5, brake_bias_front=0.6)
    p = r.parameters
    # front: 2 * 0.6 * 1.2e7 Pa * 4.072e-3 m2 * 0.115 m * 0.45 = 3034.4544 N m
    # rear:  2 * 0.4 * 1.2e7 Pa * 2.463e-3 m2 * 0.110 m * 0.45 = 1170.4176 N m
    assert p["max_brake_torque_front"].value == pytest.approx(3034.4544, rel=1e-12)
    assert p["max_brake_torque_rear"].value == pytest.approx(1170.4176, rel=1e-12)
    assert p["max_brake_torque"].value == pytest.approx(4204.872, rel=1e-12)
    assert p["max_brake_torque_front"].unit == "N.m"
    assert p["brake_bias_front"].value == 0.6 and p["max_brake_pressure"].value == 120e5
    assert r.stage == "braking"
    # the front share of the torque is not BB when the axles' hardware differ
    share = p["max_brake_torque_front"].value / p["max_brake_torque"].value
    assert share == pytest.approx(3034.4544 / 4204.872, rel=1e-12) and not math.isclose(share, 0.6)


def test_reference_xml_and_car_options_give_the_hand_numbers():
    car = load_car(CAR)
    v = read_vehicle(car.vehicle_xml, car.vehicle_mapping)
    axles = {
        a: BrakeAxle(v[f"{a}.brake_piston_area"], v[f"{a}.brake_effective_radius"], v[f"{a}.brake_pad_friction"])
        for a in ("front", "rear")
    }
    assert axles["front"].piston_area_m2 == pytest.approx(FRONT.piston_area_m2, rel=1e-15)
    assert axles["rear"].effective_radius_m == pytest.approx(REAR.effective_radius_m, rel=1e-15)
    opts = car.stage_options("braking")
    assert opts["max_pressure_bar"] == 120.0 and opts["brake_bias_front"] == 0.6
    r = compute_braking_parameters(
        axles["front"],
        axles["rear"],
        max_pressure_pa=to_si(opts["max_pressure_bar"], "bar"),
        brake_bias_front=opts["brake_bias_front"],
    )
    assert r.parameters["max_brake_torque_front"].value == pytest.approx(3034.4544, rel=1e-12)
    assert r.parameters["max_brake_torque_rear"].value == pytest.approx(1170.4176, rel=1e-12)


def test_linear_in_pressure_and_bias():
    a = compute_braking_parameters(FRONT, REAR, max_pressure_pa=60e5, brake_bias_front=0.5).parameters
    b = compute_braking_parameters(FRONT, REAR, max_pressure_pa=120e5, brake_bias_front=0.5).parameters
    assert b["max_brake_torque_front"].value == pytest.approx(2.0 * a["max_brake_torque_front"].value, rel=1e-14)
    same = BrakeAxle(1e-3, 0.1, 0.5)
    c = compute_braking_parameters(same, same, max_pressure_pa=1e6, brake_bias_front=0.7).parameters
    assert c["max_brake_torque_front"].value / c["max_brake_torque"].value == pytest.approx(0.7, rel=1e-14)
    assert c["max_brake_torque"].value == pytest.approx(2.0 * 1e6 * 1e-3 * 0.1 * 0.5, rel=1e-14)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"brake_bias_front": 0.0}, r"brake_bias_front = 0\.0; expected 0 < BB < 1"),
        ({"brake_bias_front": 1.0}, r"brake_bias_front = 1\.0; expected 0 < BB < 1"),
        ({"brake_bias_front": 60.0}, r"brake_bias_front = 60\.0; expected 0 < BB < 1 \(front share"),
        ({"brake_bias_front": float("nan")}, r"brake_bias_front = nan"),
        ({"max_pressure_pa": 0.0}, r"max_pressure_pa = 0\.0; expected > 0"),
        ({"max_pressure_pa": -1e5}, r"max_pressure_pa = -100000\.0; expected > 0"),
        ({"max_pressure_pa": float("nan")}, r"max_pressure_pa = nan; expected > 0"),
    ],
)
def test_bad_options(kw, match):
    args = {"max_pressure_pa": 120e5, "brake_bias_front": 0.6, **kw}
    with pytest.raises(InputFileError, match=match):
        compute_braking_parameters(FRONT, REAR, **args)


@pytest.mark.parametrize(
    "front, rear, match",
    [
        (BrakeAxle(0.0, 0.115, 0.45), REAR, r"front piston_area_m2 = 0\.0; expected > 0"),
        (FRONT, BrakeAxle(2.463e-3, -0.11, 0.45), r"rear effective_radius_m = -0\.11; expected > 0"),
        (FRONT, BrakeAxle(2.463e-3, 0.11, 2.5), r"rear pad_friction = 2\.5; expected > 0 and <= 2\.0"),
    ],
)
def test_bad_hardware(front, rear, match):
    with pytest.raises(InputFileError, match=match):
        compute_braking_parameters(front, rear, max_pressure_pa=120e5, brake_bias_front=0.6)
