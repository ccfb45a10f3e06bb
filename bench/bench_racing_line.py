"""Benchmark of the racing lines: lap times per line option on three circuits, solve times.

Run: ``.venv/bin/python bench/bench_racing_line.py [--workbook out/f3-ref]``. Without a workbook the
synthetic car of ``tests/physics/synthetic_car.py`` laps (said in the output). Circuits: the shipped
``carparam_park.csv`` and two layouts made here (``carparam.laptime.layout``), all sampled every 5 m as
surveyed files are: "straights" (long straights, a 15 m hairpin, a 10 m hairpin) and "sweepers"
(fast 300 m and 200 m sweepers, a tight 25 m chicane, a 60 m S-bend). All figures from one run.
For ``min-time`` the line says whether IPOPT converged (both stages of
:mod:`carparam.laptime.min_time`), the optimiser's own lap time and which line was kept.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from carparam.laptime.layout import STRAIGHTS, SWEEPERS, centre_line_csv
from carparam.laptime.qss import simulate_lap
from carparam.laptime.racing_line import LINE_METHODS, compute_racing_line, default_line_margin_m
from carparam.laptime.track import parse_track, read_track
from carparam.model import DoubleTrackModel, build_envelope, read_model_parameters

REPO = Path(__file__).resolve().parents[1]


def _car(workbook: str | None):
    if workbook and (Path(workbook) / "parameters.json").is_file():
        params = read_model_parameters(workbook)
        return params, f"workbook {workbook}"
    sys.path.insert(0, str(REPO / "tests" / "physics"))
    from synthetic_car import synthetic_parameters

    return synthetic_parameters(), "synthetic car (tests/physics/synthetic_car.py; no workbook found)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workbook", default=str(REPO / "out" / "f3-ref"), help="full-car output folder")
    args = ap.parse_args(argv)
    params, which = _car(args.workbook)
    model = DoubleTrackModel(params)
    env = build_envelope(model, n_speeds=20, n_directions=36)
    margin = default_line_margin_m(params)
    tracks = [
        read_track(REPO / "data" / "tracks" / "carparam_park.csv"),
        parse_track(centre_line_csv(STRAIGHTS, step_m=5.0), name="straights"),
        parse_track(centre_line_csv(SWEEPERS, step_m=5.0), name="sweepers"),
    ]
    print(f"car: {which}; margin {margin:.2f} m; 1 m lap grid, 5 m survey points, 12 m wide")
    print(
        f"{'circuit':<14} {'length m':>9} {'line':<14} {'lap s':>9} {'vs centre':>9} {'solve s':>8} {'max off m':>9}  stats"
    )
    for track in tracks:
        base = None
        for method in LINE_METHODS:
            t0 = time.perf_counter()
            line = compute_racing_line(track, method, margin_m=margin, envelope=env)
            solve = time.perf_counter() - t0
            lap = simulate_lap(env, line.track).lap_time_s
            base = lap if base is None else base
            st = line.stats
            note = ""
            if method == "min-curvature":
                note = f"GN iterations {st['iterations']}, QP steps {st['qp_steps']}"
            elif method == "min-time":
                note = (
                    f"IPOPT stage 1 {st['stage1_ipopt_status']}, stage 2 {st['ipopt_status']} after "
                    f"{st['ipopt_iterations']}; OCP lap {st['ocp_lap_time_s']:.3f} s; kept {st['kept']}"
                )
            print(
                f"{track.name:<14} {track.length_m:>9.1f} {method:<14} {lap:>9.3f} {100 * (lap / base - 1):>8.1f}% "
                f"{solve:>8.2f} {line.max_offset_m:>9.2f}  {note}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
