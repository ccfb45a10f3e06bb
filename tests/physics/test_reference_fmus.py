"""Every FMU of the reference cars, as `make` builds them (every kind), passes `fmpy validate` with no problem;
a reference experiment switched to another kind by its file name gives the same results."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.slow  # every FMU of the car, every kind (about 40 s each)
@pytest.mark.parametrize("car", ["f3-ref", "f3-ref-hybrid"])
def test_every_reference_fmu_validates_clean(repo_root, car):
    from fmpy.validation import validate_fmu

    from refcar.build import EXTRA_KINDS, build_car_fmus
    from refcar.fmubuild import kind_path

    built = build_car_fmus(repo_root / "data" / "cars" / car)
    expected = {"static", "acceleration"} | (
        {"suspension_front", "suspension_rear", "aero_map"} if car == "f3-ref" else set()
    )
    assert expected <= set(built)
    for name, path in built.items():
        for kind in EXTRA_KINDS:
            variant = kind_path(path, kind)
            assert variant.exists(), variant
            assert validate_fmu(str(variant)) == [], (name, kind)


@pytest.mark.parametrize(
    "experiment, outputs",
    [
        ("aero_map", ["Cx", "Czf", "Czr"]),
        ("suspension_front", ["mr_damper_left", "camber_left"]),
    ],
)
def test_sampled_model_exchange_equals_co_simulation(repo_root, experiment, outputs):
    """A model without continuous states runs in ME as a sampled model: the same numbers as CS."""
    from carparam.fmu.simulate import simulate_fmu
    from carparam.io.car import load_car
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


def _stage_inputs(repo_root, experiment, options=None):
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car
    from carparam.io.sources import make_resolver
    from carparam.tyre import read_tir
    from refcar.build import build_car_fmus

    car_dir = repo_root / "data" / "cars" / "f3-ref"
    build_car_fmus(car_dir, only=[experiment])
    car = load_car(car_dir)
    vehicle = car.read_vehicle()
    tyres = {a: read_tir(vehicle.resolve_path(vehicle[f"{a}.tyre_file"])) for a in ("front", "rear")}
    mapping = read_experiment_mapping(car.experiments[experiment]["mapping"])
    stages = _upstream_results(repo_root, vehicle) if experiment == "acceleration" else {}
    resolve = make_resolver(vehicle, tyres, options or {}, mapping.path, stages=stages)
    return car.experiments[experiment]["fmu"], mapping, mapping.start_values(resolve)


def _upstream_results(repo_root, vehicle):
    """The static and engine results the acceleration mapping reads (``static:total_mass``, ...):
    the static FMU's settled state through the static stage's formulas, the engine envelope's shifts."""
    from carparam.results import ParameterValue, StageResult
    from carparam.stages.engine import envelope_from_vehicle

    fmu, m, sv = _stage_inputs(repo_root, "static")
    engine = StageResult(
        "engine",
        {
            "engine_inertia": ParameterValue(float(vehicle["engine.inertia"]), "kg.m2"),
            "gear_ratios": ParameterValue([float(g) for g in vehicle["drivetrain.gear_ratios"]], "1"),
            "shift_engine_speed": ParameterValue(envelope_from_vehicle(vehicle).shift_engine_speed.tolist(), "rpm"),
        },
    )
    return {"static": _static_result(fmu, m, sv), "engine": engine}


def _static_result(path, m, sv):
    """The static stage's formulas on the settled state of the static FMU at ``path``."""
    from carparam.fmu.simulate import simulate_fmu
    from carparam.stages.static import STATIC_SIGNALS, compute_static_parameters

    r = simulate_fmu(
        path,
        start_values=sv,
        output=m.output_variables(STATIC_SIGNALS),
        start_time=m.start_time,
        stop_time=m.stop_time,
        step_size=m.step_size,
    )
    final = {k: float(v[-1]) for k, v in m.to_semantic(r, STATIC_SIGNALS).items() if k != "time"}
    return compute_static_parameters(final)


