"""The one Prefect task that runs any stage (:class:`carparam.stage.Stage`).

``run_stage`` (named after the stage with ``.with_options(name=stage.name)``):

1. validates the stage's ``[options.<stage>]`` (:meth:`Stage.options`),
2. runs it on the car's inputs and the upstream results (:meth:`Stage.run`),
3. stores every table (CSV), file and figure (PNG) of the result and the result itself
   (``parameters`` JSON) as artefacts, each with a sidecar listing the input sha256s, the code
   version and units,
4. publishes the parameter table, figure and table links and the sweep progress in the UI,

and returns a small JSON-able dict ``{"stage", "publish_as", "result", "artefacts", "inputs"}``
(persisted as the task's cached result). The cache key is the sha256 of
:func:`carparam.stage_key.stage_fingerprint`: the stage's input files' content (not their paths), the
SI values of the vehicle parameters it reads (not the XML's sha256: an XML edit reruns only the
stages that read the edited field), its options table, its key values, the upstream results'
sha256, the values its experiment mappings read from other stages' results (``result_values``:
``static:total_mass`` -> its published value and unit) and the hash of the carparam modules its
module imports. Worker count and Dask address are not part of it. The stage runs on
:func:`carparam.stage_key.stage_car`: a vehicle that refuses a read its key does not cover.

A stage named only by a mapping source (``source = "static:total_mass"``) is an upstream of the
run (:meth:`carparam.stage.Stage.upstream_for`: it runs first, its result is handed over) but its
content key is not part of the consumer's cache key; only the values read are.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import threading
from functools import partial
from pathlib import Path
from typing import Any

from prefect import task
from prefect.utilities.annotations import quote

from carparam.errors import StageError
from carparam.results import StageResult
from carparam.runs.artefacts import ArtefactStore, json_default
from carparam.stage import RunSettings, Stage, StageInputs, UpstreamResult
from carparam.stage_key import fingerprint_key, stage_car, stage_fingerprint, vehicle_key_values
from carparam.stage_sources import result_values
from tasks.common import publish_link, publish_table
from tasks.progress import task_progress

__all__ = [
    "run_stage",
    "stage_cache_key",
    "upstream_shas",
    "stage_result_values",
    "content_key",
    "sidecar_inputs",
    "FIGURE_LOCK",
    "verify_stage_record",
    "check_cached_result",
    "integrity_events",
]

#: matplotlib's pyplot is not thread-safe: figures of concurrent stages are drawn one at a time
FIGURE_LOCK = threading.Lock()

#: out_dir -> [message] of the cached results refused by :func:`check_cached_result` in this process
_INTEGRITY: dict[str, list[str]] = {}
_INTEGRITY_LOCK = threading.Lock()


def _unquote(x):
    return x.unwrap() if isinstance(x, quote) else x


def upstream_shas(stage: Stage, upstream: dict) -> dict:
    """``{upstream stage: its content key}`` (what a downstream cache key sees of it; see :func:`content_key`)."""
    out = {}
    for name in stage.upstream:
        up = (upstream or {}).get(name)
        if up is not None:
            out[name] = up["key"]
    return out


def stage_result_values(stage: Stage, car, upstream: dict) -> dict:
    """The values ``stage``'s experiment mappings read from the upstream results (part of its key).

    ``{"static:total_mass": {"value": 673.0, "unit": "kg"}, ...}`` (:func:`carparam.stage_sources.result_values`);
    empty for a stage whose mappings name no stage result.
    """
    return result_values(stage.result_sources(car), upstream or {})


def content_key(doc: dict, artefacts: dict) -> str:
    """sha256 of what downstream stages may read of a result: its published table, its code version
    and the content of its tables and files. Not its ``metrics`` (run times and other numbers about
    the run), so an upstream rerun that gives the same outputs reruns nothing downstream."""
    data = {
        "parameters": doc["parameters"],
        "code_version": doc["code_version"],
        "artefacts": {
            k: r["sha256"] for k, r in sorted(artefacts.items()) if k != "parameters" and not k.startswith("figure:")
        },
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def stage_cache_key(context, parameters: dict) -> str:
    """Prefect ``cache_key_fn``: sha256 of the stage's fingerprint (see the module docstring).

    Before Prefect looks the key up, the cached result under it (``<out_dir>/.cache/<key>``) is
    checked (:func:`check_cached_result`); one that fails is removed, so the stage recomputes.
    """
    stage, car = _unquote(parameters["stage"]), _unquote(parameters["car"])
    upstream = _unquote(parameters.get("upstream")) or {}
    fp = stage_fingerprint(
        stage,
        car,
        upstream_shas(stage, upstream),
        options=parameters.get("options"),
        results=stage_result_values(stage, car, upstream),
    )
    key = fingerprint_key(fp)
    out_dir = parameters.get("out_dir")
    if out_dir:
        check_cached_result(stage.name, out_dir, key)
    return key


def verify_stage_record(out_dir: str | Path, record: dict) -> list[str]:
    """What no longer matches in a ``run_stage`` result: ``[]`` when it is intact.

    Checks that every artefact it lists exists with its recorded sha256, that the inline result
    serialises to the recorded sha256 of the ``parameters`` artefact (a value edited in the cached
    result is caught) and that its content key is the one recomputed from them.
    """
    store = ArtefactStore(out_dir)
    problems = []
    artefacts = record.get("artefacts") or {}
    for _what, rec in sorted(artefacts.items()):
        if not store.verify(rec):
            p = store.path(rec)
            problems.append(
                f"artefact {rec['path']} is missing"
                if not p.is_file()
                else f"artefact {rec['path']}: sha256 {hashlib.sha256(p.read_bytes()).hexdigest()[:12]}, "
                f"recorded {rec['sha256'][:12]}"
            )
    doc = record.get("result")
    if "parameters" not in artefacts or doc is None:
        problems.append("the result or its parameters artefact record is missing")
    else:
        sha = hashlib.sha256(json.dumps(doc, indent=2, sort_keys=True, default=json_default).encode()).hexdigest()
        if sha != artefacts["parameters"]["sha256"]:
            problems.append(
                f"the cached result's content (sha256 {sha[:12]}) differs from its parameters artefact "
                f"(recorded {artefacts['parameters']['sha256'][:12]})"
            )
        elif record.get("key") != content_key(doc, artefacts):
            problems.append("the cached result's content key differs from the one recomputed from it")
    return problems


def check_cached_result(stage: str, out_dir: str | Path, key: str) -> bool:
    """Verify the cached result ``<out_dir>/.cache/<key>``; remove it when it fails.

    Returns True when there is no cached result or it is intact. A refused one is logged (warning,
    with what differs) and recorded for the run summary (:func:`integrity_events`).
    """
    from prefect._internal.result_records import ResultRecord

    path = Path(out_dir) / ".cache" / key
    if not path.is_file():
        return True
    try:
        value: Any = ResultRecord.deserialize(path.read_bytes()).result
        problems = verify_stage_record(out_dir, value) if isinstance(value, dict) else ["not a stage result"]
    except Exception as exc:  # unreadable or not a result record: the same verdict, recompute
        problems = [f"unreadable ({type(exc).__name__}: {exc})"]
    if not problems:
        return True
    message = f"stage {stage}: cached result {path.name[:12]} refused, recomputing: " + "; ".join(problems)
    path.unlink(missing_ok=True)
    _log_warning(message)
    with _INTEGRITY_LOCK:
        _INTEGRITY.setdefault(str(Path(out_dir)), []).append(message)
    return False


def integrity_events(out_dir: str | Path, *, clear: bool = True) -> list[str]:
    """The refused cached results of ``out_dir`` recorded in this process (cleared when read)."""
    with _INTEGRITY_LOCK:
        key = str(Path(out_dir))
        return list(_INTEGRITY.pop(key, []) if clear else _INTEGRITY.get(key, []))


def _log_warning(message: str) -> None:
    try:
        from prefect import get_run_logger

        get_run_logger().warning(message)
    except Exception:  # outside a run context
        import logging

        logging.getLogger("carparam").warning(message)


def sidecar_inputs(stage: Stage, car, upstream: dict, options_table: dict) -> dict:
    """What an artefact's sidecar lists as its inputs: name -> sha256.

    The stage's own files under their run names (``vehicle_xml``, ``aero_map_fmu``), its options
    (``options.<stage>``), the vehicle values it reads (``vehicle.<stage>``), its key values
    (``values.<stage>``), each upstream result (``stage:<name>``), the values read from other
    stages' results (``results.<stage>``) and, transitively, every input of the upstream stages: so
    ``carparam diff`` names the input file behind a change several stages downstream.
    """
    out = {}
    for name in stage.upstream_for(car):
        up = upstream.get(name)
        if up is not None:
            out.update(up.get("inputs", {}))
            if name in stage.upstream:
                out[f"stage:{name}"] = up["key"]
    results = stage_result_values(stage, car, upstream)
    if results:
        out[f"results.{stage.name}"] = hashlib.sha256(
            json.dumps(results, sort_keys=True, default=str).encode()
        ).hexdigest()
    out.update({k: r.sha256 for k, r in stage.input_records(car).items()})
    out[f"options.{stage.name}"] = hashlib.sha256(
        json.dumps(options_table, sort_keys=True, default=str).encode()
    ).hexdigest()
    vehicle = vehicle_key_values(stage, car)
    if vehicle:
        out[f"vehicle.{stage.name}"] = hashlib.sha256(
            json.dumps(vehicle, sort_keys=True, default=str).encode()
        ).hexdigest()
    values = stage.key_values(car)
    if values:
        out[f"values.{stage.name}"] = hashlib.sha256(
            json.dumps(values, sort_keys=True, default=str).encode()
        ).hexdigest()
    return out


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=json_default))


@task(cache_key_fn=stage_cache_key, persist_result=True, result_serializer="json")
def run_stage(
    stage: Stage,
    car,
    upstream: dict | None,
    out_dir: str,
    n_jobs: int = 1,
    dask_address: str | None = None,
    options: dict | None = None,
) -> dict:
    """Run one stage, store its artefacts, publish it in the UI.

    Parameters
    ----------
    stage : Stage
        The stage.
    car : carparam.inputs.CarInputs
        The car (pass it as ``quote(car)``: Prefect then does not walk it).
    upstream : dict or None
        Upstream stage name -> that stage's ``run_stage`` result.
    out_dir : str
        The car's output folder.
    n_jobs, dask_address
        Fan-out of FMU sweeps (not part of the cache key).
    options : dict, optional
        Options table replacing the car's ``[options.<stage>]`` (e.g. a flow parameter).

    Returns
    -------
    dict
        ``stage``, ``publish_as``, ``result`` (:meth:`StageResult.to_json`), ``artefacts``
        (``what -> {"path", "sha256"}``: ``parameters`` (the result JSON), each table and file,
        ``figure:<name>``), ``inputs`` (the sidecar inputs, transitive) and ``key`` (the
        :func:`content_key` downstream cache keys see).

    Raises
    ------
    StageError
        An upstream stage's result is missing (it failed or did not run), naming both stages.
    """
    stage, car = _unquote(stage), _unquote(car)
    upstream = dict(_unquote(upstream) or {})
    needed = stage.upstream_for(car)  # declared and mapping-source upstreams
    missing = [n for n in needed if upstream.get(n) is None]
    if missing:
        raise StageError(
            f"stage {stage.name} cannot run: its upstream stage {', '.join(missing)} failed or did not "
            "run (see that stage's error above)"
        )
    table = car.stage_options(stage.name) if options is None else dict(options)
    opts = stage.Options.from_table(table, stage=stage.name, path=car.car_toml)
    store = ArtefactStore(out_dir)
    result = stage.run(_stage_inputs(stage, car, {n: upstream[n] for n in needed}, out_dir, n_jobs, dask_address), opts)
    side = sidecar_inputs(stage, car, upstream, table)
    doc, artefacts = _store_result(stage, result, store, side)
    _publish_stage(car.id, stage, result, doc, artefacts, store)
    return {
        "stage": stage.name,
        "publish_as": stage.published_name,
        "result": doc,
        "artefacts": artefacts,
        "inputs": side,
        "key": content_key(doc, artefacts),
    }


def _stage_inputs(stage: Stage, car, upstream: dict, out_dir: str, n_jobs: int, dask_address: str | None):
    """What ``stage.run`` gets: the car as its key covers it, the ``upstream`` results, the fan-out settings."""
    return StageInputs(
        stage_car(stage, car),  # a vehicle that refuses any read the cache key does not cover
        {
            n: UpstreamResult(StageResult.from_json(rec["result"]), rec["artefacts"], Path(out_dir))
            for n, rec in upstream.items()
        },
        RunSettings(
            n_jobs=n_jobs,
            dask_address=dask_address,
            work_dir=Path(out_dir),
            progress=partial(_progress, car.id, stage.name),
        ),
    )


def _store_result(stage: Stage, result: StageResult, store: ArtefactStore, side: dict) -> tuple[dict, dict]:
    """Store the result's tables, files, figures and (last) its JSON as artefacts: ``(result JSON, artefacts)``."""
    code = stage.code_version()
    kw: dict[str, Any] = dict(inputs=side, code=code)
    name = stage.name
    artefacts = {}
    for what, t in result.tables.items():
        artefacts[what] = store.write_table(name, what, t.frame, units=t.units, meta=t.meta or None, **kw)
    for what, f in result.files.items():
        artefacts[what] = store.write_bytes(name, what, f.ext, f.data, units=f.units, meta=f.meta or None, **kw)
    with FIGURE_LOCK, tempfile.TemporaryDirectory() as tmp:
        for png in stage.figures(result, Path(tmp)) or []:
            what = Path(png).stem.lower().replace(" ", "-")
            artefacts[f"figure:{what}"] = store.write_bytes(name, what, "png", Path(png).read_bytes(), **kw)
    doc = _jsonable({**result.to_json(), "code_version": code})
    # the stage's code version is part of the content, so a code edit reruns the dependants too;
    # written last: its presence means the stage's artefacts are complete
    artefacts["parameters"] = store.write_json(name, "parameters", doc, **kw)
    return doc, artefacts


def _publish_stage(car_id: str, stage: Stage, result: StageResult, doc: dict, artefacts: dict, store) -> None:
    """The stage's UI artifacts: its parameter table and a link per figure and table."""
    publish_table(car_id, stage.published_name, doc["parameters"])
    for what, rec in artefacts.items():
        if what.startswith("figure:"):
            publish_link(car_id, stage.published_name, what.split(":", 1)[1], store.path(rec), stage.description)
        elif what in result.tables:
            publish_link(car_id, stage.published_name, what, store.path(rec), result.tables[what].description)


def _progress(car_id: str, stage: str, total: int, what: str = "runs"):
    return task_progress(car_id, stage, total, what=what)
