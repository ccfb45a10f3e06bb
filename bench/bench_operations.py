"""Benchmark of the operations layer: edit-to-finished latency of the XML trigger, warm rerun vs cold run.

    python bench/bench_operations.py [--edits 3] [--poll 1] [--mode worker|serve] [--baseline REF] [--port P]

Starts a private Prefect server (temporary PREFECT_HOME, a free port or ``--port``; the deployments made here must
not replace those of a user). ``--mode worker`` (default, the team setup): a process work pool,
``deployments/prefect.yaml`` deployed to it and a worker polling every ``--poll`` s; ``--mode serve``:
one ``python -m deployments.serve`` process. Runs ``full-car`` cold and twice warm on a temporary copy of
the reference car through the API call the UI's Run button makes, timing Run -> first task started and
Run -> finished, then starts the watcher and
edits the XML's brake pad friction ``--edits`` times, timing each edit until its triggered flow run is
finished (server timestamps), and lists which stages each triggered run recomputed.
Prints a small table. The served runner polls every ``--poll`` seconds (its default is 5 s, which adds
up to that to the CLI-run and trigger latencies).

Then the warm path: the watcher restarted with ``--run`` (it runs the flow itself, in its own
already-imported process) and the same edits timed from the save to the end of the flow run it
ran (server timestamps), printed beside the triggered path's figures with their ratio; its first
run in a fresh watcher process is listed apart (the first run pays the stages' lazy imports).

``--warm-only`` measures the warm path alone (no worker, no triggered runs): the watcher's first
edit runs the copy cold, each later edit is timed as above.

``--baseline REF`` measures the same, one after the other in this one invocation, on the git revision
REF (exported with ``git archive`` to a temporary folder, the built FMUs copied in) and on this
checkout, and prints both side by side (before / after a change), with the load average of the
machine during each. It also times the start of the Python process a flow run gets (``import prefect``
and ``import flows.full_car`` in a fresh interpreter): a worker and ``make serve`` both start one per run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import UTC
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if "--repo" in sys.argv:  # measuring another checkout (--baseline): its code, this script
    REPO = Path(sys.argv[sys.argv.index("--repo") + 1]).resolve()
sys.path[:0] = [str(REPO / "src"), str(REPO)]

FINAL = {"COMPLETED", "FAILED", "CRASHED", "CANCELLED"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _api(fn):
    import anyio
    from prefect.client.orchestration import get_client

    async def go():
        async with get_client() as c:
            return await fn(c)

    return anyio.run(go)


def _wait(run_id, timeout_s=300):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        fr = _api(lambda c: c.read_flow_run(run_id))
        if fr.state and fr.state.type.value in FINAL:
            return fr
        time.sleep(0.25)
    raise TimeoutError(f"flow run {run_id} not finished in {timeout_s} s")


def _cli_run(car: Path) -> str:
    out = subprocess.run(
        [str(Path(sys.executable).with_name("prefect")), "deployment", "run", "full-car/full-car", "-p", f"car={car}"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    return re.search(r"UUID:\s*([0-9a-f-]{36})", out).group(1)


def _stop(proc):
    """SIGTERM, a second SIGTERM after 15 s (a Prefect worker needs two), SIGKILL after 15 s more."""
    if proc and proc.poll() is None:
        for _ in range(2):
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(15)
                return
            except subprocess.TimeoutExpired:
                pass
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)


def _first_task_start(run_id, timeout_s=120):
    """Start time of the first task run of a flow run (polled until the server has one)."""
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    flt = FlowRunFilter(id=FlowRunFilterId(any_=[run_id]))
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        starts = [t.start_time for t in _api(lambda c: c.read_task_runs(flow_run_filter=flt)) if t.start_time]
        if starts:
            return min(starts)
        time.sleep(0.25)
    raise TimeoutError(f"no task run of {run_id} started in {timeout_s} s")


def _start_worker(tmp: Path, car: Path, out: Path, poll: float):
    """Work pool + deployments/prefect.yaml deployed + a worker (the team setup); returns the worker."""
    from prefect.client.schemas.actions import DeploymentUpdate, WorkPoolCreate

    prefect = str(Path(sys.executable).with_name("prefect"))
    env = dict(_env(), PREFECT_WORKER_QUERY_SECONDS=str(poll))
    _api(lambda c: c.create_work_pool(WorkPoolCreate(name="carparam", type="process")))
    subprocess.run(
        [prefect, "--no-prompt", "deploy", "--prefect-file", "deployments/prefect.yaml", "--all"],
        cwd=REPO,
        env=env,
        check=True,
        capture_output=True,
        timeout=300,
    )
    for name in ("full-car/full-car", "full-car/nightly", "full-car/on-change"):
        d = _api(lambda c, n=name: c.read_deployment_by_name(n))
        params = {**d.parameters, "car": str(car), "out": str(out)}
        _api(lambda c, d=d, p=params: c.update_deployment(d.id, DeploymentUpdate(parameters=p)))
    log = open(tmp / "worker.log", "w")
    proc = subprocess.Popen(
        [prefect, "worker", "start", "--pool", "carparam", "--limit", "1"],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    while "started!" not in (tmp / "worker.log").read_text():
        if proc.poll() is not None:
            raise RuntimeError((tmp / "worker.log").read_text())
        time.sleep(0.2)
    return proc


def _env() -> dict:
    """Environment of the processes started here: the measured checkout's code first on the path."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))


