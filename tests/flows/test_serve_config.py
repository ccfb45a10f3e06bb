"""``make serve`` schedules every car of the serve configuration (default: every car under data/cars/)."""

from __future__ import annotations

from deployments.config import read_serve_config
from deployments.serve import build_deployments


def test_every_configured_car_gets_its_nightly_schedule(repo_root):
    cfg = read_serve_config()
    deps = {
        d.name: d
        for d in build_deployments(
            cars=[str(c) for c in cfg["cars"]], out=str(cfg["out"]), cron=cfg["cron"], timezone=cfg["timezone"]
        )
    }
    assert set(deps) == {"full-car", "nightly", "on-change"}
    nightly = deps["nightly"].schedules
    assert sorted((s.parameters["car"], s.schedule.cron) for s in nightly) == [
        (str(repo_root / "data" / "cars" / "f3-ref"), "0 2 * * *"),
        (str(repo_root / "data" / "cars" / "f3-ref-hybrid"), "0 2 * * *"),
        (str(repo_root / "data" / "cars" / "gt-ref"), "0 2 * * *"),
    ]
    props = deps["full-car"]._parameter_openapi_schema.properties
    assert all(p.get("description") for p in props.values())
