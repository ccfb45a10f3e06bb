"""The consistency comparison against synthetic reference results with known errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose
from synthetic_car import synthetic_parameters

from carparam.comparison.manoeuvres import REFERENCE_KEYS, compare_with_reference, plot_consistency
from carparam.errors import InputFileError, StageError
from carparam.model import (
    DoubleTrackModel,
    ModelOptions,
    solve_acceleration,
    solve_braking,
    solve_max_lateral,
    top_speed,
)
from carparam.stages.consistency import ConsistencyOptions

SPEEDS = np.arange(60, 261, 20) / 3.6


@pytest.fixture(scope="module")
def car():
    return DoubleTrackModel(synthetic_parameters(), ModelOptions())


def own_reference(car, *, time_scale=1.0, distance_scale=1.0, ay_scale=1.0, top_kmh=None):
    """The model's own manoeuvres in the reference layout (optionally scaled: known errors; the
    standing start cut at ``top_kmh``: a slower car's reference)."""
    acc = solve_acceleration(car, end_speed_m_s=None if top_kmh is None else top_kmh / 3.6 + 1.0)
    if top_kmh is not None:  # the run cut where it reaches top_kmh (interpolated)
        keep, v_top = acc.speed_m_s < top_kmh / 3.6, top_kmh / 3.6

        def cut(values: np.ndarray) -> np.ndarray:
            return np.append(values[keep], np.interp(v_top, acc.speed_m_s, values))

        acc = dataclasses.replace(
            acc,
            speed_m_s=np.append(acc.speed_m_s[keep], v_top),
            time_s=cut(acc.time_s),
            distance_m=cut(acc.distance_m),
        )
    v_brake = 0.999 * top_speed(car) if top_kmh is None else top_kmh / 3.6
    brk = solve_braking(car, v_brake, 40 / 3.6, pressure_pa=9e6)
    lat = solve_max_lateral(car, SPEEDS, traction_limit=False)
    P = lambda v, u: {"value": v, "unit": u}  # noqa: E731
    return {
        "acceleration_time": P((acc.time_s * time_scale).tolist(), "s"),
        "acceleration_speed": P(acc.speed_m_s.tolist(), "m/s"),
        "acceleration_distance": P(acc.distance_m.tolist(), "m"),
        "braking_time": P(brk.time_s.tolist(), "s"),
        "braking_speed": P(brk.speed_m_s.tolist(), "m/s"),
        "braking_distance": P((brk.distance_m * distance_scale).tolist(), "m"),
        "braking_start_speed": P(v_brake, "m/s"),
        "braking_end_speed": P(40 / 3.6, "m/s"),
        "braking_pressure": P(9e6, "Pa"),
        "cornering_speed": P(SPEEDS.tolist(), "m/s"),
        "cornering_ay_max": P((lat.ay_max_m_s2 * ay_scale).tolist(), "m/s2"),
    }


def test_the_model_against_itself_has_no_error(car, tmp_path):
    res = compare_with_reference(car, own_reference(car))
    assert res.stage == "consistency"
    errs = {k: p.value for k, p in res.parameters.items() if k.endswith("_rel_error")}
    # top speed 318.0 km/h: 100, 200 and 300 km/h (the highest 10 km/h below 95 %), the trace, braking 300-50
    assert sorted(errs) == sorted(
        [f"accel_time_0_{v}_kmh_rel_error" for v in (100, 200, 300)]
        + ["accel_time_trace_rel_error", "braking_distance_300_50_kmh_rel_error"]
        + [f"ay_max_{round(v * 3.6)}_kmh_rel_error" for v in SPEEDS]
    )
    assert_allclose(list(errs.values()), 0.0, atol=1e-12)
    for g in ("acceleration", "acceleration_trace", "braking", "cornering"):
        assert res.parameters[f"max_rel_error_{g}"].value < 1e-12
    assert all(res.metrics["target_met"].values()) and res.metrics["skipped"] == {}
    figs = plot_consistency(res, tmp_path)
    assert sorted(figs) == ["acceleration_speed_time", "ay_max_speed", "braking_distance_speed"]
    assert all((tmp_path / f"{n}.png").stat().st_size > 1000 for n in figs)


