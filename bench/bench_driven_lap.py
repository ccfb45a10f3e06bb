"""Benchmark of the driven lap: the vehicle FMU closed loop with the driver model on the shipped circuit.

Run: ``python bench/bench_driven_lap.py [--workbook out/f3-ref] [--cars f3-ref,f3-ref-hybrid,gt-ref]``
after ``python -m flows.full_car --car data/cars/<car>`` for each car (the model's lap and the steer
map come from that run's outputs; a car without them is left out and said so).

Measures, side by side in one run:

1. the driven lap of the first car (driver in the loop every step, in this process and in a worker
   process with its timeout) against an open-loop run of the same FMU over the same simulated time
   (``simulate_fmu``, constant inputs): the real-time factor of each and the driver's cost per step.
   Goal: faster than 10 x real time (a 5 km lap in under 10 s).
2. the laps of several cars fanned out across the FMU workers (``drive_paths`` on an
   ``FmuPool`` with one worker per lap, started before the clock) against the same laps one after
   another in this process: wall times and their ratio, and each lap's time (equal both ways).
"""

from __future__ import annotations

import argparse
import glob
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TRACK = REPO / "data" / "tracks" / "carparam_park.csv"


def lap_job(car_dir: Path, workbook: Path) -> tuple[dict, object] | None:
    """``drive_path``'s keyword arguments for the car's lap of the shipped circuit, and the model's lap.

    The target, start values and steer map are the ``reference_lap`` stage's; None when the
    workbook or its reference manoeuvres are missing.
    """
    import pandas as pd

    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car
    from carparam.laptime.driven_lap import DriverOptions, SteerMap, path_from_lap
    from carparam.laptime.qss import Upshifts, simulate_lap
    from carparam.laptime.track import read_track
    from carparam.manoeuvres.cases import semantic_start_values
    from carparam.model import DoubleTrackModel, build_envelope, read_model_parameters
    from carparam.stages.reference_lap import rev_limit_rad_s
    from carparam.stages.reference_manoeuvres import ManoeuvreOptions

    curves = sorted(glob.glob(str(workbook / "artefacts" / "reference_manoeuvres" / "cornering_curves__*.csv")))
    if not (workbook / "parameters.json").is_file() or not curves:
        return None
    car = load_car(car_dir)
    exp = car.experiments["vehicle_dynamics"]
    mapping = read_experiment_mapping(exp["mapping"])
    opts = DriverOptions.from_dict(
        {k: v for k, v in car.stage_options("reference_lap").items() if k != "track"}, car_dir / "car.toml"
    )
    model = DoubleTrackModel(read_model_parameters(workbook)).with_options(
        drive_slip_limit=opts.traction_control_slip_target
    )
    p = model.params
    track = read_track(TRACK)
    envelope = build_envelope(model, n_speeds=20, n_directions=36)
    lap = simulate_lap(
        envelope,
        track,
        shift_speed_m_s=p.shift_wheel_speed_rad_s * p.rolling_radius_rear_m,
        upshifts=Upshifts.from_model(model, top_speed_m_s=envelope.top_speed_m_s),
    )
    t = pd.read_csv(curves[-1])
    man = ManoeuvreOptions.from_dict(car.stage_options("reference_manoeuvres"), car_dir / "car.toml")
    braking = car.stage_options("braking")
    sv = semantic_start_values(
        mapping,
        driveline_mode=1.0,
        speed_control=0.0,
        steer_mode=0.0,
        throttle=0.0,
        brake_pressure=0.0,
        steering_wheel_angle=0.0,
        rack_ratio=man.rack_ratio_m_per_rad,
        brake_bias_front=braking["brake_bias_front"],
        tc_slip_target=opts.traction_control_slip_target,
        downshift_enabled=1.0,
    )
    job = dict(
        fmu_path=str(exp["fmu"]),
        mapping=mapping,
        path=path_from_lap(track, lap),
        options=opts,
        start_values=sv,
        brake_pressure_max_pa=float(braking["max_pressure_bar"]) * 1e5,
        steer_map=SteerMap.from_table(t["speed"], t["ay"], t["steering_wheel_angle"], t["body_slip"]),
        rev_limit_rad_s=rev_limit_rad_s(p),
    )
    return job, lap


