"""Benchmark of the lap-time model: g-g-v envelope build, one QSS lap, point mass vs double track.

Run: ``.venv/bin/python bench/bench_laptime.py [--workbook out/f3-ref] [--track data/tracks/carparam_park.csv]``.
The workbook is a full-car output folder (parameters.json + aero_nn.json). Prints a table; all
figures come from this one run on this machine, so their ratios are comparable.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from carparam.errors import CarparamError
from carparam.laptime.qss import simulate_lap
from carparam.laptime.track import read_track
from carparam.model import DoubleTrackModel, ModelOptions, build_envelope, read_model_parameters

REPO = Path(__file__).resolve().parents[1]


def best_of(fn, repeat=3):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workbook", default=str(REPO / "out" / "f3-ref"), help="full-car output folder")
    ap.add_argument("--track", default=str(REPO / "data" / "tracks" / "carparam_park.csv"))
    args = ap.parse_args(argv)
    if not (Path(args.workbook) / "parameters.json").is_file():
        print(
            f"bench_laptime: skipped: no workbook at {args.workbook} (run `python -m flows.full_car` first, "
            "or pass --workbook)"
        )
        return 0
    try:
        params = read_model_parameters(args.workbook)
    except CarparamError as exc:
        print(f"bench_laptime: cannot read the workbook: {exc}", file=sys.stderr)
        return 1
    dt_model = DoubleTrackModel(params)
    pm_model = DoubleTrackModel(params, ModelOptions.point_mass())
    t_track, track = best_of(lambda: read_track(args.track, spacing_m=1.0), 1)
    t_env, env = best_of(lambda: build_envelope(dt_model, n_speeds=20, n_directions=36))
    t_env_pm, env_pm = best_of(lambda: build_envelope(pm_model, n_speeds=20, n_directions=36))
    t_lap, lap = best_of(lambda: simulate_lap(env, track), 5)
    t_lap_pm, lap_pm = best_of(lambda: simulate_lap(env_pm, track), 5)
    rows = [
        ("track read + spline (1 m grid)", t_track, f"{len(track.s_m)} points, {track.length_m:.0f} m"),
        ("envelope build, double track (20 x 36)", t_env, f"top speed {env.top_speed_m_s * 3.6:.1f} km/h"),
        ("envelope build, point mass (20 x 36)", t_env_pm, ""),
        ("QSS lap, double track", t_lap, f"lap {lap.lap_time_s:.3f} s"),
        ("QSS lap, point mass", t_lap_pm, f"lap {lap_pm.lap_time_s:.3f} s"),
    ]
    print(f"{'step':42s} {'time [s]':>10s}  {'/ lap':>8s}  note")
    for name, t, note in rows:
        print(f"{name:42s} {t:10.4f}  {t / t_lap:8.1f}  {note}")
    print(
        f"\nlap-time difference, double track - point mass: {lap.lap_time_s - lap_pm.lap_time_s:+.3f} s "
        f"({(lap.lap_time_s / lap_pm.lap_time_s - 1) * 100:+.2f} %)"
    )
    print(f"goal: one lap under 1 s once the envelope exists: {'met' if t_lap < 1.0 else 'MISSED'} ({t_lap:.3f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
