"""The last task of the flow: the workbook, the JSON and the run's summary artifact."""

from __future__ import annotations

from prefect import task

from tasks.common import publish_link, publish_markdown

__all__ = ["write_outputs_task", "traction_curve"]


def traction_curve(stages: list[dict], method: str) -> dict:
    """The workbook's traction sheet: wheel torque vs wheel speed from the chosen method.

    ``method`` (the XML's ``powertrain.method``) is ``engine`` (the engine-map envelope) or
    ``experiment`` (the cleaned acceleration run, completed below its start speed by the envelope).
    """
    from carparam.errors import StageError

    by = {s["stage"]: s["parameters"] for s in stages}
    if method not in ("engine", "experiment"):
        raise StageError(f"powertrain.method = {method!r}; expected 'engine' or 'experiment'")
    env_w, env_t = by["engine"]["wheel_speed"]["value"], by["engine"]["wheel_torque"]["value"]
    if method == "engine":
        return {"method": ["engine"] + [None] * (len(env_w) - 1), "wheel_speed [rad/s]": env_w,
                "wheel_torque [N.m]": env_t}
    if "acceleration" not in by:
        raise StageError("powertrain.method = 'experiment' but the car has no [experiments.acceleration]")
    exp_w, exp_t = by["acceleration"]["wheel_speed"]["value"], by["acceleration"]["wheel_torque"]["value"]
    low = [(w, t) for w, t in zip(env_w, env_t) if w < exp_w[0]]
    w = [p[0] for p in low] + list(exp_w)
    t = [p[1] for p in low] + list(exp_t)
    return {"method": ["experiment"] + [None] * (len(w) - 1), "wheel_speed [rad/s]": w, "wheel_torque [N.m]": t}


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
                       curves: dict | None = None, vehicle_inputs: dict | None = None,
                       extra_artefacts: dict | None = None) -> dict:
    """Write ``parameters.xlsx`` and ``parameters.json`` atomically (only when every stage succeeded).

    Also the HTML report (``report.html``: every figure and parameter table), the archived copy of
    the run (``history/``, for ``carparam diff``) and the summary artifact with what changed since
    the previous run of this car (old value, new value, which input changed).
    ``vehicle_inputs`` (:func:`carparam.rundiff.vehicle_snapshot`) is stored with the run so the next
    run's summary names the changed XML field; ``extra_artefacts`` ({stage: artefacts}) are stages
    without parameters whose figures belong in the report (the aero training curve).
    """
    import json
    from pathlib import Path

    from prefect.runtime import flow_run

    from carparam.links import link_url
    from carparam.report import finish_run
    from carparam.rundiff import read_previous_run
    from carparam.workbook import write_outputs

    from datetime import datetime, timezone

    previous = read_previous_run(out_dir)  # before write_outputs replaces it
    run = {"name": flow_run.name, "id": str(flow_run.id) if flow_run.id else None,
           "time": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    artefacts = {**(extra_artefacts or {}), **{s["stage"]: s["artefacts"] for s in stages}}
    xlsx, js = write_outputs(out_dir, car=car, inputs=inputs, code_version=code_version,
                             stages={s["stage"]: s["parameters"] for s in stages}, curves=curves,
                             extra={"artefacts": artefacts, "vehicle_inputs": vehicle_inputs or {}, "run": run})
    doc = json.loads(Path(js).read_text())
    aero = next((s for s in stages if s["stage"] == "aero"), None)
    if aero is not None:  # the network also at a fixed name beside the workbook, ready to load
        from carparam.atomic import atomic_write_bytes

        network = Path(out_dir) / aero["parameters"]["network"]["value"]
        atomic_write_bytes(Path(out_dir) / "aero_nn.json", network.read_bytes())
    run = finish_run(out_dir, doc, previous=previous, run_name=flow_run.name,
                     run_info={"flow run": f"{flow_run.name} ({flow_run.id})",
                               "scheduled start": str(flow_run.scheduled_start_time)})
    publish_markdown(car, "summary", _summary_markdown(car, stages) + "\n" + run.changes_markdown
                     + f"\n[HTML report]({link_url(run.report_path)})\n", "key parameters of this run")
    publish_link(car, "outputs", "workbook", xlsx, "parameter workbook")
    publish_link(car, "outputs", "report", run.report_path, "HTML report: figures and parameter tables")
    return {"xlsx": str(xlsx), "json": str(js), "report": str(run.report_path)}
