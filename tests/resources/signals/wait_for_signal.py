"""Run by tests/flows/test_no_leftover_processes.py only (not collected: no test_ prefix): with the
session's Prefect server and a Dask cluster up, write their process ids, then wait for a signal."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from tests.flows.test_dask import dask_cluster  # noqa: F401 - the fixture


def test_wait(prefect_server, dask_cluster):  # noqa: F811
    from tests import processes

    ready = Path(os.environ["CARPARAM_TEST_READY"])
    ready.write_text(json.dumps({"groups": list(processes._TRACKED), "server": prefect_server, "dask": dask_cluster}))
    time.sleep(600)
