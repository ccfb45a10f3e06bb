"""The README's own-car steps on a car in another XML layout with imperial units, up to a clean check.

``new-car`` from ``tests/resources/own_cars/imperial/racecar.xml`` and the reference car's static and
acceleration FMUs and tyres; every suggestion accepted as written (what a hurried user does); then
``check`` as many times as it takes. Measured: one check with problems (the hardpoints, which no
parameter reads: one message per subtree, with the ignore entry to write), one clean check; the
vehicle read through the scaffolded mapping equals the reference car's values.
"""

from __future__ import annotations

import numpy as np
import pytest

from carparam.check import check_car
from carparam.scaffold import CONFIRM, scaffold_car
from carparam.vehicle import read_vehicle
from tests.physics.test_suggestions import OWN, REF


@pytest.fixture(scope="module")
def registry():
    pytest.importorskip("prefect")
    from flows.full_car import STAGES, plan_stages

    return STAGES, plan_stages


def test_new_car_to_a_clean_check(reference_car_built, registry, tmp_path):
    ref = reference_car_built
    car = tmp_path / "my-car"
    scaffold_car(
        car,
        xml=OWN / "imperial" / "racecar.xml",
        fmus={"static": ref / "fmus" / "static.fmu", "acceleration": ref / "fmus" / "acceleration.fmu"},
        tyres={"front": ref / "tyres" / "front.tir", "rear": ref / "tyres" / "rear.tir"},
    )
    for f in [car / "car.toml", *(car / "mappings").glob("*.toml")]:  # accept every suggestion
        f.write_text("\n".join(ln.removeprefix(CONFIRM) for ln in f.read_text().splitlines()) + "\n")
    first = check_car(car, *registry)
    assert len(first.problems) == 2, first.summary()
    assert all("<Hardpoints>" in p and 'ignore = ["Axle/Hardpoints"]' in p for p in first.problems)
    mapping = car / "mappings" / "vehicle.toml"
    mapping.write_text('ignore = ["Axle/Hardpoints"]\n' + mapping.read_text())
    second = check_car(car, *registry)
    assert second.problems == [], second.summary()
    assert second.run == ["static", "braking", "tyre", "engine", "acceleration"]
    got = read_vehicle(car / "racecar.xml", mapping)
    want = read_vehicle(REF / "vehicle.xml", REF / "mappings" / "vehicle.toml")
    for name, value in want.values.items():
        if isinstance(value, str):
            assert got[name] == value, name
        else:
            np.testing.assert_allclose(got[name], value, rtol=1e-12, atol=1e-15, err_msg=name)
