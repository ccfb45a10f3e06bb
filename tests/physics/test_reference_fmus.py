"""Every FMU of the reference cars, as `make` builds them (every kind), passes `fmpy validate` with no problem;
a reference experiment switched to another kind by its file name gives the same results."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.parametrize("car", ["f3-ref", "f3-ref-hybrid"])
def test_every_reference_fmu_validates_clean(repo_root, car):
    from fmpy.validation import validate_fmu

    from refcar.build import EXTRA_KINDS, build_car_fmus
    from refcar.fmubuild import kind_path

    built = build_car_fmus(repo_root / "data" / "cars" / car)
    expected = {"static", "acceleration"} | ({"suspension_front", "suspension_rear", "aero_map"}
                                            if car == "f3-ref" else set())
    assert expected <= set(built)
    for name, path in built.items():
        for kind in EXTRA_KINDS:
            variant = kind_path(path, kind)
            assert variant.exists(), variant
            assert validate_fmu(str(variant)) == [], (name, kind)


@pytest.mark.parametrize("experiment, outputs", [
    ("aero_map", ["Cx", "Czf", "Czr"]),
    ("suspension_front", ["mr_damper_left", "camber_left"]),
])
def test_sampled_model_exchange_equals_co_simulation(repo_root, experiment, outputs):
    """A model without continuous states runs in ME as a sampled model: the same numbers as CS."""
    from carparam.car import load_car
    from carparam.fmu import simulate_fmu
    from refcar.build import build_car_fmus
    from refcar.fmubuild import kind_path

    car_dir = repo_root / "data" / "cars" / "f3-ref"
    build_car_fmus(car_dir, only=[experiment])
    fmu = load_car(car_dir).experiments[experiment]["fmu"]
    ref = simulate_fmu(fmu, output=outputs)
    for kind in ("me2", "cs3", "me3"):
        r = simulate_fmu(kind_path(fmu, kind), output=outputs)
        assert len(r) == len(ref)
        for o in outputs:
            np.testing.assert_allclose(r[o], ref[o], rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(ref[o]))))
