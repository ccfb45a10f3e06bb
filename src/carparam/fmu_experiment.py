"""Run one experiment FMU through its mapping: the set-up the FMU-experiment stages share.

:func:`run_fmu_experiment` reads the experiment's mapping, checks every mapped variable against the
FMU's model description, resolves the start values (vehicle XML, .tir files, the stage's options
and the results of upstream stages: ``source = "static:total_mass"``), simulates and returns the
semantic signals in SI. It also lists the FMU's own built-in start values that carparam did not set
but that the workbook publishes (:func:`builtin_published_values`): the FMU then computes with a
number that may differ from the workbook's, which the user should map instead.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["ExperimentRun", "run_fmu_experiment", "builtin_published_values", "workbook_match"]


@dataclass(frozen=True)
class ExperimentRun:
    """The outcome of :func:`run_fmu_experiment`.

    Parameters
    ----------
    fmu : pathlib.Path
        The FMU run.
    mapping : carparam.fmu.mapping.ExperimentMapping
        Its mapping.
    start_values : dict
        FMU variable -> start value set (in the FMU's units).
    signals : dict
        Semantic signal -> SI array, plus ``time`` [s].
    warnings : list of str
        The FMU's built-in values carparam did not set that the workbook publishes.
    """

    fmu: Path
    mapping: object
    start_values: dict
    signals: dict
    warnings: list = field(default_factory=list)


def run_fmu_experiment(inputs, experiment: str, signals, options: dict | None = None) -> ExperimentRun:
    """Simulate ``[experiments.<experiment>]`` of the car and read ``signals`` (SI).

    Parameters
    ----------
    inputs : carparam.stage.StageInputs
        The stage's inputs (the car, and the upstream results a ``stage:key`` source reads).
    experiment : str
        Experiment name (its ``<experiment>_fmu`` and ``<experiment>_mapping`` records are used).
    signals : sequence of str
        Semantic signals to record (each must be in the mapping's ``[signals]``).
    options : dict, optional
        The stage options a ``source = "option:<key>"`` may read.

    Raises
    ------
    InputFileError
        The mapping, a source or a start value (file, line, entry, value, expectation).
    FmuError
        A mapped variable the FMU lacks (all of them, with the closest names), or the simulation.
    """
    from carparam.fmu import check_variables, read_experiment_mapping, simulate_fmu
    from carparam.sources import make_resolver
    from carparam.tyre.tir import read_tir

    car = inputs.car
    fmu = inputs.file(f"{experiment}_fmu")
    tyres = {"front": read_tir(car.tyre_front.path), "rear": read_tir(car.tyre_rear.path)}
    mapping = read_experiment_mapping(inputs.file(f"{experiment}_mapping"))
    outputs = mapping.output_variables(list(signals))
    check_variables(fmu, outputs + mapping.fmu_variables, mapping_file=mapping.path)
    resolve = make_resolver(car.vehicle, tyres, options or {}, mapping.path, stages=inputs.upstream)
    start = mapping.start_values(resolve)
    check_variables(fmu, list(start), mapping_file=mapping.path)  # an open range as long as its list
    sim = simulate_fmu(
        fmu,
        start_values=start,
        output=outputs,
        start_time=mapping.start_time,
        stop_time=mapping.stop_time,
        step_size=mapping.step_size,
    )
    warnings = builtin_published_values(fmu, start, mapping_path=mapping.path, experiment=experiment)
    return ExperimentRun(fmu, mapping, start, mapping.to_semantic(sim, list(signals)), warnings)


# ----------------------------------------------------------------------------- built-in values


_CAMEL = re.compile(r"(?<=[a-z0-9])(?=[A-Z])")
#: name tokens that qualify a quantity without changing it (``total_mass`` is the vehicle's ``mass``)
_QUALIFIERS = {"total", "vehicle", "car"}
#: words of an aerodynamic area or coefficient: the workbook publishes the aero map as a network
_AERO_TOKENS = {"cda", "cla", "cxa", "cza", "scx", "scz", "clf", "clr"}
_AERO_PAIRS = ({"drag", "area"}, {"lift", "area"}, {"downforce", "area"}, {"frontal", "area"})


def _tokens(name: str) -> set[str]:
    """Lower-case word set of a variable name (``rearRollingRadius`` -> rear, rolling, radius)."""
    base = name.split("[", 1)[0]
    words = [w.lower() for part in re.split(r"[^A-Za-z0-9]+", base) for w in _CAMEL.sub(" ", part).split()]
    return {w[:-1] if len(w) > 3 and w.endswith("s") and not w.endswith("ss") else w for w in words if w}


def _same_dimension(fmu_unit: str | None, si_unit: str) -> bool:
    from carparam.units import UnitError, dimension

    try:
        return dimension(fmu_unit or "1") == dimension(si_unit)
    except UnitError:  # a unit carparam does not know: judged by the name alone
        return True


def workbook_match(name: str, unit: str | None = None) -> str | None:
    """The workbook parameter an FMU variable ``name`` [``unit``] stands for, or None.

    Compared with every parameter the simplified model reads (:data:`carparam.model.keys.MODEL_KEYS`):
    the same words in any order (``rear_rolling_radius`` is ``static.rolling_radius_rear``), up to
    the qualifiers ``total``/``vehicle``/``car`` (``mass`` is ``static.total_mass``) and a plural
    ``s``, and of the same dimension. Aerodynamic areas (``cda``, ``cla_front``, ``drag_area``) are
    the aero map the workbook publishes as ``aero.network``.

    Returns
    -------
    str or None
        ``"<stage>.<key>"``.
    """
    from carparam.model.keys import MODEL_KEYS

    words = _tokens(name)
    if not words:
        return None
    if words & _AERO_TOKENS or any(pair <= words for pair in _AERO_PAIRS):
        return "aero.network"
    for k in MODEL_KEYS:
        if k.kind == "text":
            continue
        for key in (k.key, *k.aliases):
            kw = _tokens(key)
            if (words - _QUALIFIERS) == (kw - _QUALIFIERS) and _same_dimension(unit, k.units[0]):
                return f"{k.stage}.{k.key}"
    return None


def builtin_published_values(fmu, start_values: dict, *, mapping_path=None, experiment: str = "") -> list[str]:
    """The FMU's parameters that keep their built-in start value although the workbook publishes them.

    A parameter (``causality="parameter"``) that the mapping did not set (no element of an FMU
    array set either) and that :func:`workbook_match` finds in the workbook: the FMU then runs
    with its own number, not the car's.

    Returns
    -------
    list of str
        One sentence each: the FMU variable, its built-in start value and unit, the workbook
        parameter and how to set it (a ``[parameters]`` entry of the mapping).
    """
    from carparam.fmu.runner import model_variables

    set_bases = {n.split("[", 1)[0] for n in start_values}
    groups: dict[str, list] = {}
    for v in model_variables(fmu).values():
        if v.causality == "parameter":
            groups.setdefault(v.name.split("[", 1)[0], []).append(v)
    out = []
    where = f" (mapping {Path(mapping_path).name})" if mapping_path else ""
    for base, members in groups.items():
        if base in set_bases:
            continue
        unit = members[0].unit or (members[0].declaredType.unit if members[0].declaredType is not None else None)
        match = workbook_match(base, unit)
        if match is None:
            continue
        starts = [m.start for m in members]
        shown = starts[0] if len(starts) == 1 else f"[{', '.join(str(x) for x in starts)}]"
        stage, key = match.split(".", 1)
        how = (
            "the aero map is not a start value of this FMU: check that the FMU's own aero matches the car's"
            if match == "aero.network"
            else f'set it in the mapping\'s [parameters], e.g. {base} = {{ source = "{stage}:{key}" }}'
        )
        out.append(
            f"{experiment + ' ' if experiment else ''}FMU {Path(fmu).name}{where}: {base} keeps the FMU's built-in "
            f"start value {shown}{' ' + unit if unit else ''}, not set by carparam; the workbook publishes "
            f"{match}: {how}"
        )
    return out
