"""Prefect plumbing shared by every stage task: content cache keys, result storage, UI artifacts.

Cache key of a stage = sha256 of
  * the stage name,
  * every argument, with each file record ``{"path", "sha256"}`` reduced to its sha256 (so touching
    or moving a file reruns nothing, editing its content reruns the stage),
  * the hash of the carparam source modules the stage uses (``STAGE_MODULES``): Prefect's
    TASK_SOURCE sees only the task function's own lines, not ``src/``.
Results are persisted as JSON next to the run's artefacts (``out/<car>/.cache``), so deleting an
output folder also forgets its cache.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from carparam.artefacts import code_version

__all__ = ["STAGE_MODULES", "STAGE_TASK_OPTIONS", "stage_cache_key", "stage_code_version", "strip_records",
           "input_hashes", "store_figures", "check_option_keys", "publish_table", "publish_markdown", "publish_link", "publish_figures"]

#: carparam modules (relative to src/carparam) whose source is part of each stage's cache key
STAGE_MODULES: dict[str, list[str]] = {
    "static": ["static.py", "fmu", "vehicle.py", "units.py", "xmlsafe.py", "sources.py", "results.py",
               "artefacts.py", "car.py", "tyre/tir.py", "errors.py"],
    "braking": ["braking.py", "vehicle.py", "units.py", "xmlsafe.py", "results.py", "artefacts.py", "car.py",
                "errors.py"],
    "tyre": ["tyre", "results.py", "artefacts.py", "errors.py", "units.py"],
    "engine": ["engine.py", "vehicle.py", "units.py", "xmlsafe.py", "artefacts.py", "errors.py"],
    "acceleration": ["acceleration.py", "engine.py", "fmu", "vehicle.py", "units.py", "xmlsafe.py", "sources.py",
                     "artefacts.py", "errors.py", "tyre/tir.py"],
}


def stage_code_version(stage: str) -> str:
    """Hash of the carparam sources one stage depends on."""
    return code_version(STAGE_MODULES.get(stage))


def strip_records(obj):
    """Replace each file record by its sha256, recursively (paths do not enter cache keys)."""
    if isinstance(obj, dict):
        if set(obj) >= {"path", "sha256"} and len(obj) <= 3:
            return {"sha256": obj["sha256"]}
        return {k: strip_records(v) for k, v in sorted(obj.items())}
    if isinstance(obj, (list, tuple)):
        return [strip_records(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


#: task arguments that change where or how fast a stage runs, not what it computes
RUN_ONLY_ARGUMENTS = ("n_jobs", "dask_address")


def stage_cache_key(context, parameters: dict) -> str:
    """Prefect ``cache_key_fn``: stage name + content of the arguments + stage source hash.

    ``RUN_ONLY_ARGUMENTS`` (worker count, Dask address) are left out: a sweep fanned out elsewhere
    gives the same result.
    """
    stage = context.task.name
    parameters = {k: v for k, v in parameters.items() if k not in RUN_ONLY_ARGUMENTS}
    h = hashlib.sha256()
    h.update(stage.encode())
    h.update(json.dumps(strip_records(parameters), sort_keys=True, default=str).encode())
    h.update(stage_code_version(stage).encode())
    return h.hexdigest()


#: options common to every stage task
STAGE_TASK_OPTIONS = dict(cache_key_fn=stage_cache_key, persist_result=True, result_serializer="json")


def input_hashes(**records) -> dict:
    """``{name: sha256}`` of the file/artefact records given (for artefact sidecars)."""
    return {k: v["sha256"] for k, v in records.items() if isinstance(v, dict) and "sha256" in v}


def store_figures(store, stage: str, folder: Path, inputs: dict, code: str) -> dict:
    """Store every PNG of ``folder`` as an artefact; ``{"figure:<name>": record}``."""
    out = {}
    for png in sorted(Path(folder).glob("*.png")):
        what = png.stem.lower().replace(" ", "-")
        out[f"figure:{what}"] = store.write_bytes(stage, what, "png", png.read_bytes(), inputs=inputs, code=code)
    return out


def check_option_keys(stage: str, options: dict, known) -> None:
    """Refuse ``[options.<stage>]`` keys the stage does not know (a typo would be silently ignored)."""
    from carparam.errors import InputFileError

    unknown = sorted(set(options or {}) - set(known))
    if unknown:
        raise InputFileError(f"[options.{stage}] unknown option(s) {', '.join(unknown)}; expected some of "
                             f"{', '.join(sorted(known))}")


def _in_prefect_run() -> bool:
    """True inside a flow or task run (UI artifacts are published only there, not for ``task.fn()``)."""
    from prefect.context import FlowRunContext, TaskRunContext

    return TaskRunContext.get() is not None or FlowRunContext.get() is not None


def _artifact_key(*parts: str) -> str:
    key = "-".join(parts).lower().replace("_", "-")
    return "".join(ch for ch in key if ch.isalnum() or ch == "-")[:100]


def publish_table(car: str, stage: str, params: dict) -> None:
    """A Prefect table artifact ``<car>-<stage>-parameters`` with the stage's parameters."""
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
    create_table_artifact(key=_artifact_key(car, stage, "parameters"), table=rows,
                          description=f"{car}: {stage} stage parameters")


def publish_markdown(car: str, what: str, markdown: str, description: str = "") -> None:
    if not _in_prefect_run():
        return
    from prefect.artifacts import create_markdown_artifact

    create_markdown_artifact(key=_artifact_key(car, what), markdown=markdown, description=description)


def publish_link(car: str, stage: str, what: str, path: Path, description: str = "") -> None:
    """A Prefect link artifact pointing at a file of the run (figure, table)."""
    if not _in_prefect_run():
        return
    from prefect.artifacts import create_link_artifact

    from carparam.links import link_url

    create_link_artifact(key=_artifact_key(car, stage, what), link=link_url(path),
                         link_text=Path(path).name, description=description)


def publish_figures(car: str, stage: str, store, artefacts: dict, description: str) -> None:
    """A link artifact for every ``figure:*`` artefact of a stage."""
    for what, rec in artefacts.items():
        if what.startswith("figure:"):
            publish_link(car, stage, what.split(":", 1)[1], store.path(rec), description)
