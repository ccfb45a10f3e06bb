"""Progress of long sweeps: a tqdm bar in the terminal and a Prefect progress artifact in the UI."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from typing import Any

__all__ = ["task_progress"]


@contextmanager
def task_progress(car: str, stage: str, total: int, *, what: str = "runs", min_interval_s: float = 0.5):
    """Yield ``progress(done, total)`` for :func:`carparam.fmu.batch.run_batch`.

    Updates a terminal progress bar and, at most every ``min_interval_s``, the Prefect progress
    artifact ``<car>-<stage>-progress`` (shown on the flow run's page in the UI).
    """
    from tqdm import tqdm

    bar = tqdm(
        total=total, desc=f"{car} {stage}", unit=what, file=sys.stderr, leave=False, disable=None
    )  # disabled when stderr is not a terminal
    artifact_id = None
    last = 0.0
    update_progress_artifact: Callable[..., Any] | None = None
    try:
        from prefect.artifacts import create_progress_artifact, update_progress_artifact
        from prefect.context import FlowRunContext, TaskRunContext

        if TaskRunContext.get() is None and FlowRunContext.get() is None:
            raise LookupError("not inside a Prefect run")  # a plain call: no temporary server
        artifact_id = create_progress_artifact(
            progress=0.0,
            key=f"{car}-{stage}-progress".lower().replace("_", "-"),
            description=f"{stage}: {total} {what}",
        )
    except Exception:  # outside a Prefect run (plain function call): terminal bar only
        artifact_id = None

    def progress(done: int, total_: int) -> None:
        nonlocal last
        bar.n = done
        bar.refresh()
        now = time.monotonic()
        if (
            artifact_id is not None
            and update_progress_artifact is not None
            and (now - last >= min_interval_s or done >= total_)
        ):
            last = now
            try:
                update_progress_artifact(artifact_id=artifact_id, progress=100.0 * done / max(total_, 1))
            except Exception:
                pass

    try:
        yield progress
    finally:
        bar.close()
