"""Benchmark of the lap-time model: envelope build, one QSS lap, point mass vs double track; the command.

Run: ``.venv/bin/python bench/bench_laptime.py [--workbook out/f3-ref] [--track data/tracks/carparam_park.csv]``.
The workbook is a full-car output folder (parameters.json + aero_nn.json). Prints a table; all
figures come from this one run on this machine, so their ratios are comparable.

Second table: the whole command (``python -m flows.laptime``, a fresh process: Python start, imports,
track, model, envelope, lap, every output file) on a 7 km circuit (the shipped layout scaled x1.32,
1 m grid), cold (the envelope cache emptied first) and with the cached envelope, alternating
``--repeat`` times, on a copy of the workbook folder (the original's cache is not touched); then
``build_envelope`` in fresh processes with OpenBLAS's default threads and with one, alternating.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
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


def seven_km_csv() -> str:
    """The shipped layout with every fixed straight and radius x1.32 (about 7.0 km), 5 m points."""
    from carparam.laptime.layout import CARPARAM_PARK, centre_line_csv

    k = 1.32
    segs = tuple(
        (s[0], s[1] if s[1] == "closing" else s[1] * k) if s[0] == "straight" else ("arc", s[1] * k, s[2])
        for s in CARPARAM_PARK
    )
    return centre_line_csv(segs, step_m=5.0)


def command_times(workbook: Path, repeat: int) -> list[tuple[str, float, str]]:
    """Wall time of ``python -m flows.laptime`` cold vs with a cached envelope, alternating (fresh processes)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
    env.pop("PREFECT_API_URL", None)
    with tempfile.TemporaryDirectory() as tmp:
        car = Path(tmp) / "car"
        car.mkdir()
        for name in ("parameters.json", "aero_nn.json", "parameters.xlsx"):
            if (workbook / name).is_file():
                shutil.copyfile(workbook / name, car / name)
        track = Path(tmp) / "seven_km.csv"
        track.write_text(seven_km_csv())
        cmd = [sys.executable, "-m", "flows.laptime", "--car", str(car), "--track", str(track), "--spacing", "1"]
        times: dict[str, list[float]] = {"cold": [], "cached": []}
        cpu: dict[str, list[float]] = {"cold": [], "cached": []}
        last = ""
        for _ in range(repeat):
            for kind in ("cold", "cached"):
                if kind == "cold":
                    shutil.rmtree(car / "laptime" / "envelope-cache", ignore_errors=True)
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=900)
                times[kind].append(time.perf_counter() - t0)
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpu[kind].append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
                if proc.returncode != 0:
                    raise RuntimeError(f"the command failed: {proc.stderr[-2000:]}")
                last = proc.stdout.splitlines()[0]
    return [
        (
            f"command, {k} envelope (median of {repeat})",
            statistics.median(v),
            f"min {min(v):.2f} s; CPU (user + sys) median {statistics.median(cpu[k]):.2f} s",
        )
        for k, v in times.items()
    ] + [("last output", float("nan"), last)]


_ENVELOPE_SNIPPET = (
    "import sys, time; from carparam.laptime.pipeline import load_model; from carparam.model import build_envelope; "
    "m = load_model(sys.argv[1]); c = time.process_time(); t = time.perf_counter(); build_envelope(m); "
    "print(time.perf_counter() - t, time.process_time() - c)"
)


def envelope_blas_threads(workbook: Path, repeat: int) -> list[tuple[str, float, str]]:
    """build_envelope in fresh processes: OpenBLAS's default threads vs one, alternating (wall and CPU)."""
    rows: dict[str, list[tuple[float, float]]] = {"default": [], "1": []}
    for _ in range(repeat):
        for threads in rows:
            env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
            env.pop("OPENBLAS_NUM_THREADS", None)
            if threads != "default":
                env["OPENBLAS_NUM_THREADS"] = threads
            cmd = [sys.executable, "-c", _ENVELOPE_SNIPPET, str(workbook)]
            out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=900, check=True)
            wall, cpu = (float(x) for x in out.stdout.split())
            rows[threads].append((wall, cpu))
    return [
        (
            f"envelope build, BLAS threads {k} (median of {repeat})",
            statistics.median(w for w, _ in v),
            f"CPU median {statistics.median(c for _, c in v):.2f} s",
        )
        for k, v in rows.items()
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workbook", default=str(REPO / "out" / "f3-ref"), help="full-car output folder")
    ap.add_argument("--track", default=str(REPO / "data" / "tracks" / "carparam_park.csv"))
    ap.add_argument("--repeat", type=int, default=3, help="command runs per kind (default: %(default)s)")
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
    cmd_rows = command_times(Path(args.workbook), args.repeat)
    print(f"\n{'command (7 km circuit, 1 m grid)':52s} {'time [s]':>10s}  note")
    for name, t, note in cmd_rows:
        print(f"{name:52s} {t:10.2f}  {note}" if t == t else f"{name:52s} {'':10s}  {note}")
    blas = envelope_blas_threads(Path(args.workbook), args.repeat)
    for name, t, note in blas:
        print(f"{name:52s} {t:10.2f}  {note}")
    print(f"BLAS threads default / one (wall): {blas[0][1] / blas[1][1]:.1f}")
    cold, cached = cmd_rows[0][1], cmd_rows[1][1]
    print(
        f"cold / cached: {cold / cached:.2f}; goal under 3 s with a cached envelope: "
        f"{'met' if cached < 3.0 else 'MISSED'} ({cached:.2f} s wall at load average {os.getloadavg()[0]:.1f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
