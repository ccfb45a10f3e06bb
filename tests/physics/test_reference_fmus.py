"""Every FMU of the reference cars, as `make` builds them, passes `fmpy validate` with no problem."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize("car", ["f3-ref", "f3-ref-hybrid"])
def test_every_reference_fmu_validates_clean(repo_root, car):
    from fmpy.validation import validate_fmu

    from refcar.build import build_car_fmus

    built = build_car_fmus(repo_root / "data" / "cars" / car)
    expected = {"static", "acceleration"} | ({"suspension_front", "suspension_rear", "aero_map"}
                                            if car == "f3-ref" else set())
    assert expected <= set(built)
    for name, path in built.items():
        assert validate_fmu(str(path)) == [], name
