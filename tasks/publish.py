"""The last task of the flow: the workbook, the JSON and the run's summary artifact."""

from __future__ import annotations

from prefect import task

from tasks.common import publish_link, publish_markdown

__all__ = ["write_outputs_task"]


def _summary_markdown(car: str, stages: list[dict]) -> str:
    lines = [f"# {car}: parameters", ""]
    for s in stages:
        lines += [f"## {s['stage']}", "", "| parameter | value | unit |", "|---|---|---|"]
        for name, p in s["parameters"].items():
            v = p["value"]
            v = f"[{len(v)} values]" if isinstance(v, list) else (f"{v:.6g}" if isinstance(v, float) else v)
            lines.append(f"| {name} | {v} | {p.get('unit', '')} |")
        lines.append("")
    return "\n".join(lines)


@task(name="write-outputs")
def write_outputs_task(car: str, out_dir: str, inputs: dict, stages: list[dict], code_version: str,
                       curves: dict | None = None) -> dict:
    """Write ``parameters.xlsx`` and ``parameters.json`` atomically (only when every stage succeeded)."""
    from carparam.workbook import write_outputs

    xlsx, js = write_outputs(out_dir, car=car, inputs=inputs, code_version=code_version,
                             stages={s["stage"]: s["parameters"] for s in stages}, curves=curves,
                             extra={"artefacts": {s["stage"]: s["artefacts"] for s in stages}})
    publish_markdown(car, "summary", _summary_markdown(car, stages), "key parameters of this run")
    publish_link(car, "outputs", "workbook", xlsx, "parameter workbook")
    return {"xlsx": str(xlsx), "json": str(js)}
