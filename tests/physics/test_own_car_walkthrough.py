"""The README's own-car steps on a car in another XML layout with imperial units, up to a clean check.

``carparam new-car`` (the CLI, as the README writes it) from ``tests/resources/own_cars/imperial/racecar.xml`` and the reference car's static and
acceleration FMUs and tyres; every suggestion accepted as written (what a hurried user does); then
``check`` as many times as it takes. Measured: one check with problems (the hardpoints, which no
parameter reads: one message per subtree, with the ignore entry to write; the launch's slip target,
which the standing start needs), one clean check; the
vehicle read through the scaffolded mapping equals the reference car's values.
"""

from __future__ import annotations

import numpy as np
import pytest

from carparam.carfolder.check import check_car
from carparam.carfolder.scaffold import CONFIRM
from carparam.io.vehicle import HYBRID_DEPLOYMENT, read_vehicle
from tests.physics.test_suggestions import OWN, REF


@pytest.fixture(scope="module")
def registry():
    pytest.importorskip("prefect")
    from flows.full_car import STAGES, plan_stages

    return STAGES, plan_stages


def test_new_car_to_a_clean_check(reference_car_built, registry, tmp_path, capsys):
    from flows.cli import main

    ref = reference_car_built
    car = tmp_path / "my-car"
    rc = main(
        [
            "new-car",
            str(car),
            "--xml",
            str(OWN / "imperial" / "racecar.xml"),
            "--fmu",
            f"static={ref / 'fmus' / 'static.fmu'}",
            "--fmu",
            f"acceleration={ref / 'fmus' / 'acceleration.fmu'}",
            "--tir",
            f"front={ref / 'tyres' / 'front.tir'}",
            "--tir",
            f"rear={ref / 'tyres' / 'rear.tir'}",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    for f in [car / "car.toml", *(car / "mappings").glob("*.toml")]:  # accept every suggestion
        f.write_text("\n".join(ln.removeprefix(CONFIRM) for ln in f.read_text().splitlines()) + "\n")
    capsys.readouterr()
    assert main(["check", str(car)]) == 1
    err = capsys.readouterr().err
    assert "3 problem(s):" in err and err.count('ignore = ["Axle/Hardpoints"]') == 2, err
    assert "standing_start = true needs launch_slip_target" in err  # the FMU has the standing-start switch
    mapping = car / "mappings" / "vehicle.toml"
    mapping.write_text('ignore = ["Axle/Hardpoints"]\n' + mapping.read_text())
    toml = car / "car.toml"
    toml.write_text(
        toml.read_text().replace("[options.acceleration]\n", "[options.acceleration]\nlaunch_slip_target = 0.08\n")
    )
    assert main(["check", str(car)]) == 0
    out = capsys.readouterr().out
    assert "no problems found" in out and "stages that will run: static, braking, tyre, engine, acceleration" in out
    second = check_car(car, *registry)
    assert second.problems == []
    got = read_vehicle(car / "racecar.xml", mapping)
    want = read_vehicle(REF / "vehicle.xml", REF / "mappings" / "vehicle.toml")
    for name, value in want.values.items():
        if name in HYBRID_DEPLOYMENT:  # racecar.xml has no motor and no rule; the reference writes one (unused)
            assert name not in got.values, name
        elif isinstance(value, str):
            assert got[name] == value, name
        else:
            np.testing.assert_allclose(got[name], value, rtol=1e-12, atol=1e-15, err_msg=name)
