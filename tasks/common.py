"""Prefect-only helpers of the stage task: UI artifacts (tables, links, markdown).

Artifacts are published only inside a Prefect run (a plain ``task.fn()`` call publishes nothing).
Keys follow ``<car>-<stage>-<what>`` (lowercase letters, digits and dashes).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["publish_table", "publish_markdown", "publish_link", "artifact_key"]


def _in_prefect_run() -> bool:
    """True inside a flow or task run (UI artifacts are published only there, not for ``task.fn()``)."""
    from prefect.context import FlowRunContext, TaskRunContext

    return TaskRunContext.get() is not None or FlowRunContext.get() is not None


def artifact_key(*parts: str) -> str:
    """A valid Prefect artifact key from its parts (``<car>-<stage>-<what>``)."""
    key = "-".join(parts).lower().replace("_", "-")
    return "".join(ch for ch in key if ch.isalnum() or ch == "-")[:100]


def publish_table(car: str, stage: str, params: dict) -> None:
    """A Prefect table artifact ``<car>-<stage>-parameters`` from a published parameter table."""
    if not _in_prefect_run():
        return
    from prefect.artifacts import create_table_artifact

    rows = []
    for name, p in params.items():
        v = p["value"]
        if isinstance(v, list):
            v = f"[{len(v)} values]"
        elif isinstance(v, float):
            v = float(f"{v:.6g}")
        rows.append({"parameter": name, "value": v, "unit": p.get("unit", "")})
    create_table_artifact(
        key=artifact_key(car, stage, "parameters"), table=rows, description=f"{car}: {stage} stage parameters"
    )


def publish_markdown(car: str, what: str, markdown: str, description: str = "") -> None:
    if not _in_prefect_run():
        return
    from prefect.artifacts import create_markdown_artifact

    create_markdown_artifact(key=artifact_key(car, what), markdown=markdown, description=description)


def publish_link(car: str, stage: str, what: str, path: Path, description: str = "") -> None:
    """A Prefect link artifact pointing at a file of the run (figure, table)."""
    if not _in_prefect_run():
        return
    from prefect.artifacts import create_link_artifact

    from carparam.runs.links import link_url

    create_link_artifact(
        key=artifact_key(car, stage, what), link=link_url(path), link_text=Path(path).name, description=description
    )