def test_known_shifts_give_the_known_errors(car):
    res = compare_with_reference(car, own_reference(car, time_scale=1.05, distance_scale=0.9, ay_scale=1.02))
    p = res.parameters
    for kmh in (100, 200, 300):
        assert_allclose(p[f"accel_time_0_{kmh}_kmh_rel_error"].value, 1 / 1.05 - 1, rtol=1e-9)
        assert_allclose(
            p[f"accel_time_0_{kmh}_kmh_reference"].value, 1.05 * p[f"accel_time_0_{kmh}_kmh_model"].value, rtol=1e-9
        )
    # every time 5 % longer: the trace's largest relative difference is the same 1/1.05 - 1 at any speed
    assert_allclose(p["accel_time_trace_rel_error"].value, 1 / 1.05 - 1, rtol=1e-9)
    assert 20 / 3.6 <= p["accel_time_trace_reference"].extra["at_speed"] <= 0.95 * 318.1 / 3.6
    assert_allclose(p["braking_distance_300_50_kmh_rel_error"].value, 1 / 0.9 - 1, rtol=1e-9)
    assert_allclose(p["ay_max_140_kmh_rel_error"].value, 1 / 1.02 - 1, rtol=1e-9)
    assert_allclose(p["max_rel_error_cornering"].value, 1 - 1 / 1.02, rtol=1e-9)
    assert res.metrics["target_met"] == {
        "acceleration": False,
        "acceleration_trace": False,
        "braking": False,
        "cornering": True,
    }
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


def test_a_car_slower_than_the_default_speeds_skips_them_with_the_reason(car):
    """Top speed 90 km/h: 100 and 200 km/h skipped (said why); 80 km/h, braking 80-50 and the trace measured."""
    res = compare_with_reference(car, own_reference(car, top_kmh=90.0))
    p, skipped = res.parameters, res.metrics["skipped"]
    assert sorted(skipped) == ["accel_time_0_100_kmh", "accel_time_0_200_kmh"]
    assert (
        "the reference's top speed is 90.0 km/h; 100 km/h is above 95% of it (85.5 km/h)"
        == skipped["accel_time_0_100_kmh"]
    )
    assert p["accel_time_0_200_kmh_model"].value is None and p["accel_time_0_200_kmh_model"].extra["skipped"]
    assert any(n.startswith("accel_time_0_100_kmh skipped: ") for n in res.notes)
    assert_allclose(p["accel_time_0_80_kmh_rel_error"].value, 0.0, atol=1e-12)
    assert_allclose(p["braking_distance_80_50_kmh_rel_error"].value, 0.0, atol=1e-12)
    assert_allclose(p["accel_time_trace_rel_error"].value, 0.0, atol=1e-12)
    assert p["accel_time_trace_reference"].extra["speed_range"][1] == pytest.approx(85.5 / 3.6, rel=1e-3)
    assert all(res.metrics["target_met"].values())


def test_options_naming_a_speed_the_car_never_reaches_is_one_error(car):
    opts = ConsistencyOptions.from_table({"acceleration_speeds_kmh": [100.0, 330.0]}, stage="consistency")
    with pytest.raises(
        InputFileError,
        match=r"car.toml: \[options.consistency\] acceleration_speeds_kmh = \[100.0, 330.0\]: 330 km/h not "
        r"below the reference's top speed 318.0 km/h; expected speeds the car reaches",
    ):
        compare_with_reference(car, own_reference(car), options=opts, where="car.toml")
    opts = ConsistencyOptions.from_table({"braking_speeds_kmh": [330.0, 50.0]}, stage="consistency")
    with pytest.raises(InputFileError, match=r"\[options.consistency\] braking_speeds_kmh = \[330.0, 50.0\]"):
        compare_with_reference(car, own_reference(car), options=opts)


def test_options_set_the_metric_speeds(car):
    opts = ConsistencyOptions.from_table(
        {"acceleration_speeds_kmh": [150.0], "braking_speeds_kmh": [200.0, 80.0], "trace_speeds_kmh": [50.0, 250.0]},
        stage="consistency",
    )
    res = compare_with_reference(car, own_reference(car, time_scale=1.02), options=opts)
    p = res.parameters
    assert [k for k in p if k.startswith("accel_time_0_") and k.endswith("_rel_error")] == [
        "accel_time_0_150_kmh_rel_error"
    ]
    assert "braking_distance_200_80_kmh_reference" in p
    assert p["accel_time_trace_reference"].extra["speed_range"] == pytest.approx([50 / 3.6, 250 / 3.6])
    assert_allclose(p["accel_time_trace_rel_error"].value, 1 / 1.02 - 1, rtol=1e-9)


def test_a_cornering_speed_without_a_steady_reference_is_skipped_and_said_so(car):
    ref = own_reference(car)
    ref["cornering_skipped_speed"] = {"value": [300 / 3.6], "unit": "m/s"}
    ref["cornering_skipped_reason"] = {
        "value": ["cornering at 300 km/h: the speed controller could not hold"],
        "unit": "",
    }
    res = compare_with_reference(car, ref)
    why = res.metrics["skipped"]["ay_max_300_kmh"]
    assert (
        why
        == "the reference reached no steady cornering limit: cornering at 300 km/h: the speed controller could not hold"
    )
    assert res.parameters["ay_max_300_kmh_rel_error"].value is None
    assert res.parameters["ay_max_300_kmh_reference"].unit == "m/s2"
    assert any(n.startswith("ay_max_300_kmh skipped: the reference reached no steady") for n in res.notes)
    assert res.metrics["target_met"]["cornering"]
