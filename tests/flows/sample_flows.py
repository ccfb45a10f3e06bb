"""Small Prefect flows the deployment tests deploy (a module of its own: a worker imports it by its
entrypoint, and the test modules import it, and so Prefect, only when a test runs, not at collection)."""

from __future__ import annotations

import time

from prefect import flow


@flow(name="setup-kind-test")
def noop() -> None:
    pass


@flow(name="worker-stop-test")
def sleepy(seconds: float = 0.0) -> None:
    time.sleep(seconds)
