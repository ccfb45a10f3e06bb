"""Sweeps on a real, standing Dask cluster (scheduler + 2 workers on 127.0.0.1) give the local results."""

from __future__ import annotations

import functools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests import processes

pytestmark = pytest.mark.slow

DASK = str(Path(sys.executable).with_name("dask"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=15)
    except ProcessLookupError:
        pass
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes (1 thread each); yields the address."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path_factory.mktemp("dask")
    procs: list = []
    popen = functools.partial(
        subprocess.Popen, start_new_session=True, stdin=subprocess.DEVNULL, stderr=subprocess.STDOUT
    )
    try:
        procs.append(
            popen(
                [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                stdout=open(logs / "scheduler.log", "wb"),
            )
        )
        for k in range(2):
            procs.append(
                popen(
                    [
                        DASK,
                        "worker",
                        address,
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--memory-limit",
                        "3GB",
                    ],
                    stdout=open(logs / f"worker{k}.log", "wb"),
                )
            )
        for p, what in zip(procs, ("dask scheduler", "dask worker", "dask worker")):
            processes.track(p, what)  # stopped on SIGTERM / SIGINT of pytest too
        deadline = time.monotonic() + 90
        while True:
            try:
                with Client(address, timeout="5s") as client:
                    if len(client.scheduler_info(n_workers=-1)["workers"]) >= 2:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"dask cluster did not come up in 90 s; logs in {logs}")
            time.sleep(1.0)
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)
            processes.untrack(p)


def test_suspension_sweep_on_dask_equals_local(dask_cluster, reference_car_built):
    import pandas as pd

    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car
    from carparam.suspension import SweepSpec, run_sweep, sweep_cases

    car = load_car(reference_car_built)
    exp = car.experiment("suspension_front")
    mapping = read_experiment_mapping(exp["mapping"])
    spec = SweepSpec.from_options(car.stage_options("suspension")["front"], where="test")
    cases = sweep_cases(spec)
    local = run_sweep(exp["fmu"], cases, mapping, n_jobs=1)
    remote = run_sweep(exp["fmu"], cases, mapping, dask_address=dask_cluster, chunk_size=7)
    pd.testing.assert_frame_equal(local, remote, check_exact=True)
    assert len(local) == len(cases) * spec.ramp_points


def test_aero_training_data_on_dask_equals_local(dask_cluster, reference_car_built):
    import pandas as pd

    from carparam.aero import TrainingDataOptions, generate_training_data, read_aero_map
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.car import load_car

    car = load_car(reference_car_built)
    exp = car.experiment("aero_map")
    mapping = read_experiment_mapping(exp["mapping"])
    opt = TrainingDataOptions.from_options(car.stage_options("aero_training_data"))
    axes = read_aero_map(car.vehicle_xml).axes
    local = generate_training_data(exp["fmu"], mapping, opt, n_jobs=1, chunk_size=3000, domain=axes)
    remote = generate_training_data(exp["fmu"], mapping, opt, dask_address=dask_cluster, chunk_size=3000, domain=axes)
    pd.testing.assert_frame_equal(local, remote, check_exact=True)
    assert len(local) == 7000 + 16384  # map nodes in the box + Sobol points


def test_full_car_flow_with_dask_address_gives_the_local_parameters(dask_cluster, short_run_copy, tmp_path):
    from flows.full_car import full_car

    # the local run: the session's cold run of this car (tests/flows/shared_run.py); the Dask run is
    # cold too, into an output root of its own
    a = short_run_copy.out / short_run_copy.car.name / "parameters.json"
    b = full_car(car=str(short_run_copy.car), out=str(tmp_path / "dask"), dask_address=dask_cluster)
    pa = json.loads(a.read_text())["stages"]
    pb = json.loads(Path(b["json"]).read_text())["stages"]
    for stage in ("suspension", "aero"):
        assert pa[stage] == pb[stage] or stage == "aero" and _same_except_network(pa[stage], pb[stage])


def _same_except_network(a: dict, b: dict) -> bool:
    return {k: v for k, v in a.items() if k != "network"} == {k: v for k, v in b.items() if k != "network"}


def test_unreachable_dask_address_fails_fast_with_a_clear_message(reference_car_built):
    from carparam.errors import FmuError
    from carparam.fmu.batch import BatchCase, run_batch

    port = _free_port()  # nothing listens there
    fmu = reference_car_built / "fmus" / "static.fmu"
    t0 = time.monotonic()
    with pytest.raises(FmuError, match=rf"Dask scheduler at tcp://127\.0\.0\.1:{port} did not answer within 3 s"):
        run_batch(fmu, [BatchCase()], output=["total_mass"], dask_address=f"tcp://127.0.0.1:{port}", dask_timeout_s=3.0)
    assert time.monotonic() - t0 < 30