def _process_start_s(code: str, n: int = 3) -> float:
    """Median wall time of a fresh interpreter running ``code`` (what a flow run's process pays first)."""
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], cwd=REPO, env=_env(), check=True, timeout=120)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _task_states(run_id) -> dict[str, str]:
    """Stage -> final state name ("Completed": recomputed, "Cached") of one flow run's task runs."""
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    flt = FlowRunFilter(id=FlowRunFilterId(any_=[run_id]))
    deadline = time.monotonic() + 30
    while True:
        runs = _api(lambda c: c.read_task_runs(flow_run_filter=flt))
        states = {r.name.rsplit("-", 1)[0]: (r.state.name if r.state else None) for r in runs}
        if "write-outputs" in states and all(v in ("Completed", "Cached", "Failed") for v in states.values()):
            return states
        if time.monotonic() > deadline:
            return states
        time.sleep(0.25)


def _task_seconds(run_id) -> dict[str, float]:
    """Task -> its run's wall time [s] (start to end, server timestamps) of one finished flow run."""
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    flt = FlowRunFilter(id=FlowRunFilterId(any_=[run_id]))
    runs = _api(lambda c: c.read_task_runs(flow_run_filter=flt))
    return {
        r.name.rsplit("-", 1)[0]: (r.end_time - r.start_time).total_seconds()
        for r in runs
        if r.start_time is not None and r.end_time is not None
    }


def _api_run() -> str:
    """What the UI's Run button does: create a flow run of full-car/full-car through the API."""
    dep = _api(lambda c: c.read_deployment_by_name("full-car/full-car"))
    return _api(lambda c: c.create_flow_run_from_deployment(dep.id)).id


