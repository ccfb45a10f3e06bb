"""The last task of the flow: the workbook, the JSON, the report and the run's summary artifact."""

from __future__ import annotations

from datetime import UTC

from prefect import task

from tasks.common import publish_link, publish_markdown

__all__ = ["write_outputs_task"]


def _summary_markdown(car: str, stages: dict, skipped: dict | None = None, warnings: dict | None = None) -> str:
    lines = [f"# {car}: parameters", ""]
    lines += [f"- stage **{name}** skipped: {reason}" for name, reason in (skipped or {}).items()]
    lines += [""] if skipped else []
    lines += [f"- warning, stage **{name}**: {w}" for name, ws in (warnings or {}).items() for w in ws]
    lines += [""] if warnings else []
    for stage, params in stages.items():
        lines += [f"## {stage}", "", "| parameter | value | unit |", "|---|---|---|"]
        for name, p in params.items():
            v = p["value"]
            v = f"[{len(v)} values]" if isinstance(v, list) else (f"{v:.6g}" if isinstance(v, float) else v)
            lines.append(f"| {name} | {v} | {p.get('unit', '')} |")
        lines.append("")
    return "\n".join(lines)


@task(name="write-outputs")
def write_outputs_task(
    car: str,
    out_dir: str,
    inputs: dict,
    results: list[dict],
    code_version: str,
    curves: dict | None = None,
    vehicle_inputs: dict | None = None,
    skipped: dict | None = None,
    warnings: dict | None = None,
) -> dict:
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
    vehicle_inputs : dict, optional
        :func:`carparam.rundiff.vehicle_snapshot` of the car's vehicle fields, stored with the run so
        that the next run's summary names the changed XML field.
    skipped : dict, optional
        Stage -> why it did not run (``flows.full_car.plan_stages``): in parameters.json
        (``skipped``), the Provenance sheet, the report and the summary.
    warnings : dict, optional
        Experiment -> warnings of ``carparam check`` (an FMU's built-in start value that the workbook
        also publishes, :mod:`carparam.builtin_values`): the same four places (``warnings``).

    Also writes the HTML report (``report.html``), the archived copy of the run (``history/``, for
    ``carparam diff``) and the summary artifact with what changed since the previous run of this
    car (old value, new value, which input changed).
    """
    import json
    from datetime import datetime
    from pathlib import Path

    from prefect.runtime import flow_run

    from carparam.errors import StageError
    from carparam.links import link_url
    from carparam.report import finish_run
    from carparam.rundiff import read_previous_run
    from carparam.workbook import write_outputs
    from tasks.stage_task import integrity_events, verify_stage_record

    for r in results:  # nothing is published from a result whose artefacts changed since they were written
        problems = verify_stage_record(out_dir, r)
        if problems:
            raise StageError(f"stage {r['stage']}: not published, its stored result changed: " + "; ".join(problems))
    refused = integrity_events(out_dir)
    stages = {r["publish_as"]: r["result"]["parameters"] for r in results}
    warnings = {k: list(v) for k, v in (warnings or {}).items() if v}
    previous = read_previous_run(out_dir)  # before write_outputs replaces it
    run_meta = {
        "name": flow_run.name,
        "id": str(flow_run.id) if flow_run.id else None,
        "time": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    artefacts = {r["publish_as"]: r["artefacts"] for r in results}
    xlsx, js = write_outputs(
        out_dir,
        car=car,
        inputs=inputs,
        code_version=code_version,
        stages=stages,
        curves=curves,
        extra={
            "artefacts": artefacts,
            "vehicle_inputs": vehicle_inputs or {},
            "run": run_meta,
            "skipped": dict(skipped or {}),
            "warnings": warnings,
        },
    )
    doc = json.loads(Path(js).read_text())
    if "aero" in stages:  # the network also at a fixed name beside the workbook, ready to load
        from carparam.atomic import atomic_write_bytes

        network = Path(out_dir) / stages["aero"]["network"]["value"]
        atomic_write_bytes(Path(out_dir) / "aero_nn.json", network.read_bytes())
    run = finish_run(
        out_dir,
        doc,
        previous=previous,
        run_name=flow_run.name,
        run_info={
            "flow run": f"{flow_run.name} ({flow_run.id})",
            "scheduled start": str(flow_run.scheduled_start_time),
        },
    )
    integrity = ("## integrity\n\n" + "\n".join(f"- {m}" for m in refused) + "\n\n") if refused else ""
    publish_markdown(
        car,
        "summary",
        _summary_markdown(car, stages, skipped, warnings)
        + "\n"
        + integrity
        + run.changes_markdown
        + f"\n[HTML report]({link_url(run.report_path)})\n",
        "key parameters of this run",
    )
    publish_link(car, "outputs", "workbook", xlsx, "parameter workbook")
    publish_link(car, "outputs", "report", run.report_path, "HTML report: figures and parameter tables")
    return {"xlsx": str(xlsx), "json": str(js), "report": str(run.report_path), "integrity": refused}
