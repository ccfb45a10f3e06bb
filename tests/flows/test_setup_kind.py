"""One set-up at a time: ``make serve`` refuses the worker set-up's deployments and ``make deploy`` the
served ones, each saying how to switch (a real Prefect server; deployments of a test flow)."""

from __future__ import annotations

import pytest

from deployments.setup_kind import other_setup_message

pytestmark = pytest.mark.slow


def _apply(name: str, **apply_args) -> None:
    """Create deployment ``name`` of the test flow (the sync call of Prefect's sync/async methods)."""
    from prefect.deployments.runner import RunnerDeployment

    from tests.flows.sample_flows import noop

    dep = noop.to_deployment(name=name)
    assert isinstance(dep, RunnerDeployment)
    dep.apply(**apply_args)


def test_each_set_up_refuses_the_others_deployments(prefect_server):
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.actions import WorkPoolCreate

    served = {"setup-kind-test": ("served",)}
    pooled = {"setup-kind-test": ("pooled",)}
    assert other_setup_message("serve", served) is None and other_setup_message("worker", pooled) is None  # none yet
    _apply("served")  # as make serve creates them: no work pool
    with get_client(sync_client=True) as client:
        client.create_work_pool(WorkPoolCreate(name="setup-kind-pool", type="process"), overwrite=True)
    _apply("pooled", work_pool_name="setup-kind-pool")  # as prefect deploy does
    both = {"setup-kind-test": ("served", "pooled")}

    to_serve = other_setup_message("serve", both)
    assert to_serve is not None and to_serve.startswith(
        "the worker set-up's deployments are on this server: setup-kind-test/pooled (work pool 'setup-kind-pool')."
    )
    assert "prefect deployment delete setup-kind-test/pooled), then make serve" in to_serve
    to_deploy = other_setup_message("worker", both)
    assert to_deploy is not None and to_deploy.startswith(
        "served deployments (make serve) are on this server: setup-kind-test/served."
    )
    assert "prefect deployment delete setup-kind-test/served), then make deploy" in to_deploy
    # each kind alone is free for itself
    assert other_setup_message("serve", served) is None and other_setup_message("worker", pooled) is None