def measure(args) -> dict:
    """One measurement of the checkout at REPO: cold and warm runs, then ``args.edits`` XML edits."""
    tmp = Path(tempfile.mkdtemp(prefix="carparam-bench-ops-"))
    server = serve = watch = None
    result: dict = {"repo": str(REPO), "mode": args.mode, "poll_s": args.poll, "load_start": os.getloadavg()}
    try:
        from deployments.server import start

        # always a private server: serving here must not replace the deployments of a user's `make serve`
        port = args.port or _free_port()
        os.environ["PREFECT_HOME"] = str(tmp / "prefect")
        os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
        server = start(port, wait_s=120, log=tmp / "server.log")
        os.environ["PREFECT_API_URL"] = f"http://127.0.0.1:{port}/api"
        from refcar.build import build_car_fmus

        ref = REPO / "data" / "cars" / "f3-ref"
        build_car_fmus(ref)
        car = tmp / "cars" / "f3-ref"
        shutil.copytree(ref, car)
        out = tmp / "out"
        if args.warm_only:  # the watcher's first edit runs the car cold, the others are the warm path
            watch, result["warm"] = _warm_edits(tmp, car, out, args.edits + 1)
            result["load_end"] = os.getloadavg()
            return result
        if args.mode == "worker":
            serve = _start_worker(tmp, car, out, args.poll)
        else:
            slog = open(tmp / "serve.log", "w")
            serve = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "deployments.serve",
                    "--car",
                    str(car),
                    "--out",
                    str(out),
                    "--poll",
                    str(args.poll),
                    "--files-port",
                    str(_free_port()),
                ],
                cwd=REPO,
                env=_env(),
                stdout=slog,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
            while "being served" not in (tmp / "serve.log").read_text():
                if serve.poll() is not None:
                    raise RuntimeError((tmp / "serve.log").read_text())
                time.sleep(0.2)

        from datetime import datetime

        rows = []
        for label in ("cold run (empty cache)", "warm rerun (nothing changed)", "warm rerun (nothing changed)"):
            t0, t_click = time.monotonic(), datetime.now(UTC)
            run_id = _api_run()
            first = _first_task_start(run_id)
            fr = _wait(run_id)
            wall = time.monotonic() - t0
            assert fr.state.type.value == "COMPLETED", fr.state.message
            rows.append((label, (fr.end_time - fr.start_time).total_seconds(), wall, (first - t_click).total_seconds()))
        result["runs"] = rows

        wlog = open(tmp / "watch.log", "w")
        watch = subprocess.Popen(
            [sys.executable, "-m", "deployments.watch", str(car), "--state", str(tmp / "watch.json")],
            cwd=REPO,
            env=_env(),
            stdout=wlog,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        while "watching" not in (tmp / "watch.log").read_text():
            time.sleep(0.2)
        from prefect.client.schemas.filters import DeploymentFilter, DeploymentFilterId
        from prefect.client.schemas.sorting import FlowRunSort

        dep = _api(lambda c: c.read_deployment_by_name("full-car/on-change"))
        flt = DeploymentFilter(id=DeploymentFilterId(any_=[dep.id]))
        seen = {r.id for r in _api(lambda c: c.read_flow_runs(deployment_filter=flt))}
        lat, lat_run, recomputed, lat_created, lat_started = [], [], [], [], []
        xml = car / "vehicle.xml"
        friction = "0.45"
        for i in range(args.edits):
            new = f"{0.46 + 0.01 * i:.2f}"
            text = xml.read_text()
            t_edit = datetime.now(UTC)
            xml.write_text(text.replace(f'<brake_pad friction="{friction}"/>', f'<brake_pad friction="{new}"/>', 1))
            friction = new
            deadline = time.monotonic() + 180
            run = None
            while run is None and time.monotonic() < deadline:
                runs = _api(
                    lambda c: c.read_flow_runs(deployment_filter=flt, sort=FlowRunSort.EXPECTED_START_TIME_DESC)
                )
                # created after the edit: not a run the previous edit's FMU rebuild triggered
                fresh = [r for r in runs if r.id not in seen and r.created >= t_edit]
                run = fresh[0] if fresh else None
                time.sleep(0.25)
            if run is None:
                raise TimeoutError("no triggered run")
            seen.add(run.id)
            fr = _wait(run.id)
            assert fr.state.type.value == "COMPLETED", fr.state.message
            lat.append((fr.end_time - t_edit).total_seconds())
            lat_created.append((fr.created - t_edit).total_seconds())  # watcher + event + automation
            lat_started.append((fr.start_time - fr.created).total_seconds())  # worker poll + process start
            lat_run.append((fr.end_time - fr.start_time).total_seconds())
            states = _task_states(run.id)
            recomputed.append(sorted(k for k, v in states.items() if v == "Completed" and k != "write-outputs"))
        result.update(
            latency=lat,
            latency_flow_run=lat_run,
            latency_created=lat_created,
            latency_started=lat_started,
            recomputed=recomputed,
        )
        _stop(watch)
        _stop(serve)  # the warm path needs no worker; a run it still had queued must not take the car's lock
        watch = serve = None
        if "--run" in (REPO / "deployments" / "watch.py").read_text():  # a checkout with the warm path
            watch, result["warm"] = _warm_edits(tmp, car, out, args.edits + 1)
        result["process_start_s"] = {
            "import prefect": _process_start_s("import prefect"),
            "import flows.full_car": _process_start_s("import flows.full_car"),
        }
        result["load_end"] = os.getloadavg()
        return result
    finally:
        _stop(watch)
        _stop(serve)
        if server is not None:
            _stop(server)
        shutil.rmtree(tmp, ignore_errors=True)


def _warm_edits(tmp: Path, car: Path, out: Path, n: int):
    """The watcher with ``--run``: ``n`` XML edits, each timed to the end of the flow run it ran [s]."""
    from datetime import datetime

    from prefect.client.schemas.filters import FlowFilter, FlowFilterName, FlowRunFilter, FlowRunFilterStartTime

    log = tmp / "watch-run.log"
    with open(log, "w") as f:
        watch = subprocess.Popen(
            [sys.executable, "-m", "deployments.watch", str(car), "--run", "--out", str(out)]
            + ["--state", str(tmp / "watch-run.json")],
            cwd=REPO,
            env=_env(),
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    while "watching" not in log.read_text():
        if watch.poll() is not None:
            raise RuntimeError(log.read_text())
        time.sleep(0.2)
    xml, latencies, flow_runs, tasks = car / "vehicle.xml", [], [], []
    flows = FlowFilter(name=FlowFilterName(any_=["full-car"]))
    for i in range(n):
        text = xml.read_text()
        old = text.split('<brake_pad friction="', 1)[1].split('"', 1)[0]
        t_edit = datetime.now(UTC)
        xml.write_text(text.replace(f'<brake_pad friction="{old}"/>', f'<brake_pad friction="{0.6 + 0.01 * i:.2f}"/>'))
        runs_filter = FlowRunFilter(start_time=FlowRunFilterStartTime(after_=t_edit))
        deadline, fr = time.monotonic() + 180, None
        while fr is None and time.monotonic() < deadline:
            time.sleep(0.1)
            runs = _api(lambda c, f=runs_filter: c.read_flow_runs(flow_filter=flows, flow_run_filter=f))
            done = [r for r in runs if r.deployment_id is None and r.state and r.state.type.value in FINAL]
            fr = done[0] if done else None
        if fr is None:
            raise TimeoutError(f"no warm run finished after edit {i + 1}: {log.read_text()[-2000:]}")
        assert fr.state.type.value == "COMPLETED", fr.state.message
        latencies.append((fr.end_time - t_edit).total_seconds())
        flow_runs.append((fr.end_time - fr.start_time).total_seconds())
        tasks.append(_task_seconds(fr.id))
    return watch, {"latency": latencies, "flow_run": flow_runs, "tasks": tasks}


def _print_warm(r: dict) -> None:
    if "warm" not in r:
        return
    lat, run = r["warm"]["latency"], r["warm"]["flow_run"]
    warm, warm_run = lat[1:], run[1:]  # the first run in a fresh watcher process pays the lazy imports
    cold = statistics.median(r["latency"])
    print(f"\n{'XML edit -> run finished':<44} {'median':>8} {'min':>8} {'max':>8}")
    print(
        f"{'  triggered (event, worker, new process) [s]':<44} {cold:>8.2f} {min(r['latency']):>8.2f} "
        f"{max(r['latency']):>8.2f}  (n={len(r['latency'])})"
    )
    print(
        f"{'  warm (watcher --run, this process) [s]':<44} {statistics.median(warm):>8.2f} {min(warm):>8.2f} "
        f"{max(warm):>8.2f}  (n={len(warm)}; flow run itself median {statistics.median(warm_run):.2f} s)"
    )
    print(f"{'  first run in a fresh watcher process [s]':<44} {lat[0]:>8.2f}")
    print(f"{'  triggered / warm (medians)':<44} {cold / statistics.median(warm):>8.2f}")
    tasks = r["warm"].get("tasks", [])[1:]
    if tasks:  # the floor: where the warm runs' seconds go, task by task (medians over the warm edits)
        names = sorted({n for t in tasks for n in t}, key=lambda n: -statistics.median(t.get(n, 0.0) for t in tasks))
        print(f"\n{'warm run, task by task (median) [s]':<44}")
        for n in names:
            print(f"  {n:<42} {statistics.median(t.get(n, 0.0) for t in tasks):>8.2f}")
        print(
            f"  {'(edit -> run start: watcher debounce, hashing)':<42} {statistics.median(a - b for a, b in zip(warm, warm_run)):>8.2f}"
        )


def _print_warm_only(runs: list[tuple[str, dict]]) -> None:
    """``--warm-only``: the warm path's edit -> run finished and its tasks, per measured checkout."""
    med = statistics.median
    print(f"{'warm path (watcher --run), XML edit -> run finished':<52} " + " ".join(f"{n:>10}" for n, _ in runs))
    for label, fn in (
        ("  median [s]", lambda w: med(w["latency"][1:])),
        ("  min [s]", lambda w: min(w["latency"][1:])),
        ("  max [s]", lambda w: max(w["latency"][1:])),
        ("  of which the flow run itself, median [s]", lambda w: med(w["flow_run"][1:])),
        ("  first run (cold cache, fresh watcher) [s]", lambda w: w["latency"][0]),
    ):
        print(f"{label:<52} " + " ".join(f"{fn(r['warm']):>10.2f}" for _, r in runs))
    names = sorted(
        {n for _, r in runs for t in r["warm"]["tasks"][1:] for n in t},
        key=lambda n: -med(t.get(n, 0.0) for t in runs[-1][1]["warm"]["tasks"][1:]),
    )
    print("  task by task, median over the warm edits [s]")
    for n in names:
        print(
            f"    {n:<48} " + " ".join(f"{med(t.get(n, 0.0) for t in r['warm']['tasks'][1:]):>10.2f}" for _, r in runs)
        )
    for name, r in runs:
        print(
            f"  {name}: n = {len(r['warm']['latency']) - 1}; load average {r['load_start'][0]:.1f} -> {r['load_end'][0]:.1f}"
        )


def _print_one(r: dict) -> None:
    print(f"{'case':<40} {'flow run [s]':>12} {'Run->done [s]':>14} {'Run->1st task [s]':>18}")
    for label, d, wall, tt in r["runs"]:
        print(f"{label:<40} {d:>12.2f} {wall:>14.2f} {tt:>18.2f}")
    print(f"{'warm / cold (flow run)':<40} {r['runs'][1][1] / r['runs'][0][1]:>12.3f}")
    lat, lat_run = r["latency"], r["latency_flow_run"]
    print(f"\n{'XML edit -> triggered run finished':<40} {'median':>8} {'min':>8} {'max':>8}  (n={len(lat)})")
    print(f"{'  edit-to-finished latency [s]':<40} {statistics.median(lat):>8.2f} {min(lat):>8.2f} {max(lat):>8.2f}")
    print(
        f"{'  of which the flow run itself [s]':<40} {statistics.median(lat_run):>8.2f} {min(lat_run):>8.2f} "
        f"{max(lat_run):>8.2f}"
    )
    for label, key in (
        ("  edit -> run created (watcher, event) [s]", "latency_created"),
        ("  created -> flow running (worker) [s]", "latency_started"),
    ):
        x = r[key]
        print(f"{label:<40} {statistics.median(x):>8.2f} {min(x):>8.2f} {max(x):>8.2f}")
    print(f"  stages recomputed per edit: {r['recomputed'][0]}")
    for what, t in r["process_start_s"].items():
        print(f"  fresh interpreter + {what}: {t:.2f} s (median of 3)")
    _print_warm(r)


def _print_side_by_side(before: dict, after: dict, ref: str) -> None:
    def med(x):
        return statistics.median(x)

    rows = [(label, b[0], a[0], b[1], a[1], b[2], a[2]) for (label, *b), (_, *a) in zip(before["runs"], after["runs"])]
    print(f"{'case':<36} {'flow run [s]':>21} {'Run->done [s]':>21} {'Run->1st task [s]':>21}")
    print(f"{'':<36} {'before':>10} {'after':>10} {'before':>10} {'after':>10} {'before':>10} {'after':>10}")
    for label, *v in rows:
        print(f"{label:<36} " + " ".join(f"{x:>10.2f}" for x in v))
    print(
        f"{'XML edit -> run finished, median':<36} {med(before['latency_flow_run']):>10.2f} "
        f"{med(after['latency_flow_run']):>10.2f} {med(before['latency']):>10.2f} {med(after['latency']):>10.2f}"
    )
    for label, key in (
        ("  of which edit -> run created", "latency_created"),
        ("  created -> running", "latency_started"),
    ):
        print(f"{label:<36} {'':>21} {med(before[key]):>10.2f} {med(after[key]):>10.2f}")
    for name, r in (("before", before), ("after", after)):
        print(
            f"  {name}: edit-to-finished min {min(r['latency']):.2f} max {max(r['latency']):.2f} s (n={len(r['latency'])}); "
            f"recomputed {r['recomputed'][0]}; load average {r['load_start'][0]:.1f} -> {r['load_end'][0]:.1f}"
        )
    for what in after["process_start_s"]:
        print(
            f"  fresh interpreter + {what}: before {before['process_start_s'][what]:.2f} s, "
            f"after {after['process_start_s'][what]:.2f} s"
        )
    print(f"  before = {ref}, after = this checkout")
    _print_warm(after)


def _export(ref: str, dest: Path) -> Path:
    """The tree of git revision ``ref`` in ``dest``, with this checkout's built FMUs copied in."""
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", ref], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    for fmus in (REPO / "data" / "cars").glob("*/fmus"):
        target = dest / fmus.relative_to(REPO)
        if target.parent.is_dir():
            shutil.copytree(fmus, target, dirs_exist_ok=True)
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edits", type=int, default=3)
    ap.add_argument("--poll", type=float, default=1.0, help="runner / worker poll interval [s]")
    ap.add_argument(
        "--mode",
        choices=["serve", "worker"],
        default="worker",
        help="worker: process work pool + prefect.yaml + worker (the team setup); serve: one "
        "deployments.serve process (default: %(default)s)",
    )
    ap.add_argument("--port", type=int, default=0, help="port of the private Prefect server (default: a free one)")
    ap.add_argument("--baseline", help="also measure this git revision first and print both side by side")
    ap.add_argument(
        "--warm-only",
        action="store_true",
        help="only the warm path (watcher --run): a cold run, then the edits; no worker, no triggered runs",
    )
    ap.add_argument("--repo", help=argparse.SUPPRESS)  # the checkout measured (set by --baseline)
    ap.add_argument("--json", help=argparse.SUPPRESS)  # write the result here (set by --baseline)
    args = ap.parse_args(argv)
    if args.baseline:
        with tempfile.TemporaryDirectory(prefix="carparam-bench-base-") as tmp:
            base = _export(args.baseline, Path(tmp) / "repo")
            res = Path(tmp) / "before.json"
            subprocess.run(
                [sys.executable, __file__, "--repo", str(base), "--json", str(res), "--mode", args.mode]
                + ["--poll", str(args.poll), "--edits", str(args.edits), "--port", str(args.port)]
                + (["--warm-only"] if args.warm_only else []),
                check=True,
            )
            before = json.loads(res.read_text())
        after = measure(args)
        if args.warm_only:
            print(
                f"\nbench_operations --warm-only (server timestamps; before = {args.baseline}, after = this checkout)\n"
            )
            _print_warm_only([("before", before), ("after", after)])
            return 0
        print("\nafter (this checkout):\n")
        _print_one(after)
        print(f"\nbench_operations ({args.mode}, poll {args.poll:g} s; server timestamps; 2-core shared machine)\n")
        _print_side_by_side(before, after, args.baseline)
        return 0
    result = measure(args)
    if args.json:
        Path(args.json).write_text(json.dumps(result))
    if args.warm_only:
        _print_warm_only([("this checkout", result)])
        return 0
    print(f"\nbench_operations ({args.mode}, poll {args.poll:g} s; server timestamps)\n")
    _print_one(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
