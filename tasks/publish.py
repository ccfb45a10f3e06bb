"""The last task of the flow: the workbook, the JSON, the report and the run's summary artifact."""

from __future__ import annotations

from datetime import UTC

from prefect import task

from tasks.common import publish_link, publish_markdown

__all__ = ["write_outputs_task"]


def _defaults_markdown(results: list[dict], defaulted: dict | None) -> list[str]:
    """The "defaults used" section: optional XML parameters absent (documented default), and what each
    stage reports in its result's ``defaults_used`` (.tir coefficients defaulted, ...)."""
    lines = [
        f"- vehicle XML: `{name}` absent, documented default {value!r} used"
        for name, value in (defaulted or {}).items()
    ]
    lines += [f"- {line}" for r in results for line in r["result"].get("defaults_used", ())]
    return ["## defaults used", "", *lines, ""] if lines else []


def _summary_markdown(
    car: str,
    stages: dict,
    skipped: dict | None = None,
    warnings: dict | None = None,
    defaulted: dict | None = None,
    checks_failed: dict | None = None,
    results: list[dict] | None = None,
    *,
    head: str = "",
) -> str:
    """The run's summary: the failed checks and ``head`` (the verdict, what changed, the report) first, then the details."""
    lines = [f"# {car}: parameters", ""]
    if checks_failed:
        lines += ["## CHECKS FAILED (parameters published)", ""]
        lines += [f"- check **{name}** failed: {why}" for name, why in checks_failed.items()]
        lines.append("")
    lines += [head, ""] if head else []
    lines += [f"- stage **{name}** skipped: {reason}" for name, reason in (skipped or {}).items()]
    lines += [""] if skipped else []
    lines += [f"- warning, stage **{name}**: {w}" for name, ws in (warnings or {}).items() for w in ws]
    lines += [""] if warnings else []
    lines += _defaults_markdown(results or [], defaulted)
    for stage, params in stages.items():
        lines += [f"## {stage}", "", "| parameter | value | unit |", "|---|---|---|"]
        for name, p in params.items():
            v = p["value"]
            v = f"[{len(v)} values]" if isinstance(v, list) else (f"{v:.6g}" if isinstance(v, float) else v)
            lines.append(f"| {name} | {v} | {p.get('unit', '')} |")
        lines.append("")
    return "\n".join(lines)


def _stages_markdown(
    car: str, results: list[dict], out_dir: str, skipped: dict | None, checks_failed: dict | None
) -> str:
    """Every stage of the run in the flow's order (``carparam.registry.STAGES``): its result, figures, tables.

    The UI lists a run's artifact cards by their random ids (Prefect 3.9 sorts them by ``ID_DESC``;
    the ids are uuid4 and no client can choose them or the order), so this one card is the run's
    artifacts in stage order; a stage taken from the cache, which publishes no card of its own, is
    listed too.
    """
    from carparam.registry import STAGES
    from carparam.runs.artefacts import ArtefactStore
    from carparam.runs.links import link_url

    store = ArtefactStore(out_dir)
    by_name = {r["stage"]: r for r in results}
    skipped, checks_failed = skipped or {}, checks_failed or {}
    lines = [
        f"# {car}: stages in the order of the flow",
        "",
        "| # | stage | result | figures and tables |",
        "|---|---|---|---|",
    ]
    for i, stage in enumerate((s for s in STAGES if s.name in by_name or s.name in skipped), 1):
        r = by_name.get(stage.name)
        if r is None:
            lines.append(f"| {i} | {stage.name} | skipped: {skipped[stage.name]} | |")
            continue
        verdict = f"**check failed**: {checks_failed[stage.name]}" if stage.name in checks_failed else ""
        n = len(r["result"]["parameters"])
        links = [
            f"[{what.removeprefix('figure:')}]({link_url(store.path(rec))})"
            for what, rec in r["artefacts"].items()
            if what != "parameters"
        ]
        published = f" (as {r['publish_as']})" if r["publish_as"] != stage.name else ""
        lines.append(
            f"| {i} | {stage.name}{published} | {n} parameter{'s' * (n != 1)} {verdict} | {', '.join(links)} |"
        )
    return "\n".join(lines) + "\n"


