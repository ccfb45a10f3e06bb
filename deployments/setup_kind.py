"""One set-up at a time: the served deployments (``make serve``) or the work pool's (``prefect deploy``).

Both set-ups create the same deployments of the ``full-car`` flow (``full-car``, ``nightly``,
``on-change``) on the server. Served ones have no work pool: the serving process runs their runs. The
worker set-up's have the pool ``carparam``: a worker runs them. Starting one set-up over the other's
deployments takes them over (served runs then crash: "Downloading flow code from storage at None"), and
stopping ``serve`` pauses their schedules and deletes their scheduled runs. So each set-up first
checks the server and refuses, saying how to switch:

    python -m deployments.setup_kind serve    # what make serve checks (deployments.serve does it too)
    python -m deployments.setup_kind worker   # what make deploy checks before prefect deploy

Exit status 0: free for that set-up; 3: the other set-up's deployments are there (the message lists them).
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["DEPLOYMENTS", "other_setup_message", "main"]

#: the deployments both set-ups create: flow name -> deployment names
DEPLOYMENTS: dict[str, tuple[str, ...]] = {"full-car": ("full-car", "nightly", "on-change")}
EXIT_OTHER = 3


def _existing(deployments: dict) -> dict[str, str | None]:
    """``flow/deployment`` -> its work pool (None: served) for those that exist on the server."""
    from prefect.client.orchestration import get_client
    from prefect.exceptions import ObjectNotFound

    found: dict[str, str | None] = {}
    with get_client(sync_client=True) as client:
        for flow, names in deployments.items():
            for name in names:
                try:
                    d = client.read_deployment_by_name(f"{flow}/{name}")
                except ObjectNotFound:
                    continue
                found[f"{flow}/{name}"] = d.work_pool_name
    return found


def other_setup_message(kind: str, deployments: dict = DEPLOYMENTS) -> str | None:
    """Why set-up ``kind`` (``"serve"`` or ``"worker"``) must not start here, or None when it may.

    The deployments of the other kind on the server (``PREFECT_API_URL``) are named, with how to switch.
    """
    if kind not in ("serve", "worker"):
        raise ValueError(f"kind = {kind!r}; expected 'serve' or 'worker'")
    found = _existing(deployments)
    if kind == "serve":
        other = {k: pool for k, pool in found.items() if pool}
        if not other:
            return None
        names = ", ".join(f"{k} (work pool {pool!r})" for k, pool in other.items())
        return (
            f"the worker set-up's deployments are on this server: {names}. make serve would take them over "
            "(and pause their schedules when it stops). Keep the worker set-up (python -m deployments.worker --pool "
            "carparam), or switch: stop the worker, delete them ("
            + "; ".join(f"prefect deployment delete {k}" for k in other)
            + "), then make serve (docs/operations.md)"
        )
    served = [k for k, pool in found.items() if not pool]
    if not served:
        return None
    return (
        f"served deployments (make serve) are on this server: {', '.join(served)}. Deploying the worker "
        "set-up over them would take them over. Keep make serve, or switch: stop make serve (Ctrl-C), delete "
        "them (" + "; ".join(f"prefect deployment delete {k}" for k in served) + "), then make deploy "
        "(docs/operations.md)"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m deployments.setup_kind", description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=["serve", "worker"], help="the set-up about to start")
    args = ap.parse_args(argv)
    message = other_setup_message(args.kind)
    if message:
        print(f"carparam {args.kind}: error: {message}", file=sys.stderr)
        return EXIT_OTHER
    return 0


if __name__ == "__main__":
    sys.exit(main())
