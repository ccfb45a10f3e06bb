"""The work pool's worker, stopping cleanly: the first SIGTERM or SIGINT stops it taking new runs at once.

    python -m deployments.worker [--pool carparam] [--limit 1]

``prefect worker start`` answers a first SIGTERM by raising KeyboardInterrupt in its own event loop,
which can take a while to land (measured: two workers kept taking new runs for over 60 s). Here the
signal sets a flag the polling checks before every query, so no run is taken after it; the runs in
progress finish, then the worker exits 0. A second signal stops at once (the runs in progress are
cancelled and crash, as with ``prefect worker start``'s second signal).

At start it creates (or updates) the recovery automations of :mod:`deployments.recovery`: a run
whose process died (with the worker or alone) is found and rerun once (``--zombie-after``).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("PREFECT_HOME", str(REPO / ".prefect"))

__all__ = ["main"]


def _worker_class():
    from prefect.workers.process import ProcessWorker

    class StoppingWorker(ProcessWorker):
        """A process worker whose polling takes nothing once :attr:`stopping` is set."""

        stopping = False

        async def get_and_submit_flow_runs(self):
            if self.stopping:
                return []
            return await super().get_and_submit_flow_runs()

    return StoppingWorker


async def _run(pool: str, limit: int) -> int:
    import anyio

    worker = _worker_class()(work_pool_name=pool, limit=limit)
    with anyio.open_signal_receiver(signal.SIGTERM, signal.SIGINT) as signals:
        async with anyio.create_task_group() as tg:
            tg.start_soon(worker.start)
            async for signum in signals:
                if worker.stopping:  # the second signal: now
                    print(f"carparam worker: {signal.Signals(signum).name} again: stopping now", flush=True)
                    break
                worker.stopping = True
                busy = worker.limiter.borrowed_tokens if worker._limiter is not None else 0
                print(
                    f"carparam worker: {signal.Signals(signum).name}: taking no new runs; {busy} in progress "
                    "finish first (a second signal stops now)",
                    flush=True,
                )
                tg.start_soon(_stop_when_idle, worker, tg.cancel_scope)
            tg.cancel_scope.cancel()
    print("carparam worker: stopped", flush=True)
    return 0


async def _stop_when_idle(worker, scope) -> None:
    import anyio

    while worker._limiter is not None and worker.limiter.borrowed_tokens > 0:
        await anyio.sleep(0.5)
    scope.cancel()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m deployments.worker", description=__doc__.splitlines()[0])
    ap.add_argument("--pool", default="carparam", help="work pool (default: %(default)s)")
    ap.add_argument("--limit", type=int, default=1, help="flow runs at a time (default: %(default)s)")
    ap.add_argument(
        "--zombie-after",
        type=float,
        default=None,
        metavar="SECONDS",
        help="a run without heartbeat for this long is crashed and rerun once "
        "(default: 3 x PREFECT_FLOWS_HEARTBEAT_FREQUENCY; docs/operations.md)",
    )
    args = ap.parse_args(argv)
    if not os.environ.get("PREFECT_API_URL"):
        print("carparam worker: error: PREFECT_API_URL is not set (start a server: make server)", file=sys.stderr)
        return 2
    from deployments.recovery import ensure_recovery
    from deployments.server import talking_to

    print(f"carparam worker: {talking_to()}", flush=True)
    try:
        print(f"carparam worker: {ensure_recovery(args.zombie_after)}", flush=True)
    except ValueError as exc:
        print(f"carparam worker: error: {exc}", file=sys.stderr)
        return 2
    import anyio

    return anyio.run(_run, args.pool, args.limit)


if __name__ == "__main__":
    sys.exit(main())