@task(name="write-outputs")
def write_outputs_task(
    car: str,
    out_dir: str,
    inputs: dict,
    results: list[dict],
    code_version: str,
    column_stages: tuple = (),
    vehicle_inputs: dict | None = None,
    skipped: dict | None = None,
    warnings: dict | None = None,
    defaulted: dict | None = None,
    publish_dir: str | None = None,
    checks_failed: dict | None = None,
) -> dict:
    """Publish ``parameters.xlsx``, ``parameters.json``, ``aero_nn.json`` and the report as one set.

    Written when every parameter stage succeeded (a failed check does not withhold them), committed
    at once (:func:`carparam.runs.commit.publish_run`): a kill at any instant leaves the previous set
    or the new one visible, each complete. With them the HTML report, the archived copy of the run
    (``history/``, for ``carparam diff``) and the summary artifact of what changed since the
    previous run of this car (old value, new value, which input changed).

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
    column_stages : tuple of str
        Published stage names whose workbook sheet is one column per entry
        (:attr:`carparam.stage.Stage.workbook_columns`: the traction curve).
    vehicle_inputs : dict, optional
        :func:`carparam.runs.diff.vehicle_snapshot` of the car's vehicle fields, stored with the run so
        that the next run's summary names the changed XML field.
    skipped : dict, optional
        Stage -> why it did not run (``flows.full_car.plan_stages``): in parameters.json
        (``skipped``), the Provenance sheet, the report and the summary.
    warnings : dict, optional
        Experiment -> warnings of ``carparam check`` (an FMU's built-in start value that the workbook
        also publishes, :mod:`carparam.fmu.builtin_values`): the same four places (``warnings``).
    defaulted : dict, optional
        Optional vehicle parameters absent from the XML -> the documented default used
        (``VehicleParameters.defaulted``): in parameters.json (``defaulted``), the Provenance sheet
        and the summary (with the tyre coefficients the .tir lacked, ``allow_tir_defaults``).
    publish_dir : str, optional
        Where the set is committed (default ``out_dir``; a run of selected stages commits into
        ``<out_dir>/selected_stages`` beside the full set, which it leaves as it is). Artefact paths
        stay relative to ``out_dir``.
    checks_failed : dict, optional
        Check stage -> why it failed or did not run (``flows.full_car``): in parameters.json
        (``checks_failed``), the Provenance sheet, at the top of the report and of the summary.
    """
    from tasks.stage_task import integrity_events

    _check_stored_results(out_dir, results)
    refused = integrity_events(out_dir)
    stages = {r["publish_as"]: r["result"]["parameters"] for r in results}
    warnings = {k: list(v) for k, v in (warnings or {}).items() if v}
    extra = {
        "artefacts": {r["publish_as"]: r["artefacts"] for r in results},
        "vehicle_inputs": vehicle_inputs or {},
        "run": _run_meta(),
        "skipped": dict(skipped or {}),
        "warnings": warnings,
        "defaulted": dict(defaulted or {}),
        "checks_failed": dict(checks_failed or {}),
    }
    run = _commit_outputs(
        publish_dir or out_dir, out_dir, car, inputs, code_version, stages, column_stages, results, extra
    )
    _publish_artifacts(car, stages, results, out_dir, run, refused, skipped, warnings, defaulted, checks_failed)
    paths = {k: str(run[k]) for k in ("xlsx", "json", "report", "run_folder")}
    return {**paths, "integrity": refused, "checks_failed": dict(checks_failed or {})}


def _run_meta() -> dict:
    """The flow run's name, id and start of publishing (``parameters.json`` ``run``)."""
    from datetime import datetime

    from prefect.runtime import flow_run

    return {
        "name": flow_run.name,
        "id": str(flow_run.id) if flow_run.id else None,
        "time": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def _check_stored_results(out_dir: str, results: list[dict]) -> None:
    """Refuse to publish a result whose stored artefacts changed since they were written (StageError)."""
    from carparam.errors import StageError
    from tasks.stage_task import verify_stage_record

    for r in results:
        problems = verify_stage_record(out_dir, r)
        if problems:
            raise StageError(f"stage {r['stage']}: not published, its stored result changed: " + "; ".join(problems))


def _commit_outputs(
    target: str, out_dir: str, car: str, inputs: dict, code_version: str, stages: dict, column_stages, results, extra
) -> dict:
    """Commit the workbook, JSON, ``aero_nn.json`` and report into ``target`` as one set (:func:`publish_run`)."""
    from pathlib import Path

    from prefect.runtime import flow_run

    from carparam.runs.commit import publish_run
    from carparam.runs.diff import read_previous_run

    previous = read_previous_run(target)  # before the commit replaces it
    # files a stage exports beside the workbook (the aero network as aero_nn.json, ready to load)
    exports = {name: Path(out_dir) / path for r in results for name, path in r["result"].get("exports", {}).items()}
    return publish_run(
        target,
        car=car,
        inputs=inputs,
        code_version=code_version,
        stages=stages,
        column_stages=column_stages,
        extra=extra,
        network=exports.get("aero_nn.json"),
        previous=previous,
        run_name=flow_run.name,
        run_info={
            "flow run": f"{flow_run.name} ({flow_run.id})",
            "scheduled start": str(flow_run.scheduled_start_time),
        },
    )


def _publish_artifacts(car, stages, results, out_dir, run, refused, skipped, warnings, defaulted, checks_failed):
    """The run's UI artifacts: the summary (verdict, report link, integrity, changes), the stages, the links."""
    from carparam.comparison.manoeuvres import verdict_markdown
    from carparam.runs.links import link_url
    from carparam.stages import consistency as consistency_stage

    xlsx, report_path = run["xlsx"], run["report"]
    integrity = ("## integrity\n\n" + "\n".join(f"- {m}" for m in refused) + "\n\n") if refused else ""
    # first what a person looks for: is the model still consistent, what changed, where the report is
    head = (
        verdict_markdown(stages.get(consistency_stage.STAGE.published_name))
        + f"\n\n[HTML report]({link_url(report_path)})\n\n"
        + integrity
        + run["changes_markdown"]
    )
    publish_markdown(
        car,
        "summary",
        _summary_markdown(car, stages, skipped, warnings, defaulted, checks_failed, results, head=head),
        "key parameters of this run",
    )
    publish_markdown(
        car,
        "stages",
        _stages_markdown(car, results, out_dir, skipped, checks_failed),
        "every stage of this run in the order of the flow, with its figures and tables",
    )
    publish_link(car, "outputs", "workbook", xlsx, "parameter workbook")
    publish_link(car, "outputs", "report", report_path, "HTML report: figures and parameter tables")
