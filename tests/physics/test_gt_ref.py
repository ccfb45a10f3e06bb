"""The GT-class reference car ``data/cars/gt-ref``: it loads, checks clean and its FMUs build.

No flow runs here (docs/reference-car.md has the measured consistency table): the figures asserted
are hand calculations from the vehicle XML and the car's own mapping values, compared with what the
build bakes into the FMUs.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from carparam.fmu.description import model_variables
from carparam.io.car import load_car

GT = Path(__file__).resolve().parents[2] / "data" / "cars" / "gt-ref"


@pytest.fixture(scope="module")
def gt_built(tmp_path_factory) -> Path:
    """A copy of gt-ref with every FMU built from its own files (FMI 2.0 co-simulation only).

    The checkout's FMUs (``make fmus``) come along: the builder keeps each whose fingerprint (model
    sources, generated sources, start values) is the copy's, rebuilds any other, and writes the
    copy's build records.
    """
    from refcar.build import build_car_fmus

    folder = tmp_path_factory.mktemp("gt") / "gt-ref"
    shutil.copytree(GT, folder, ignore=shutil.ignore_patterns("*.partial"))
    build_car_fmus(folder, kinds=None)
    return folder


def test_gt_ref_mass_properties_by_hand():
    """1300 kg with driver, 50/50 (design position), 2.65 m wheelbase, from the XML's parts."""
    v = load_car(GT).read_vehicle()
    parts = [(v[f"{p}.mass"], v[f"{p}.cog_x"]) for p in ("chassis", "driver", "ballast")]
    parts += [(2 * v["front.unsprung_mass"], v["front.wheel_centre_x"])]
    parts += [(2 * v["rear.unsprung_mass"], v["rear.wheel_centre_x"])]
    mass = sum(m for m, _ in parts)
    cog_x = sum(m * x for m, x in parts) / mass
    wheelbase = v["rear.wheel_centre_x"] - v["front.wheel_centre_x"]
    assert mass == pytest.approx(1014 + 80 + 20 + 2 * 45 + 2 * 48)
    assert mass == pytest.approx(1300.0)
    assert wheelbase == pytest.approx(2.65)
    assert 1.0 - cog_x / wheelbase == pytest.approx(0.50, abs=0.002)  # front share of the static load


def test_gt_ref_checks_clean_and_its_fmus_build(gt_built):
    from carparam.command import main

    assert main(["check", str(gt_built)]) == 0
    car = load_car(gt_built)
    for name, exp in car.experiments.items():
        assert Path(exp["fmu"]).is_file(), name
    # the acceleration FMU carries this car's own constant aero and clutch (its mapping's values),
    # not the F3-class defaults (cda 1.1 m2, clutch 700 N m)
    acc = model_variables(car.experiments["acceleration"]["fmu"])
    assert float(acc["cda"].start) == pytest.approx(0.859)
    assert float(acc["cla_front"].start) + float(acc["cla_rear"].start) == pytest.approx(0.993)
    assert float(acc["clutch_capacity"].start) == pytest.approx(1000.0)
    # its own gearbox: 6 gears, top gear 1.00 x 4.06; the rev limit is the map's last speed
    assert float(acc["n_gears"].start) == 6
    assert float(acc["final_drive"].start) == pytest.approx(4.06)
    assert float(acc["gear_ratio[6]"].start) == pytest.approx(1.00)
    assert float(acc["rev_limit_rpm"].start) == pytest.approx(7500.0)
    veh = model_variables(car.experiments["vehicle_dynamics"]["fmu"])
    assert float(veh["clutch_capacity"].start) == pytest.approx(1000.0)
    assert float(veh["sprung_mass"].start) == pytest.approx(1014 + 80 + 20)
    # top speed on the rev limiter in 6th below 250 km/h: 7500 rpm through 4.06 on the rear tyre's
    # unloaded radius (the loaded rolling radius is smaller still)
    rear_r0 = 0.355
    assert 7500.0 * 2 * math.pi / 60.0 / 4.06 * rear_r0 * 3.6 < 250.0


def test_gt_ref_aero_map_is_the_generators_and_low_downforce():
    """The shipped <aero> is refcar.aeromap's GT shape as written; at its optimum ClA 1.0 m2, 42 % front."""
    import numpy as np

    from carparam.aero import read_aero_map
    from refcar.aeromap import GT_SHAPE, make_reference_map, synthetic_coefficients

    shipped = read_aero_map(GT / "vehicle.xml")
    generated = make_reference_map(shape=GT_SHAPE)
    for name, table in generated.tables.items():
        np.testing.assert_array_equal(shipped.tables[name], table)
    c = synthetic_coefficients(0.030, 0.065, 0.0, 0.0, 0.0, shape=GT_SHAPE)
    cz = float(c["Czf"] + c["Czr"])
    assert cz == pytest.approx(1.0, rel=1e-6)  # the stall term is about e^-17 at 30 mm
    assert float(c["Czf"]) / cz == pytest.approx(0.42, abs=1e-3)
    assert float(c["Cx"]) == pytest.approx(0.78 + 0.08 * cz, rel=1e-9)
