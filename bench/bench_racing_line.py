"""Benchmark of the racing lines: lap times per line option on three circuits, solve times.

Run: ``.venv/bin/python bench/bench_racing_line.py [--workbook out/f3-ref]``. Without a workbook the
synthetic car of ``tests/physics/synthetic_car.py`` laps (said in the output). Circuits: the shipped
``carparam_park.csv`` and two layouts made here (``carparam.laptime.layout``), all sampled every 5 m as
surveyed files are: "straights" (long straights, a 15 m hairpin, a 10 m hairpin) and "sweepers"
(fast 300 m and 200 m sweepers, a tight 25 m chicane, a 60 m S-bend). All figures from one run.
For ``min-time`` the line says whether IPOPT converged (both stages of
:mod:`carparam.laptime.min_time`, iterations), the QSS lap on the optimiser's own line, the weight the
final line search kept and its gain over min-curvature, and the OCP envelope's distance from the QSS
tables up to the highest speed the problem's tables keep (against the car's top speed). Solve times are CPU seconds of this process (``time.process_time``: the shared machine's
load moves wall-clock times) and the ratio of the min-time solve to the min-curvature one.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from carparam.laptime.envelope import cached_envelope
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
    ap.add_argument(
        "--circuit",
        action="append",
        choices=("carparam_park", "straights", "sweepers"),
        help="lap only this circuit (repeatable; default all three)",
    )
    args = ap.parse_args(argv)
    params, which = _car(args.workbook)
    model = DoubleTrackModel(params)
    if which.startswith("workbook"):  # the lap command's envelope cache in the workbook's folder
        env = cached_envelope(model, args.workbook, n_speeds=20, n_directions=36).envelope
    else:
        env = build_envelope(model, n_speeds=20, n_directions=36)
    margin = default_line_margin_m(params)
    tracks = [
        read_track(REPO / "data" / "tracks" / "carparam_park.csv"),
        parse_track(centre_line_csv(STRAIGHTS, step_m=5.0), name="straights"),
        parse_track(centre_line_csv(SWEEPERS, step_m=5.0), name="sweepers"),
    ]
    tracks = [t for t in tracks if not args.circuit or t.name in args.circuit]
    print(f"car: {which}; margin {margin:.2f} m; 1 m lap grid, 5 m survey points, 12 m wide")
    print(
        f"{'circuit':<14} {'length m':>9} {'line':<14} {'lap s':>9} {'vs centre':>9} {'cpu s':>8} {'max off m':>9}  stats"
    )
    for track in tracks:
        base = None
        solves = {}
        for method in LINE_METHODS:
            t0 = time.process_time()
            line = compute_racing_line(track, method, margin_m=margin, envelope=env)
            solve = time.process_time() - t0
            lap = simulate_lap(env, line.track).lap_time_s
            base = lap if base is None else base
            st = line.stats
            solves[method] = solve
            note = ""
            if method == "min-curvature":
                note = f"GN iterations {st['iterations']}, QP steps {st['qp_steps']}"
            elif method == "min-time":
                err = st["envelope_error"]
                note = (
                    f"IPOPT stage 1 {st['stage1_ipopt_status']} ({st['stage1_ipopt_iterations']} it), stage 2 "
                    f"{st['ipopt_status']} ({st['ipopt_iterations']} it); OCP lap {st['ocp_lap_time_s']:.3f} s; "
                    f"QSS on the optimiser's line {st['ocp_qss_lap_time_s']:.3f} s; kept {st['line_search']!r}, "
                    f"gain over min-curvature {st['gain_over_min_curvature_s']:.3f} s; solve / min-curvature "
                    f"{solve / solves['min-curvature']:.0f}x; envelope vs tables: tighter <= "
                    f"{err['tighter_m_s2']:.2f}, looser <= {err['looser_m_s2']:.2f} m/s2 up to "
                    f"{st['ocp_top_speed_m_s']:.2f} m/s (top speed {env.top_speed_m_s:.2f} m/s)"
                )
            print(
                f"{track.name:<14} {track.length_m:>9.1f} {method:<14} {lap:>9.3f} {100 * (lap / base - 1):>8.1f}% "
                f"{solve:>8.2f} {line.max_offset_m:>9.2f}  {note}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
