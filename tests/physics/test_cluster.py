"""The Dask address check (carparam.runs.cluster) and its use before the first stage of the flow."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

import pytest

from carparam.errors import CarparamError
from carparam.runs.cluster import (
    DaskAddress,
    DaskAddressError,
    DaskSchedulerUnreachable,
    check_dask_scheduler,
    parse_dask_address,
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_parse_well_formed_addresses():
    assert parse_dask_address("tcp://10.0.0.5:8786") == DaskAddress("tcp", "10.0.0.5", 8786)
    assert parse_dask_address(" tls://sched.example:9000 ") == DaskAddress("tls", "sched.example", 9000)
    assert str(parse_dask_address("tcp://[::1]:8786")) == "tcp://[::1]:8786"


@pytest.mark.parametrize(
    "address, match",
    [
        ("", "is empty"),
        ("localhost:8786", "has no scheme"),
        ("http://host:8786", "scheme 'http' is not one of tcp, tls"),
        ("tcp://host", "has no port"),
        ("tcp://host:port", "port is not a number in 1..65535"),
        ("tcp://host:99999", "port is not a number in 1..65535"),
        ("tcp://:8786", "has no host"),
        ("tcp://host:8786/x", "has a path or query"),
    ],
)
def test_malformed_addresses_one_message(address, match):
    with pytest.raises(DaskAddressError, match=match) as exc:
        parse_dask_address(address)
    assert isinstance(exc.value, CarparamError) and "expected tcp://HOST:PORT" in str(exc.value)


def test_nothing_listening_is_unreachable_quickly():
    port = _free_port()
    t0 = time.monotonic()
    with pytest.raises(
        DaskSchedulerUnreachable,
        match=rf"Dask scheduler at tcp://127\.0\.0\.1:{port} not "
        r"reachable within 2 s \(ConnectionRefusedError",
    ):
        check_dask_scheduler(f"tcp://127.0.0.1:{port}", timeout_s=2.0)
    assert time.monotonic() - t0 < 5


@pytest.mark.slow  # starts the flow command or a Dask scheduler (5-10 s)
def test_a_port_that_is_not_a_dask_scheduler_is_refused():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    port = srv.getsockname()[1]
    stop = threading.Event()

    def accept():  # accept and stay silent, like a foreign service
        conns = []
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                conns.append(srv.accept()[0])
            except OSError:
                pass
        for c in conns:
            c.close()

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    try:
        t0 = time.monotonic()
        with pytest.raises(DaskSchedulerUnreachable, match="accepts connections but no Dask scheduler answered"):
            check_dask_scheduler(f"tcp://127.0.0.1:{port}", timeout_s=2.0)
        assert time.monotonic() - t0 < 15
    finally:
        stop.set()
        t.join(5)
        srv.close()


def test_a_real_scheduler_passes():
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1", dashboard_address=":0"
    ) as cluster:
        assert check_dask_scheduler(cluster.scheduler_address, timeout_s=10.0).port == int(
            cluster.scheduler_address.rsplit(":", 1)[1]
        )


@pytest.mark.parametrize(
    "address, message",
    [
        ("localhost:8786", "carparam: error: dask_address = 'localhost:8786' has no scheme"),
        ("tcp://127.0.0.1:{free_port}", "not reachable within 5 s"),
    ],
    ids=["no-scheme", "unreachable"],
)
@pytest.mark.slow  # starts the flow command or a Dask scheduler (5-10 s)
def test_flow_command_stops_before_any_stage(address, message, repo_root, tmp_path):
    # the port is picked when the test runs: test ids stay the same in every pytest-xdist worker
    address = address.format(free_port=_free_port())
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "flows.full_car",
            "--car",
            str(repo_root / "data/cars/f3-ref"),
            "--out",
            str(out),
            "--dask-address",
            address,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=repo_root,
    )
    assert proc.returncode == 1
    assert message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not out.exists()  # no stage ran


@pytest.mark.slow  # starts a Prefect flow (about 5 s)
def test_flow_body_checks_before_reading_the_car(tmp_path):
    from flows.full_car import full_car

    # a car folder that does not exist: the address error comes first, so nothing else was attempted
    with pytest.raises(DaskAddressError, match="'tcp://nohost' has no port"):
        full_car.fn(car=str(tmp_path / "no-car"), out=str(tmp_path / "out"), dask_address="tcp://nohost")
    assert not (tmp_path / "out").exists()
