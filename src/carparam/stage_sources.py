"""Stage results as mapping sources, and the stage DAG they add: the sources, their checks and the run order.

An experiment mapping may set an FMU start value from a published parameter of another stage
(``mass = { source = "static:total_mass" }``, ``"upshift_rpm[1..]" = { source =
"engine:shift_engine_speed", unit = "rpm" }``). :meth:`~carparam.stage.Stage.result_sources` lists them for a car,
:meth:`~carparam.stage.Stage.upstream_for` adds their stages to the DAG, and :func:`result_source_problems` checks
them against the flow's registry (an unknown stage, a key a stage with a fixed :attr:`~carparam.stage.Stage.publishes`
does not publish, a cycle with its path) before anything runs. The cache key holds the **values**
read (:func:`result_values`, the fingerprint's ``result_values``), not the whole upstream result:
a change of ``static.total_mass`` reruns the consumer, a static rerun with the same total mass
does not.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from carparam.errors import StageError


@dataclass(frozen=True)
class ResultSource:
    """One stage-result source of an experiment mapping (``source = "static:total_mass"``).

    Parameters
    ----------
    consumer : str
        The stage whose experiment mapping holds it.
    stage, key : str
        The stage read and its published parameter.
    index : int or None
        1-based element of a list parameter (``engine:shift_engine_speed[2]``), else None.
    mapping : str
        The mapping file.
    entry : str
        The ``[parameters]`` entry (an FMU variable or a range key).
    line : int or None
        Its line in the mapping file.
    """

    consumer: str
    stage: str
    key: str
    index: int | None
    mapping: str
    entry: str
    line: int | None = None

    @property
    def source(self) -> str:
        return f"{self.stage}:{self.key}" + ("" if self.index is None else f"[{self.index}]")

    @property
    def where(self) -> str:
        """``mapping.toml:12: [parameters] mass = static:total_mass`` (the start of a message)."""
        at = self.mapping if self.line is None else f"{self.mapping}:{self.line}"
        return f"{at}: [parameters] {self.entry} = {self.source}"


def _fmu_mapping_path(entry) -> Path | None:
    """The mapping of an experiment run through an FMU (None: no such experiment, or the CSV route)."""
    if entry is None:
        return None
    if isinstance(entry, dict):  # the raw car.toml table (carparam.io.car.load_car)
        return Path(entry["mapping"]) if entry.get("fmu") is not None and entry.get("mapping") is not None else None
    if getattr(entry, "fmu", None) is None or getattr(entry, "mapping", None) is None:
        return None
    return Path(entry.mapping.path)


def result_values(sources, upstream: dict) -> dict:
    """The values a stage reads from other stages' results: the ``result_values`` of its cache key.

    Parameters
    ----------
    sources : list of ResultSource
        :meth:`~carparam.stage.Stage.result_sources`.
    upstream : dict
        Stage name -> its ``run_stage`` result (``{"result": {"parameters": {key: {"value",
        "unit"}}}}``) or a :class:`~carparam.results.StageResult`.

    Returns
    -------
    dict
        ``"stage:key[index]"`` -> ``{"value", "unit"}`` as published (the element of a list where an
        index is given and inside the list; otherwise the whole value). A key the result lacks maps
        to None (the stage then fails with the message of :func:`carparam.io.sources.published_value`).
    """
    out: dict = {}
    for src in sources:
        up = upstream.get(src.stage)
        if up is None:
            continue
        if isinstance(up, dict):
            params = (up.get("result") or {}).get("parameters") or {}
            p = params.get(src.key)
            rec = None if p is None else {"value": p.get("value"), "unit": p.get("unit")}
        else:
            e = getattr(up, "result", up).parameter_table().get(src.key)
            rec = None if e is None else {"value": e.get("value"), "unit": e.get("unit")}
        if rec is not None and src.index is not None and isinstance(rec["value"], list):
            if 1 <= src.index <= len(rec["value"]):
                rec = {"value": rec["value"][src.index - 1], "unit": rec["unit"]}
        out[src.source] = rec
    return dict(sorted(out.items()))


def result_source_problems(stages, car) -> list[str]:
    """Every problem of the stage-result sources of a car's mappings, checked against the registry.

    A source naming a stage that does not exist (with the closest names), a key that a stage with
    a fixed :attr:`~carparam.stage.Stage.publishes` does not publish, and a cycle (a stage's experiment reading its
    own result or that of a stage downstream of it), with the cycle's path. Keys of a stage
    without a fixed list are checked when the value is read (:func:`carparam.io.sources.published_value`).

    Parameters
    ----------
    stages : sequence of Stage
        The flow's registry.
    car : CarInputs or compatible
        Anything with ``experiments`` (see :meth:`~carparam.stage.Stage.result_sources`).

    Returns
    -------
    list of str
        One full message per problem (mapping file, line, entry, what was expected).
    """
    from carparam.io.car import closest

    by_name = {s.name: s for s in stages}
    problems: list[str] = []
    deps: dict[str, tuple] = {}
    via: dict[tuple, ResultSource] = {}
    for s in stages:
        if s.skip_reason(car) is not None:
            deps[s.name] = tuple(s.upstream)
            continue
        good = []
        for src in s.result_sources(car):
            if not s.reads_stage_results:
                able = ", ".join(x.name for x in stages if x.reads_stage_results) or "none"
                problems.append(
                    f"{src.where}: the {s.name} stage does not read stage results in its mappings; expected "
                    f"a source vehicle, tir.front, tir.rear, option or value (stages that read stage results: {able})"
                )
                continue
            if src.stage not in by_name:
                problems.append(
                    f"{src.where}: no stage {src.stage!r}{closest(src.stage, by_name)}; expected a source kind "
                    f"vehicle, tir.front, tir.rear, option, value or a stage: {', '.join(by_name)}"
                )
                continue
            target = by_name[src.stage]
            if target.publishes and src.key not in target.publishes:
                problems.append(
                    f"{src.where}: the {src.stage} stage publishes no {src.key!r}{closest(src.key, target.publishes)}; "
                    f"it publishes {', '.join(target.publishes)}"
                )
            good.append(src)
            via.setdefault((s.name, src.stage), src)
        deps[s.name] = tuple(dict.fromkeys(tuple(s.upstream) + tuple(x.stage for x in good)))
    reported: set = set()
    for (consumer, target), src in via.items():
        path = _path(deps, target, consumer)
        if path is None:
            continue
        cycle = [consumer, *path]
        key = frozenset(zip(cycle, cycle[1:]))
        if key in reported:
            continue
        reported.add(key)
        what = (
            "its own result"
            if target == consumer
            else f"the result of stage {target}, which is downstream of {consumer}"
        )
        problems.append(
            f"{src.where}: stage {consumer} would read {what}: cycle {' -> '.join(cycle)}; expected a "
            f"source from a stage that runs before {consumer}"
        )
    return problems


def _path(deps: dict, start: str, goal: str) -> list[str] | None:
    """A dependency path ``start -> ... -> goal`` (``deps``: stage -> the stages it reads), or None."""
    todo, seen = [[start]], set()
    while todo:
        path = todo.pop(0)
        if path[-1] == goal:
            return path
        for nxt in deps.get(path[-1], ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append([*path, nxt])
    return None


def order_stages(stages, deps: dict) -> list:
    """``stages`` so that each comes after the stages it reads (``deps``), else in the given order.

    Raises
    ------
    StageError
        A cycle (found by :func:`result_source_problems` before, so a programming error here).
    """
    names = {s.name for s in stages}
    done: list = []
    placed: set = set()
    pending = list(stages)
    while pending:
        for s in pending:
            if all(d in placed or d not in names for d in deps.get(s.name, ())):
                done.append(s)
                placed.add(s.name)
                pending.remove(s)
                break
        else:
            raise StageError(f"stages {', '.join(s.name for s in pending)} depend on each other (a cycle)")
    return done
