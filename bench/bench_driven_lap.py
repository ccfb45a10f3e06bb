"""Benchmark of the driven lap: the vehicle FMU closed loop with the driver model on the shipped circuit.

Run: ``python bench/bench_driven_lap.py [--workbook out/f3-ref]`` after
``python -m flows.full_car --car data/cars/f3-ref`` (the model's lap and the steer map come from that
run's outputs; without them the benchmark says so and stops).

Measures, side by side in one run: the driven lap (driver in the loop every step, in this process
and in a worker process with its timeout) against an open-loop run of the same FMU over the same
simulated time (``simulate_fmu``, constant inputs): the real-time factor of each and the driver's
cost per step. Goal: faster than 10 x real time (a 5 km lap in under 10 s).
"""

from __future__ import annotations

import argparse
import glob
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workbook", default=str(REPO / "out" / "f3-ref"), help="the car's output folder")
    ap.add_argument("--car", default=str(REPO / "data" / "cars" / "f3-ref"), help="the car folder")
    args = ap.parse_args(argv)
    import pandas as pd

    from carparam.car import load_car
    from carparam.driven_lap import DriverOptions, SteerMap, drive_path, drive_path_isolated, path_from_lap
    from carparam.fmu import simulate_fmu
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.laptime.qss import simulate_lap
    from carparam.laptime.track import read_track
    from carparam.model import DoubleTrackModel, build_envelope, read_model_parameters

    curves = sorted(
        glob.glob(str(Path(args.workbook) / "artefacts" / "reference_manoeuvres" / "cornering_curves__*.csv"))
    )
    if not (Path(args.workbook) / "parameters.json").is_file() or not curves:
        print(f"no workbook with reference manoeuvres in {args.workbook}; run the full-car flow first")
        return 1
    car = load_car(args.car)
    exp = car.experiments["vehicle_dynamics"]
    fmu, mapping = str(exp["fmu"]), read_experiment_mapping(exp["mapping"])
    tc = DriverOptions().traction_control_slip_target  # the stage's target: driven tyres at the TC cap
    model = DoubleTrackModel(read_model_parameters(args.workbook)).with_options(drive_slip_limit=tc)
    track = read_track(REPO / "data" / "tracks" / "carparam_park.csv")
    p = model.params
    lap = simulate_lap(
        build_envelope(model, n_speeds=20, n_directions=36),
        track,
        shift_speed_m_s=p.shift_wheel_speed_rad_s * p.rolling_radius_rear_m,
    )
    t = pd.read_csv(curves[-1])
    steer_map = SteerMap.from_table(t["speed"], t["ay"], t["steering_wheel_angle"])
    sv = {
        "driveline_mode": 1.0,
        "rack_ratio": car.stage_options("reference_manoeuvres")["rack_ratio_m_per_rad"],
        "brake_bias_front": car.stage_options("braking")["brake_bias_front"],
        "downshift_enabled": 1.0,
    }
    kw = dict(start_values=sv, brake_pressure_max_pa=car.stage_options("braking")["max_pressure_bar"] * 1e5)
    path, opts = path_from_lap(track, lap), DriverOptions()
    rows = []
    t0 = time.perf_counter()
    driven = drive_path(fmu, mapping, path, opts, steer_map=steer_map, **kw)
    wall_in = time.perf_counter() - t0
    t0 = time.perf_counter()
    drive_path_isolated(fmu, mapping, path, opts, steer_map=steer_map, **kw)
    wall_iso = time.perf_counter() - t0
    span = driven.simulated_time_s
    open_span = min(span, 30.0)  # constant part throttle from 40 m/s (a longer run leaves the tables)
    t0 = time.perf_counter()
    simulate_fmu(
        fmu,
        start_values={**sv, "initial_speed": 40.0, "throttle": 0.2},
        stop_time=open_span,
        step_size=0.01,
        output=["speed"],
    )
    wall_open = (time.perf_counter() - t0) * span / open_span
    n_steps = span / 0.01
    rows.append(
        ("model lap / driven lap", f"{lap.lap_time_s:.3f} s / {driven.lap_time_s:.3f} s ({track.length_m:.0f} m)")
    )
    rows.append(("simulated (retries included)", f"{span:.1f} s, {driven.retries} retries"))
    rows.append(("driven lap, this process", f"{wall_in:.2f} s wall, {span / wall_in:.1f} x real time"))
    rows.append(("driven lap, worker process (timeout)", f"{wall_iso:.2f} s wall, {span / wall_iso:.1f} x real time"))
    rows.append(
        (
            f"open loop ({open_span:.0f} s, scaled to the span)",
            f"{wall_open:.2f} s wall, {span / wall_open:.1f} x real time",
        )
    )
    rows.append(
        (
            "  driver cost per step",
            f"{(wall_in - wall_open) / n_steps * 1e6:.0f} us ({wall_in / wall_open:.2f} x open loop)",
        )
    )
    width = max(len(r[0]) for r in rows)
    for a, b in rows:
        print(f"{a:<{width}}  {b}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
