"""Benchmark of the acceleration analysis: engine envelope, post-processing, FMU run vs real time.

Run: ``python bench/bench_acceleration.py`` (needs gcc for the FMU part).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from carparam.stages.acceleration import acceleration_log_from_signals, compare_to_envelope, extract_wheel_torque_curve
from carparam.stages.engine import full_throttle_curve, wheel_torque_envelope


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    from refcar.acceleration import REFERENCE, SIGNAL_MAPPING, build_reference_fmu, reference_engine_map

    rows = []
    n = np.linspace(1000.0, 8500.0, 2000)
    t = np.interp(n, [1000, 3000, 6000, 7000, 8000, 8500], [215, 308, 420, 382, 334, 298])
    ratios = np.geomspace(3.2, 1.0, 8)
    dt, _ = best_of(lambda: wheel_torque_envelope(n, t, ratios, 3.0, 1.0, 0.92))
    rows.append(("engine envelope, 2000 points x 8 gears", f"{dt * 1e3:.2f} ms"))

    curve = full_throttle_curve(*reference_engine_map())
    env = wheel_torque_envelope(
        curve.engine_speed_rpm,
        curve.engine_torque_nm,
        REFERENCE["gear_ratios"],
        REFERENCE["final_drive"],
        1.0,
        REFERENCE["driveline_efficiency"],
    )
    try:
        from carparam.fmu.simulate import simulate_fmu
    except ImportError:
        from fmpy import simulate_fmu
    out = [v for k, v in SIGNAL_MAPPING.items() if k != "time"]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        fmu = build_reference_fmu(Path(tmp) / "acc.fmu", upshift_engine_speed_rpm=env.shift_engine_speed)
        rows.append(("FMU build (gcc)", f"{time.perf_counter() - t0:.2f} s"))
        stop = 20.0
        sim = lambda: simulate_fmu(
            str(fmu),
            start_values={"vehicle_speed_start": 35.0},
            stop_time=stop,  # noqa: E731
            step_size=1e-3,
            output_interval=1e-3,
            output=out,
        )
        sim()  # warm (extraction, instance)
        dt_sim, r = best_of(sim, repeat=3)
    rows.append((f"FMU run, {stop:.0f} s simulated, 1 ms steps, 0.1 ms RK4", f"{dt_sim:.3f} s"))
    rows.append(("  real-time ratio (simulated / wall)", f"{stop / dt_sim:.0f} x"))
    log = acceleration_log_from_signals(r, SIGNAL_MAPPING)
    dt_pp, res = best_of(lambda: extract_wheel_torque_curve(log))
    rows.append((f"post-processing, {log.time_s.size} samples", f"{dt_pp * 1e3:.2f} ms"))
    cmp = compare_to_envelope(res, env)
    rows.append(("cross-check max |rel diff| (combustion)", f"{cmp.max_abs_relative_difference * 100:.2f} %"))
    width = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"{a:<{width}}  {b:>10}")


if __name__ == "__main__":
    main()