def single_lap_rows(job: dict, lap) -> list[tuple[str, str]]:
    """Real-time factor of one driven lap in this process, in a worker, and the open-loop FMU run."""
    from carparam.fmu.simulate import simulate_fmu
    from carparam.laptime.driven_lap import drive_path, drive_path_isolated

    t0 = time.perf_counter()
    driven = drive_path(**job)
    wall_in = time.perf_counter() - t0
    t0 = time.perf_counter()
    drive_path_isolated(**job)
    wall_iso = time.perf_counter() - t0
    span = driven.simulated_time_s
    open_span = min(span, 30.0)  # constant part throttle from 40 m/s (a longer run leaves the tables)
    t0 = time.perf_counter()
    simulate_fmu(
        job["fmu_path"],
        start_values={**job["start_values"], "initial_speed": 40.0, "throttle": 0.2},
        stop_time=open_span,
        step_size=0.01,
        output=["speed"],
    )
    wall_open = (time.perf_counter() - t0) * span / open_span
    n_steps = span / 0.01
    length = job["path"].length_m
    return [
        ("model lap / driven lap", f"{lap.lap_time_s:.3f} s / {driven.lap_time_s:.3f} s ({length:.0f} m)"),
        ("simulated (retries included)", f"{span:.1f} s, {driven.retries} retries"),
        ("driven lap, this process", f"{wall_in:.2f} s wall, {span / wall_in:.1f} x real time"),
        ("driven lap, worker process (timeout)", f"{wall_iso:.2f} s wall, {span / wall_iso:.1f} x real time"),
        (
            f"open loop ({open_span:.0f} s, scaled to the span)",
            f"{wall_open:.2f} s wall, {span / wall_open:.1f} x real time",
        ),
        (
            "  driver cost per step",
            f"{(wall_in - wall_open) / n_steps * 1e6:.0f} us ({wall_in / wall_open:.2f} x open loop)",
        ),
    ]


def fan_out_rows(jobs: dict[str, dict]) -> list[tuple[str, str]]:
    """The laps one after another in this process, then fanned out on one pool worker each."""
    from carparam.fmu.pool import FmuPool
    from carparam.laptime.driven_lap import drive_path, drive_paths

    serial = {}
    t0 = time.perf_counter()
    for name, job in jobs.items():
        serial[name] = drive_path(**job)
    wall_serial = time.perf_counter() - t0
    with FmuPool(len(jobs)) as pool:
        pool.run_calls([(time.sleep, (0.0,), {})] * len(jobs), timeout_s=[30.0] * len(jobs), names=list(jobs))
        t0 = time.perf_counter()
        fanned = dict(zip(jobs, drive_paths(list(jobs.values()), pool)))
        wall_fan = time.perf_counter() - t0
    rows = [
        (
            name,
            f"{serial[name].lap_time_s:.3f} s serial, {fanned[name].lap_time_s:.3f} s fanned out "
            f"({serial[name].simulated_time_s:.0f} s simulated)",
        )
        for name in jobs
    ]
    rows.append((f"{len(jobs)} laps one after another, this process", f"{wall_serial:.2f} s wall"))
    rows.append(
        (
            f"{len(jobs)} laps on {len(jobs)} pool workers (started)",
            f"{wall_fan:.2f} s wall, {wall_serial / wall_fan:.2f} x faster",
        )
    )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "out"), help="output root of the cars' full-car runs")
    ap.add_argument("--cars", default="f3-ref,f3-ref-hybrid,gt-ref", help="cars whose laps fan out")
    args = ap.parse_args(argv)
    jobs, laps = {}, {}
    for name in args.cars.split(","):
        got = lap_job(REPO / "data" / "cars" / name, Path(args.out) / name)
        if got is None:
            print(f"{name}: no workbook with reference manoeuvres in {Path(args.out) / name}; left out")
            continue
        jobs[name], laps[name] = got
    if not jobs:
        print("no car to drive; run the full-car flow first")
        return 1
    first = next(iter(jobs))
    rows = [(f"[{first}]", "")] + single_lap_rows(jobs[first], laps[first])
    if len(jobs) > 1:
        rows += [("[fan-out]", "")] + fan_out_rows(jobs)
    width = max(len(r[0]) for r in rows)
    for a, b in rows:
        print(f"{a:<{width}}  {b}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
