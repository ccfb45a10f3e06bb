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

from tasks.common import publish_link, publish_table, stage_cache_key, stage_code_version

__all__ = ["static_stage", "braking_stage", "tyre_stage", "STAGE_TASK_OPTIONS"]

#: options common to every stage task
STAGE_TASK_OPTIONS = dict(cache_key_fn=stage_cache_key, persist_result=True, result_serializer="json")


def _inputs(**records) -> dict:
    return {k: v["sha256"] for k, v in records.items() if isinstance(v, dict) and "sha256" in v}


def _store_pngs(store, stage: str, folder: Path, inputs: dict, code: str) -> dict:
    out = {}
    for png in sorted(Path(folder).glob("*.png")):
        what = png.stem.lower().replace(" ", "-")
        out[f"figure:{what}"] = store.write_bytes(stage, what, "png", png.read_bytes(), inputs=inputs, code=code)
    return out


@task(name="static", **STAGE_TASK_OPTIONS)
def static_stage(car_id: str, fmu: dict, fmu_mapping: dict, vehicle_xml: dict, vehicle_mapping: dict,
                 tyre_front: dict, tyre_rear: dict, options: dict, out_dir: str) -> dict:
    """Run the static-equilibrium FMU and derive mass, inertia and geometry."""
    import pandas as pd

    from carparam.artefacts import ArtefactStore
    from carparam.fmu import check_variables, read_experiment_mapping, simulate_fmu
    from carparam.results import ParameterValue
    from carparam.sources import make_resolver
    from carparam.static import STATIC_SIGNALS, compute_static_parameters
    from carparam.tyre import read_tir
    from carparam.vehicle import read_vehicle

    code = stage_code_version("static")
    inputs = _inputs(fmu=fmu, fmu_mapping=fmu_mapping, vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping,
                     tyre_front=tyre_front, tyre_rear=tyre_rear)
    vehicle = read_vehicle(vehicle_xml["path"], vehicle_mapping["path"])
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
    publish_table(car_id, "static", params)
    return {"stage": "static", "parameters": params, "metrics": stage.metrics, "artefacts": artefacts}


@task(name="braking", **STAGE_TASK_OPTIONS)
def braking_stage(car_id: str, vehicle_xml: dict, vehicle_mapping: dict, options: dict, out_dir: str) -> dict:
    """Maximum brake torque per axle from the XML's brake system and the run's pressure and bias."""
    from carparam.artefacts import ArtefactStore
    from carparam.braking import BrakeAxle, compute_braking_parameters
    from carparam.errors import InputFileError
    from carparam.units import to_si
    from carparam.vehicle import read_vehicle

    code = stage_code_version("braking")
    inputs = _inputs(vehicle_xml=vehicle_xml, vehicle_mapping=vehicle_mapping)
    vehicle = read_vehicle(vehicle_xml["path"], vehicle_mapping["path"])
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


@task(name="tyre", **STAGE_TASK_OPTIONS)
def tyre_stage(car_id: str, tyre_front: dict, tyre_rear: dict, static_parameters: dict, options: dict,
               out_dir: str) -> dict:
    """Fit the simple Magic Formula per axle at the static wheel loads (from the static stage)."""
    from carparam.artefacts import ArtefactStore
    from carparam.tyre import read_tir
    from carparam.tyre.fit import TyreFitOptions, compute_tyre_parameters
    from carparam.tyre.plot import plot_tyre_fits

    code = stage_code_version("tyre")
    inputs = _inputs(tyre_front=tyre_front, tyre_rear=tyre_rear, static_parameters=static_parameters)
    store = ArtefactStore(out_dir)
    static = store.read_json(static_parameters)["parameters"]
    fit_options = TyreFitOptions(**options) if options else TyreFitOptions()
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
        artefacts.update(_store_pngs(store, "tyre", Path(tmp), inputs, code))
    publish_table(car_id, "tyre", params)
    for what, rec in artefacts.items():
        if what.startswith("figure:"):
            publish_link(car_id, "tyre", what.split(":", 1)[1], store.path(rec), "MF5.2 vs fitted simple MF")
    return {"stage": "tyre", "parameters": params, "metrics": {"all_success": result.all_success},
            "artefacts": artefacts}