def test_static_stage_gives_the_same_parameters_on_every_kind(repo_root):
    from refcar.fmubuild import kind_path

    fmu, m, sv = _stage_inputs(repo_root, "static")

    def stage(path):
        return {k: p.value for k, p in _static_result(path, m, sv).parameters.items()}

    ref = stage(fmu)
    for kind in ("cs3", "me2", "me3"):
        got = stage(kind_path(fmu, kind))
        assert set(got) == set(ref)
        for k, v in ref.items():
            # CS 3.0: the same arithmetic, bit for bit; ME: CVode (rtol 1e-5) vs the CS semi-implicit Euler,
            # both settled to < 1 mm/s: 1e-4 relative (masses and inertias are exact in both)
            tol = 0.0 if kind == "cs3" else 1e-4 * max(abs(v), 1e-3)
            assert abs(got[k] - v) <= tol, (kind, k, got[k], v)


@pytest.mark.slow  # the acceleration stage on four FMU kinds (about 8 s)
def test_acceleration_stage_gives_the_same_curve_on_every_kind(repo_root):
    from carparam.fmu.simulate import simulate_fmu
    from carparam.stages.acceleration import (
        AccelerationOptions,
        acceleration_log_from_signals,
        extract_wheel_torque_curve,
    )
    from refcar.fmubuild import kind_path

    fmu, m, sv = _stage_inputs(repo_root, "acceleration", AccelerationOptions(start_speed_m_s=35.0).run_options())
    signals = [s for s in ("wheel_speed", "wheel_torque", "clutch", "gear") if s in m.signals or s != "gear"]

    def curve(path):
        r = simulate_fmu(
            path,
            start_values=sv,
            output=m.output_variables(signals),
            start_time=m.start_time,
            stop_time=m.stop_time,
            step_size=m.step_size,
        )
        log = acceleration_log_from_signals(m.to_semantic(r, signals), {s: s for s in ["time", *signals]})
        return extract_wheel_torque_curve(log)

    ref = curve(fmu)
    assert len(ref.wheel_speed) > 10
    for kind in ("cs3", "me2", "me3"):  # a sampled model in ME: the same steps as CS
        c = curve(kind_path(fmu, kind))
        np.testing.assert_allclose(c.wheel_speed, ref.wheel_speed, rtol=0, atol=1e-12 * np.max(ref.wheel_speed))
        np.testing.assert_allclose(c.wheel_torque, ref.wheel_torque, rtol=0, atol=1e-12 * np.max(ref.wheel_torque))


def test_car_toml_switches_an_experiment_to_another_kind_by_file_name(repo_root, tmp_path):
    import shutil

    from carparam.fmu.description import fmu_kind
    from carparam.fmu.simulate import simulate_fmu
    from carparam.io.car import load_car
    from refcar.build import build_car_fmus

    car = tmp_path / "f3-ref"
    shutil.copytree(repo_root / "data" / "cars" / "f3-ref", car, ignore=shutil.ignore_patterns("fmus", "*.fmu"))
    toml = car / "car.toml"
    text = toml.read_text()
    assert 'fmu = "fmus/static.fmu"' in text
    toml.write_text(text.replace('fmu = "fmus/static.fmu"', 'fmu = "fmus/static_me3.fmu"'))
    built = build_car_fmus(car, only=["static"], kinds=())
    assert built["static"] == car / "fmus" / "static_me3.fmu"
    assert load_car(car).experiments["static"]["fmu"] == built["static"]
    assert fmu_kind(built["static"]) == "me3"
    assert not (car / "fmus" / "static.fmu").exists()  # kinds=(): only the named one
    r = simulate_fmu(built["static"], output=["total_mass"])
    assert r["total_mass"][-1] > 500.0  # the car's own mass, baked in from its XML
