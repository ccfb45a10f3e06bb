"""Prefect tasks: one per stage, each a thin wrapper over ``carparam`` (caching, artefacts, UI).

Every task takes file records (``{"path", "sha256"}``), JSON-able options and the output folder,
and returns a small JSON-able dict::

    {"stage": ..., "parameters": {name: {"value", "unit", ...}}, "metrics": {...},
     "artefacts": {what: record}}

so results persist as JSON and downstream cache keys see only content hashes.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from prefect import task

from tasks.common import (STAGE_TASK_OPTIONS, check_option_keys, input_hashes, publish_figures, publish_table,
                          stage_code_version, store_figures)

__all__ = ["static_stage", "braking_stage", "tyre_stage", "engine_stage", "acceleration_stage",
           "STAGE_TASK_OPTIONS"]



@task(name="static", **STAGE_TASK_OPTIONS)
def static_stage(car_id: str, fmu: dict, fmu_mapping: dict, vehicle_xml: dict, vehicle_mapping: dict,
                 vehicle_overrides: dict, tyre_front: dict, tyre_rear: dict, options: dict, out_dir: str) -> dict:
    """Run the static-equilibrium FMU and derive mass, inertia and geometry."""
    import pandas as pd

    from carparam.artefacts import ArtefactStore
    from carparam.fmu import check_variables, read_experiment_mapping, simulate_fmu
    from carparam.results import ParameterValue
    from carparam.sources import make_resolver
    from carparam.static import STATIC_SIGNALS, compute_static_parameters, plot_settling
    from carparam.tyre import read_tir
    from carparam.vehicle import read_vehicle

    check_option_keys("static", options, ("settle_tolerance_m_per_s",))
    code = stage_code_version("static")
    inputs = input_hashes(fmu=fmu, fmu_mapping=fmu_mapping, vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping,
                          tyre_front=tyre_front, tyre_rear=tyre_rear)
    vehicle = read_vehicle(vehicle_xml["path"], vehicle_mapping["path"], vehicle_overrides)
    tyres = {"front": read_tir(tyre_front["path"]), "rear": read_tir(tyre_rear["path"])}
    mapping = read_experiment_mapping(fmu_mapping["path"])
    outputs = mapping.output_variables(STATIC_SIGNALS)
    check_variables(fmu["path"], outputs + list(mapping.parameters), mapping_file=mapping.path)
    resolve = make_resolver(vehicle, tyres, options, mapping.path)
    result = simulate_fmu(fmu["path"], start_values=mapping.start_values(resolve), output=outputs,
                          start_time=mapping.start_time, stop_time=mapping.stop_time, step_size=mapping.step_size)
    signals = mapping.to_semantic(result, STATIC_SIGNALS)
    final = {k: float(v[-1]) for k, v in signals.items()}
    stage = compute_static_parameters(final, settle_tolerance_m_per_s=options.get("settle_tolerance_m_per_s"),
                                      source=f"static experiment ({Path(fmu['path']).name})")
    params = stage.to_json()
    for axle in ("front", "rear"):  # passed through for the tyre stage
        params[f"static_camber_{axle}"] = ParameterValue(
            vehicle[f"{axle}.static_camber"], "rad", f"{axle} static camber", "vehicle XML").to_json()
    store = ArtefactStore(out_dir)
    artefacts = {
        "settling": store.write_table("static", "settling", pd.DataFrame(signals), inputs=inputs, code=code),
        # the stage's code version is part of the content, so a code edit reruns the dependants too
        "parameters": store.write_json("static", "parameters", {"stage": "static", "code_version": code,
                                                                "parameters": params}, inputs=inputs, code=code),
    }
    with tempfile.TemporaryDirectory() as tmp:
        plot_settling(signals, Path(tmp) / "settling.png")
        artefacts.update(store_figures(store, "static", Path(tmp), inputs, code))
    publish_table(car_id, "static", params)
    publish_figures(car_id, "static", store, artefacts, "ride heights and loads vs time")
    return {"stage": "static", "parameters": params, "metrics": stage.metrics, "artefacts": artefacts}


@task(name="braking", **STAGE_TASK_OPTIONS)
def braking_stage(car_id: str, vehicle_xml: dict, vehicle_mapping: dict, vehicle_overrides: dict, options: dict,
                  out_dir: str) -> dict:
    """Maximum brake torque per axle from the XML's brake system and the run's pressure and bias."""
    from carparam.artefacts import ArtefactStore
    from carparam.braking import BrakeAxle, compute_braking_parameters
    from carparam.errors import InputFileError
    from carparam.units import to_si
    from carparam.vehicle import read_vehicle

    check_option_keys("braking", options, ("max_pressure_bar", "brake_bias_front"))
    code = stage_code_version("braking")
    inputs = input_hashes(vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping)
    vehicle = read_vehicle(vehicle_xml["path"], vehicle_mapping["path"], vehicle_overrides)
    axles = {a: BrakeAxle(vehicle[f"{a}.brake_piston_area"], vehicle[f"{a}.brake_effective_radius"],
                          vehicle[f"{a}.brake_pad_friction"]) for a in ("front", "rear")}
    for key in ("max_pressure_bar", "brake_bias_front"):
        if key not in options:
            raise InputFileError(f"braking option {key} missing; set [options.braking] {key} in car.toml")
    stage = compute_braking_parameters(axles["front"], axles["rear"],
                                       max_pressure_pa=to_si(float(options["max_pressure_bar"]), "bar"),
                                       brake_bias_front=float(options["brake_bias_front"]))
    params = stage.to_json()
    store = ArtefactStore(out_dir)
    artefacts = {"parameters": store.write_json("braking", "parameters", params, inputs=inputs, code=code)}
    publish_table(car_id, "braking", params)
    return {"stage": "braking", "parameters": params, "metrics": {}, "artefacts": artefacts}


def _tyre_options(options: dict | None):
    """``[options.tyre]`` of car.toml -> TyreFitOptions, with a clear error for a bad key or value."""
    import dataclasses

    from carparam.errors import InputFileError
    from carparam.tyre.fit import TyreFitOptions

    options = dict(options or {})
    check_option_keys("tyre", options, {f.name for f in dataclasses.fields(TyreFitOptions)})
    for key in ("kappa_range", "alpha_range_rad", "load_factors"):
        if key in options:
            options[key] = tuple(options[key])
    try:
        return TyreFitOptions(**options)
    except (TypeError, ValueError) as exc:
        raise InputFileError(f"[options.tyre]: {exc}") from None


@task(name="tyre", **STAGE_TASK_OPTIONS)
def tyre_stage(car_id: str, tyre_front: dict, tyre_rear: dict, static_parameters: dict, options: dict,
               out_dir: str) -> dict:
    """Fit the simple Magic Formula per axle at the static wheel loads (from the static stage)."""
    from carparam.artefacts import ArtefactStore
    from carparam.tyre import read_tir
    from carparam.tyre.fit import compute_tyre_parameters
    from carparam.tyre.plot import plot_tyre_fits

    code = stage_code_version("tyre")
    inputs = input_hashes(tyre_front=tyre_front, tyre_rear=tyre_rear, static_parameters=static_parameters)
    store = ArtefactStore(out_dir)
    static = store.read_json(static_parameters)["parameters"]
    fit_options = _tyre_options(options)
    result = compute_tyre_parameters(
        read_tir(tyre_front["path"]), read_tir(tyre_rear["path"]),
        wheel_load_front_n=static["wheel_load_front"]["value"], wheel_load_rear_n=static["wheel_load_rear"]["value"],
        camber_front_rad=static["static_camber_front"]["value"], camber_rear_rad=static["static_camber_rear"]["value"],
        options=fit_options)
    params = {name: {"value": float(v), "unit": u, "description": d, "source": "MF5.2 sweep + CasADi/IPOPT fit"}
              for name, (v, u, d) in result.parameters.items()}
    artefacts = {"parameters": store.write_json("tyre", "parameters", params, inputs=inputs, code=code)}
    with tempfile.TemporaryDirectory() as tmp:
        plot_tyre_fits(result, tmp)
        artefacts.update(store_figures(store, "tyre", Path(tmp), inputs, code))
    publish_table(car_id, "tyre", params)
    publish_figures(car_id, "tyre", store, artefacts, "MF5.2 vs fitted simple MF")
    return {"stage": "tyre", "parameters": params, "metrics": {"all_success": result.all_success},
            "artefacts": artefacts}


class _EnvelopeCurve:
    """The engine stage's published envelope as the comparison needs it (interpolated, with gears)."""

    def __init__(self, params: dict):
        import numpy as np

        self.wheel_speed = np.asarray(params["wheel_speed"]["value"], dtype=float)
        self.wheel_torque = np.asarray(params["wheel_torque"]["value"], dtype=float)
        self.gear = np.asarray(params["gear"]["value"], dtype=float)

    def torque_at(self, w):
        import numpy as np

        return np.interp(w, self.wheel_speed, self.wheel_torque)

    def gear_at(self, w):
        import numpy as np

        idx = np.clip(np.searchsorted(self.wheel_speed, w, side="right") - 1, 0, len(self.gear) - 1)
        return self.gear[idx]


