"""The last task of the flow: the workbook, the JSON, the report and the run's summary artifact."""

from __future__ import annotations

from prefect import task

from tasks.common import publish_link, publish_markdown

__all__ = ["write_outputs_task"]


def _summary_markdown(car: str, stages: dict) -> str:
    lines = [f"# {car}: parameters", ""]
    for stage, params in stages.items():
        lines += [f"## {stage}", "", "| parameter | value | unit |", "|---|---|---|"]
        for name, p in params.items():
            v = p["value"]
            v = f"[{len(v)} values]" if isinstance(v, list) else (f"{v:.6g}" if isinstance(v, float) else v)
            lines.append(f"| {name} | {v} | {p.get('unit', '')} |")
        lines.append("")
    return "\n".join(lines)


@task(name="write-outputs")
def write_outputs_task(car: str, out_dir: str, inputs: dict, results: list[dict], code_version: str,
                       curves: dict | None = None) -> dict:
    """Write ``parameters.xlsx`` and ``parameters.json`` atomically (only when every stage succeeded).

    Parameters
    ----------
    car : str
        Car id.
    out_dir : str
        The car's output folder.
    inputs : dict
        ``{input name: sha256}`` of the car (:meth:`carparam.inputs.CarInputs.hashes`).
    results : list of dict
        The ``run_stage`` results, in flow order; each is published under its ``publish_as``.
    code_version : str
        Hash of all carparam sources.
    curves : dict, optional
        Extra curve sheets (the traction curve).

    Also writes the HTML report (``report.html``), the archived copy of the run (``history/``, for
    ``carparam diff``) and the summary artifact with what changed since the previous run of this
    car (old value, new value, which input changed).
    """
    import json
    from pathlib import Path

    from prefect.runtime import flow_run

    from carparam.report import finish_run
    from carparam.rundiff import read_previous_run
    from carparam.workbook import write_outputs

    stages = {r["publish_as"]: r["result"]["parameters"] for r in results}
    previous = read_previous_run(out_dir)  # before write_outputs replaces it
    xlsx, js = write_outputs(out_dir, car=car, inputs=inputs, code_version=code_version, stages=stages,
                             curves=curves, extra={"artefacts": {r["publish_as"]: r["artefacts"] for r in results}})
    doc = json.loads(Path(js).read_text())
    if "aero" in stages:  # the network also at a fixed name beside the workbook, ready to load
        from carparam.atomic import atomic_write_bytes

        network = Path(out_dir) / stages["aero"]["network"]["value"]
        atomic_write_bytes(Path(out_dir) / "aero_nn.json", network.read_bytes())
    run = finish_run(out_dir, doc, previous=previous, run_name=flow_run.name,
                     run_info={"flow run": f"{flow_run.name} ({flow_run.id})",
                               "scheduled start": str(flow_run.scheduled_start_time)})
    publish_markdown(car, "summary", _summary_markdown(car, stages) + "\n" + run.changes_markdown
                     + f"\n[HTML report]({run.report_path.resolve().as_uri()})\n", "key parameters of this run")
    publish_link(car, "outputs", "workbook", xlsx, "parameter workbook")
    publish_link(car, "outputs", "report", run.report_path, "HTML report: figures and parameter tables")
    return {"xlsx": str(xlsx), "json": str(js), "report": str(run.report_path)}
