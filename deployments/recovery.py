"""No run lost to a crash: two Prefect automations that find crashed and zombie runs and rerun them once.

    python -m deployments.recovery [--zombie-after SECONDS]   # create or update them (the worker does it at start)

Prefect's own mechanisms, on the server:

* **zombie -> Crashed**: every flow run's process sends a ``prefect.flow-run.heartbeat`` event every
  ``PREFECT_FLOWS_HEARTBEAT_FREQUENCY`` seconds (default 180, at least 30). A proactive automation
  marks a carparam run (tag ``carparam``) Crashed when no heartbeat and no final state followed its
  last heartbeat within ``zombie_after_s`` (a flow process killed together with its worker, a machine
  that went down: the run would otherwise stay Running for ever).
* **Crashed -> rerun once**: a reactive automation sets a carparam run that crashed on its first
  attempt (``prefect.run-count`` 1: its process killed, its worker killed with it, or marked above)
  back to Scheduled, as ``prefect flow-run retry`` does; a worker of its pool picks it up and runs it
  again with the same parameters (the same flow run, attempt 2), so the car's outputs catch up with
  the inputs the crashed run was started for. Stages finished before the crash come from the cache,
  finished sweep chunks and the aero training's checkpoint are resumed. A second crash of the same
  run is left Crashed (no loop), for a person to look at.

A run whose process crashed while its worker lived is marked Crashed by the worker at once
("Flow run infrastructure exited with non-zero status code -9"), so only the rerun applies.
"""

from __future__ import annotations

import argparse
import os
import sys

__all__ = ["RECOVERY", "ZOMBIE", "RERUN", "default_zombie_after_s", "recovery_automations", "ensure_recovery"]

TAG = "carparam"  # the tag of every carparam deployment (deployments/prefect.yaml, deployments.serve)
ZOMBIE = "carparam: a run without heartbeat is crashed"
RERUN = "carparam: a crashed run is rerun once"
RECOVERY = (ZOMBIE, RERUN)
FINAL = ("Completed", "Failed", "Cancelled", "Crashed")


def default_zombie_after_s() -> float:
    """Three heartbeat intervals (``PREFECT_FLOWS_HEARTBEAT_FREQUENCY``) [s]: two beats may be late."""
    from prefect.settings import get_current_settings

    return 3.0 * float(get_current_settings().flows.heartbeat_frequency or 180)


def recovery_automations(zombie_after_s: float) -> list:
    """The two automations (``AutomationCore``), as the module docstring describes them."""
    from datetime import timedelta

    from prefect.client.schemas.objects import StateType
    from prefect.events.actions import ChangeFlowRunState
    from prefect.events.schemas.automations import AutomationCore, EventTrigger, Posture

    tagged = {"prefect.resource.id": f"prefect.tag.{TAG}", "prefect.resource.role": "tag"}
    zombie = AutomationCore(
        name=ZOMBIE,
        description=f"A carparam flow run with no heartbeat for {zombie_after_s:g} s is marked Crashed.",
        trigger=EventTrigger(
            posture=Posture.Proactive,
            after={"prefect.flow-run.heartbeat"},
            expect={"prefect.flow-run.heartbeat", *(f"prefect.flow-run.{s}" for s in FINAL)},
            match={"prefect.resource.id": "prefect.flow-run.*"},
            match_related=tagged,
            for_each={"prefect.resource.id"},
            threshold=1,
            within=timedelta(seconds=zombie_after_s),
        ),
        actions=[
            ChangeFlowRunState(
                state=StateType.CRASHED,
                message=f"no heartbeat for {zombie_after_s:g} s: its process is gone (carparam recovery)",
                force=True,
            )
        ],
    )
    rerun = AutomationCore(
        name=RERUN,
        description="A carparam flow run that crashed on its first attempt is scheduled again (once).",
        trigger=EventTrigger(
            posture=Posture.Reactive,
            expect={"prefect.flow-run.Crashed"},
            match={"prefect.resource.id": "prefect.flow-run.*", "prefect.run-count": "1"},
            match_related=tagged,
            threshold=1,
            within=timedelta(0),
        ),
        actions=[
            ChangeFlowRunState(
                state=StateType.SCHEDULED,
                message="rerun after a crash (carparam recovery: once)",
                force=True,
            )
        ],
    )
    return [zombie, rerun]


def _definition(automation) -> dict:
    """What an automation does (trigger without its id, actions, description), comparable across the API."""

    def norm(v):
        if isinstance(v, dict):
            return {k: norm(x) for k, x in v.items() if k != "id"}
        if isinstance(v, list):
            items = [norm(x) for x in v]
            return sorted(items) if all(isinstance(x, str) for x in items) else items  # sets (after, expect)
        return v

    keys = {"description", "enabled", "trigger", "actions", "actions_on_trigger", "actions_on_resolve"}
    return norm(automation.model_dump(mode="json", include=keys))


def ensure_recovery(zombie_after_s: float | None = None) -> str:
    """Create the automations on the server, or update them to these definitions; one line saying so."""
    import anyio
    from prefect.client.orchestration import get_client
    from prefect.settings import get_current_settings

    after = default_zombie_after_s() if zombie_after_s is None else float(zombie_after_s)
    beat = float(get_current_settings().flows.heartbeat_frequency or 180)
    if after <= beat:
        raise ValueError(
            f"zombie_after = {after:g} s is not longer than the heartbeat interval PREFECT_FLOWS_HEARTBEAT_FREQUENCY = "
            f"{beat:g} s; expected more (e.g. {3 * beat:g} s): every run would be crashed between two heartbeats"
        )

    async def go() -> list[str]:
        done = []
        async with get_client() as client:
            for automation in recovery_automations(after):
                found = await client.read_automations_by_name(automation.name)
                for extra in found[1:]:  # one of each name
                    await client.delete_automation(extra.id)
                if found and _definition(found[0]) == _definition(automation):
                    # left as it is: an update would reset the proactive trigger's state, and a zombie
                    # whose last heartbeat came before a worker's restart would never be found
                    done.append("in place")
                elif found:
                    await client.update_automation(found[0].id, automation)
                    done.append("updated")
                else:
                    await client.create_automation(automation)
                    done.append("created")
        return done

    states = anyio.run(go)
    return (
        f"recovery automations {'/'.join(sorted(set(states)))}: a carparam run without heartbeat for {after:g} s "
        "is crashed, a crashed run is rerun once"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m deployments.recovery", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--zombie-after",
        type=float,
        default=None,
        metavar="SECONDS",
        help="seconds without heartbeat before a run is crashed (default: 3 x PREFECT_FLOWS_HEARTBEAT_FREQUENCY)",
    )
    args = ap.parse_args(argv)
    if not os.environ.get("PREFECT_API_URL"):
        print("carparam recovery: error: PREFECT_API_URL is not set (start a server: make server)", file=sys.stderr)
        return 2
    try:
        print(f"carparam recovery: {ensure_recovery(args.zombie_after)}", flush=True)
    except ValueError as exc:
        print(f"carparam recovery: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
