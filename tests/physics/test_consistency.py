"""The consistency comparison against synthetic reference results with known errors."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from synthetic_car import synthetic_parameters

from carparam.consistency import REFERENCE_KEYS, compare_with_reference, plot_consistency
from carparam.errors import StageError
from carparam.model import DoubleTrackModel, ModelOptions, solve_acceleration, solve_braking, solve_max_lateral

SPEEDS = np.arange(60, 261, 20) / 3.6


@pytest.fixture(scope="module")
def car():
    return DoubleTrackModel(synthetic_parameters(), ModelOptions())


def own_reference(car, *, time_scale=1.0, distance_scale=1.0, ay_scale=1.0):
    """The model's own manoeuvres in the reference layout (optionally scaled: known errors)."""
    acc = solve_acceleration(car)
    brk = solve_braking(car, 260 / 3.6, 40 / 3.6, pressure_pa=9e6)
    lat = solve_max_lateral(car, SPEEDS, traction_limit=False)
    P = lambda v, u: {"value": v, "unit": u}  # noqa: E731
    return {
        "acceleration_time": P((acc.time_s * time_scale).tolist(), "s"),
        "acceleration_speed": P(acc.speed_m_s.tolist(), "m/s"),
        "acceleration_distance": P(acc.distance_m.tolist(), "m"),
        "braking_time": P(brk.time_s.tolist(), "s"),
        "braking_speed": P(brk.speed_m_s.tolist(), "m/s"),
        "braking_distance": P((brk.distance_m * distance_scale).tolist(), "m"),
        "braking_start_speed": P(260 / 3.6, "m/s"),
        "braking_end_speed": P(40 / 3.6, "m/s"),
        "braking_pressure": P(9e6, "Pa"),
        "cornering_speed": P(SPEEDS.tolist(), "m/s"),
        "cornering_ay_max": P((lat.ay_max_m_s2 * ay_scale).tolist(), "m/s2"),
    }


def test_the_model_against_itself_has_no_error(car, tmp_path):
    res = compare_with_reference(car, own_reference(car))
    assert res.stage == "consistency"
    errs = {k: p.value for k, p in res.parameters.items() if k.endswith("_rel_error")}
    assert len(errs) == 3 + 1 + len(SPEEDS)
    assert_allclose(list(errs.values()), 0.0, atol=1e-12)
    for g in ("acceleration", "braking", "cornering"):
        assert res.parameters[f"max_rel_error_{g}"].value < 1e-12
    assert res.metrics["target_met"] == {"acceleration": True, "braking": True, "cornering": True}
    assert "ay_max_260_kmh_model" in res.parameters and "accel_time_0_250_kmh_reference" in res.parameters
    figs = plot_consistency(res, tmp_path)
    assert sorted(figs) == ["acceleration_speed_time", "ay_max_speed", "braking_distance_speed"]
    assert all((tmp_path / f"{n}.png").stat().st_size > 1000 for n in figs)


def test_known_shifts_give_the_known_errors(car):
    res = compare_with_reference(car, own_reference(car, time_scale=1.05, distance_scale=0.9, ay_scale=1.02))
    p = res.parameters
    for kmh in (100, 200, 250):
        assert_allclose(p[f"accel_time_0_{kmh}_kmh_rel_error"].value, 1 / 1.05 - 1, rtol=1e-9)
        assert_allclose(
            p[f"accel_time_0_{kmh}_kmh_reference"].value, 1.05 * p[f"accel_time_0_{kmh}_kmh_model"].value, rtol=1e-9
        )
    assert_allclose(p["braking_distance_250_50_kmh_rel_error"].value, 1 / 0.9 - 1, rtol=1e-9)
    assert_allclose(p["ay_max_140_kmh_rel_error"].value, 1 / 1.02 - 1, rtol=1e-9)
    assert_allclose(p["max_rel_error_cornering"].value, 1 - 1 / 1.02, rtol=1e-9)
    assert res.metrics["target_met"] == {"acceleration": False, "braking": False, "cornering": True}
    assert any("acceleration: largest relative error 4.76 % misses the 1 % target" in n for n in res.notes)


def test_missing_or_wrong_unit_reference_is_an_error(car):
    ref = own_reference(car)
    del ref["braking_pressure"]
    ref["cornering_ay_max"]["unit"] = "g"
    with pytest.raises(StageError, match=r"braking_pressure missing .*cornering_ay_max has unit 'g'; expected 'm/s2'"):
        compare_with_reference(car, ref)


def test_reference_keys_are_the_manoeuvre_contract():
    assert set(REFERENCE_KEYS) == {
        "acceleration_time",
        "acceleration_speed",
        "acceleration_distance",
        "braking_time",
        "braking_speed",
        "braking_distance",
        "braking_start_speed",
        "braking_end_speed",
        "braking_pressure",
        "cornering_speed",
        "cornering_ay_max",
    }
