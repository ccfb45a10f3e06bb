"""The full-car flow: every stage of carparam for one car, cached on content.

    python -m flows.full_car [--car data/cars/f3-ref] [--out out]

Writes ``<out>/<car id>/parameters.xlsx`` and ``parameters.json`` (atomically) and the stage
artefacts under ``<out>/<car id>/artefacts``. Stages whose inputs (file contents, options, the
carparam source they use) did not change are taken from the cache.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("PREFECT_HOME", str(REPO / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("PREFECT_UI_ENABLED", "true")
if __name__ == "__main__":  # plain flow command: this project's running server, else a temporary one with its own DB
    from deployments.server import configure_plain_run

    configure_plain_run()

from prefect import flow, get_run_logger  # noqa: E402

from carparam.artefacts import code_version  # noqa: E402
from carparam.car import file_record, load_car  # noqa: E402
from carparam.errors import CarparamError  # noqa: E402
from carparam.cluster import check_dask_scheduler  # noqa: E402
from carparam.retention import run_lock  # noqa: E402
from carparam.rundiff import vehicle_snapshot  # noqa: E402
from flows.parameters import CarFolder, DaskAddress, Jobs, OutputRoot, resolve_project_path  # noqa: E402
from carparam.suspension import sweep_start_values  # noqa: E402
from tasks.aero import aero_training, aero_training_data, aero_validation  # noqa: E402
from tasks.publish import traction_curve, write_outputs_task  # noqa: E402
from tasks.suspension import suspension_stage  # noqa: E402
from tasks.stages import acceleration_stage, braking_stage, engine_stage, static_stage, tyre_stage  # noqa: E402

DEFAULT_CAR = "data/cars/f3-ref"


def _car_inputs(car_dir: str) -> dict:
    """File records of everything the car is made of (read once, before any stage)."""
    car = load_car(car_dir)
    vehicle = car.read_vehicle()
    static = car.experiment("static")
    records = {}
    if "acceleration" in car.experiments:
        records["acceleration_fmu"] = file_record(car.experiments["acceleration"]["fmu"])
        records["acceleration_mapping"] = file_record(car.experiments["acceleration"]["mapping"])
    susp_sv = {}
    for axle in ("front", "rear"):
        exp = car.experiments.get(f"suspension_{axle}")
        if exp is None:
            continue
        records[f"suspension_{axle}_mapping"] = file_record(exp["mapping"])
        if "csv" in exp:
            records[f"suspension_{axle}_csv"] = file_record(exp["csv"])
        else:
            records[f"suspension_{axle}_fmu"] = file_record(exp["fmu"])
            susp_sv[axle] = sweep_start_values(exp["mapping"], vehicle=vehicle,
                                               options=car.stage_options("suspension"))
    if "aero_map" in car.experiments:
        aero = car.experiments["aero_map"]
        records["aero_fmu"] = file_record(aero["fmu"])
        records["aero_mapping"] = file_record(aero["mapping"])
        if "logged_lap" in aero:
            records["aero_logged_lap"] = file_record(aero["logged_lap"])
    return {
        "suspension_start_values": susp_sv,
        "car": car,
        "method": vehicle.get("powertrain.method") or "engine",
        **records,
        "vehicle_inputs": vehicle_snapshot(vehicle, car.vehicle_overrides),
        "vehicle_xml": file_record(car.vehicle_xml),
        "vehicle_mapping": file_record(car.vehicle_mapping),
        "tyre_front": file_record(vehicle.resolve_path(vehicle["front.tyre_file"])),
        "tyre_rear": file_record(vehicle.resolve_path(vehicle["rear.tyre_file"])),
        "static_fmu": file_record(static["fmu"]),
        "static_mapping": file_record(static["mapping"]),
    }


@flow(name="full-car", log_prints=True,
      description="Derive every parameter of the simple lap-time model for one car (workbook, JSON, report).")
def full_car(car: CarFolder = DEFAULT_CAR, out: OutputRoot = "out", n_jobs: Jobs = 2,
             dask_address: DaskAddress = None) -> dict:
    """Derive every parameter of the simple lap-time model for one car.

    Parameters
    ----------
    car : str
        Car folder (with ``car.toml``); relative to the project root unless absolute.
    out : str
        Output root; results go to ``<out>/<car id>``; relative to the project root unless absolute.
    n_jobs : int
        Local worker processes for FMU sweeps.
    dask_address : str, optional
        ``tcp://host:port`` of a Dask scheduler for the sweeps; parsed and reached before any stage.
    """
    car, out = resolve_project_path(car), resolve_project_path(out)
    if dask_address:
        check_dask_scheduler(dask_address)
    logger = get_run_logger()
    inp = _car_inputs(car)
    cfg = inp["car"]
    out_dir = str((Path(out) / cfg.id).resolve())
    with run_lock(out_dir, what=f"run of {cfg.id}"):  # carparam gc refuses or waits meanwhile
        cache = Path(out_dir) / ".cache"
        opts = dict(result_storage=cache)
        xml, vmap, ovr = inp["vehicle_xml"], inp["vehicle_mapping"], cfg.vehicle_overrides
        static = static_stage.with_options(**opts)(
            cfg.id, inp["static_fmu"], inp["static_mapping"], xml, vmap, ovr, inp["tyre_front"], inp["tyre_rear"],
            cfg.stage_options("static"), out_dir)
        braking = braking_stage.with_options(**opts)(cfg.id, xml, vmap, ovr, cfg.stage_options("braking"), out_dir)
        tyre = tyre_stage.with_options(**opts)(
            cfg.id, inp["tyre_front"], inp["tyre_rear"], static["artefacts"]["parameters"], cfg.stage_options("tyre"),
            out_dir)
        engine = engine_stage.with_options(**opts)(cfg.id, xml, vmap, ovr, cfg.stage_options("engine"), out_dir)
        stages = [static, braking, tyre, engine]
        if "acceleration_fmu" in inp:
            stages.append(acceleration_stage.with_options(**opts)(
                cfg.id, inp["acceleration_fmu"], inp["acceleration_mapping"], xml, vmap, ovr, inp["tyre_front"],
                inp["tyre_rear"], engine["artefacts"]["parameters"], cfg.stage_options("acceleration"), out_dir))
        if "suspension_front_mapping" in inp and "suspension_rear_mapping" in inp:
            stages.append(suspension_stage.with_options(**opts)(
                cfg.id, inp.get("suspension_front_fmu"), inp["suspension_front_mapping"],
                inp.get("suspension_rear_fmu"), inp["suspension_rear_mapping"], cfg.stage_options("suspension"),
                out_dir, n_jobs=n_jobs, dask_address=dask_address, front_csv=inp.get("suspension_front_csv"),
                rear_csv=inp.get("suspension_rear_csv"), start_values=inp["suspension_start_values"]))
        if "aero_fmu" in inp:
            aero_data = aero_training_data.with_options(**opts)(
                cfg.id, inp["aero_fmu"], inp["aero_mapping"], xml, vmap, cfg.stage_options("aero_training_data"),
                out_dir, n_jobs, dask_address)
            aero_net = aero_training.with_options(**opts)(
                cfg.id, aero_data["artefacts"]["table"], cfg.stage_options("aero_training"), out_dir)
            stages.append(aero_validation.with_options(**opts)(
                cfg.id, aero_net["artefacts"]["network"], xml, vmap, inp.get("aero_logged_lap"),
                cfg.stage_options("aero_validation"), out_dir))
        inputs = {k: v["sha256"] for k, v in inp.items() if isinstance(v, dict) and "sha256" in v}
        curves = {"traction": traction_curve(stages, inp["method"])}
        extra = ({"aero_training_data": aero_data["artefacts"], "aero_training": aero_net["artefacts"]}
                 if "aero_fmu" in inp else None)
        paths = write_outputs_task(cfg.id, out_dir, inputs, stages, code_version(), curves,
                                   vehicle_inputs=inp["vehicle_inputs"], extra_artefacts=extra)
        logger.info("parameters written: %s", paths["xlsx"])
        return {"car": cfg.id, "out_dir": out_dir, **paths}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m flows.full_car", description=__doc__.splitlines()[0])
    ap.add_argument("--car", default=DEFAULT_CAR, help="car folder with car.toml (default: %(default)s)")
    ap.add_argument("--out", default="out", help="output root (default: %(default)s)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for FMU sweeps (default: %(default)s)")
    ap.add_argument("--dask-address", default=None, help="tcp://host:port of a Dask scheduler for the sweeps")
    args = ap.parse_args(argv)
    try:
        if args.dask_address:  # before the flow starts: one message, no flow-run traceback
            check_dask_scheduler(args.dask_address)
        # command-line paths are relative to the shell's folder
        result = full_car(car=str(Path(args.car).resolve()), out=str(Path(args.out).resolve()), n_jobs=args.jobs,
                          dask_address=args.dask_address)
    except CarparamError as exc:
        print(f"\ncarparam: error: {exc}", file=sys.stderr)
        return 1
    print(f"\nparameters: {result['xlsx']}\n            {result['json']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