@task(name="engine", **STAGE_TASK_OPTIONS)
def engine_stage(car_id: str, vehicle_xml: dict, vehicle_mapping: dict, vehicle_overrides: dict, options: dict,
                 out_dir: str) -> dict:
    """Full-throttle wheel-torque envelope with exact shift points, from the XML's engine map."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    from carparam.artefacts import ArtefactStore
    from carparam.engine import full_throttle_curve, plot_wheel_torque_per_gear, wheel_torque_envelope
    from carparam.vehicle import read_vehicle

    code = stage_code_version("engine")
    inputs = input_hashes(vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping)
    v = read_vehicle(vehicle_xml["path"], vehicle_mapping["path"], vehicle_overrides)
    rpm = 60.0 / (2.0 * math.pi)
    curve = full_throttle_curve(v["engine.speed"] * rpm, v["engine.throttle"], v["engine.torque"])
    env = wheel_torque_envelope(curve.engine_speed_rpm, curve.engine_torque_nm, v["drivetrain.gear_ratios"],
                                v["drivetrain.final_drive"], v["drivetrain.primary_ratio"],
                                v["drivetrain.efficiency"])
    src = "engine map x gear x final drive x primary x efficiency; exact crossings"
    params = {
        "wheel_speed": {"value": env.wheel_speed.tolist(), "unit": "rad/s", "source": src,
                        "description": "wheel speed of the traction envelope"},
        "wheel_torque": {"value": env.wheel_torque.tolist(), "unit": "N.m", "source": src,
                         "description": "maximum driven-axle wheel torque (ideal shifts)"},
        "gear": {"value": env.gear.astype(float).tolist(), "unit": "1", "source": src,
                 "description": "gear in use at each envelope point"},
        "shift_engine_speed": {"value": env.shift_engine_speed.tolist(), "unit": "rpm", "source": src,
                               "description": "engine speed at each ideal upshift"},
        "shift_wheel_speed": {"value": env.shift_wheel_speed.tolist(), "unit": "rad/s", "source": src,
                              "description": "wheel speed at each ideal upshift"},
    }
    store = ArtefactStore(out_dir)
    artefacts = {"parameters": store.write_json("engine", "parameters", {"code_version": code, "parameters": params},
                                                inputs=inputs, code=code)}
    with tempfile.TemporaryDirectory() as tmp:
        plot_wheel_torque_per_gear(env, Path(tmp) / "wheel_torque_per_gear.png", title=f"{car_id}: wheel torque per gear")
        artefacts.update(store_figures(store, "engine", Path(tmp), inputs, code))
    publish_table(car_id, "engine", params)
    publish_figures(car_id, "engine", store, artefacts, "wheel torque per gear, shifts")
    return {"stage": "engine", "parameters": params, "metrics": {"n_shifts": int(env.shift_engine_speed.size)},
            "artefacts": artefacts}


@task(name="acceleration", **STAGE_TASK_OPTIONS)
def acceleration_stage(car_id: str, fmu: dict, fmu_mapping: dict, vehicle_xml: dict, vehicle_mapping: dict,
                       vehicle_overrides: dict, tyre_front: dict, tyre_rear: dict, engine_parameters: dict,
                       options: dict, out_dir: str) -> dict:
    """Straight-line acceleration FMU run, shift spikes removed by the clutch signal, cross-checked."""
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    from carparam.acceleration import (acceleration_log_from_signals, compare_to_envelope,
                                       extract_wheel_torque_curve, plot_experiment_curve)
    from carparam.artefacts import ArtefactStore
    from carparam.fmu import check_variables, read_experiment_mapping, simulate_fmu
    from carparam.sources import make_resolver
    from carparam.tyre import read_tir
    from carparam.vehicle import read_vehicle

    code = stage_code_version("acceleration")
    inputs = input_hashes(fmu=fmu, fmu_mapping=fmu_mapping, vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping,
                          engine_parameters=engine_parameters)
    store = ArtefactStore(out_dir)
    envelope = _EnvelopeCurve(store.read_json(engine_parameters)["parameters"])
    v = read_vehicle(vehicle_xml["path"], vehicle_mapping["path"], vehicle_overrides)
    tyres = {"front": read_tir(tyre_front["path"]), "rear": read_tir(tyre_rear["path"])}
    mapping = read_experiment_mapping(fmu_mapping["path"])
    signals = [s for s in ("wheel_speed", "wheel_torque", "clutch", "gear") if s in mapping.signals or s != "gear"]
    outputs = mapping.output_variables(signals)
    check_variables(fmu["path"], outputs + list(mapping.parameters), mapping_file=mapping.path)
    filter_keys = ("clutch_threshold", "margin_before_s", "margin_after_s", "start_transient_s", "speed_step_rad_s",
                   "n_points")
    run_options = {k: val for k, val in options.items() if k not in filter_keys}
    resolve = make_resolver(v, tyres, run_options, mapping.path)
    result = simulate_fmu(fmu["path"], start_values=mapping.start_values(resolve), output=outputs,
                          start_time=mapping.start_time, stop_time=mapping.stop_time, step_size=mapping.step_size)
    sig = mapping.to_semantic(result, signals)
    log = acceleration_log_from_signals(sig, {s: s for s in ["time", *signals]})
    curve = extract_wheel_torque_curve(log, **{k: options[k] for k in filter_keys if k in options})
    cmp = compare_to_envelope(curve, envelope)
    src = f"acceleration experiment ({Path(fmu['path']).name}), shift windows removed by the clutch signal"
    params = {
        "wheel_speed": {"value": curve.wheel_speed.tolist(), "unit": "rad/s", "source": src,
                        "description": "wheel speed grid of the cleaned experiment curve"},
        "wheel_torque": {"value": curve.wheel_torque.tolist(), "unit": "N.m", "source": src,
                         "description": "driven-axle wheel torque, cleaned"},
        "points_removed": {"value": [int(n) for n in curve.points_removed_per_shift], "unit": "1", "source": src,
                           "description": "samples removed per shift window"},
        "points_removed_total": {"value": int(curve.points_removed_total), "unit": "1", "source": src,
                                 "description": "samples removed in all (shifts and start transient)"},
        "envelope_max_abs_relative_difference": {
            "value": cmp.max_abs_relative_difference, "unit": "1", "source": "comparison with the engine stage",
            "description": "largest |experiment - envelope| / envelope outside the shift windows"},
        "envelope_mean_relative_difference": {
            "value": cmp.mean_relative_difference, "unit": "1", "source": "comparison with the engine stage",
            "description": "signed mean (experiment - envelope) / envelope (> 0: above, e.g. a hybrid motor)"},
    }
    artefacts = {
        "log": store.write_table("acceleration", "log", pd.DataFrame(sig), inputs=inputs, code=code),
        "parameters": store.write_json("acceleration", "parameters", {"code_version": code, "parameters": params},
                                       inputs=inputs, code=code),
    }
    with tempfile.TemporaryDirectory() as tmp:
        plot_experiment_curve(log, curve, Path(tmp) / "experiment_curve.png", envelope=envelope,
                              title=f"{car_id}: acceleration experiment, raw vs cleaned")
        artefacts.update(store_figures(store, "acceleration", Path(tmp), inputs, code))
    publish_table(car_id, "acceleration", params)
    publish_figures(car_id, "acceleration", store, artefacts, "raw vs cleaned curve")
    metrics = {"max_abs_relative_difference": cmp.max_abs_relative_difference,
               "mean_relative_difference": cmp.mean_relative_difference, "n_compared": cmp.n_points}
    return {"stage": "acceleration", "parameters": params, "metrics": metrics, "artefacts": artefacts}
