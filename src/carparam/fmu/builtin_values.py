"""An FMU's own built-in start values that carparam does not set but the workbook publishes.

An experiment FMU keeps the start value it was built with for every parameter the experiment's
mapping does not set. Where the workbook publishes the same quantity (the acceleration FMU's
``mass`` is the static stage's ``total_mass``, its ``cda`` is part of the aero map), the FMU may
compute with another number than the workbook's without a word. :func:`builtin_published_values`
lists them from the model description and the mapping (nothing is run); ``carparam check`` prints
them and the flow puts them in its log, the run summary, the report and the Provenance sheet.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["builtin_published_values", "workbook_match"]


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
        if k.kind == "text" or k.only_for:  # a key some cars publish only: no source for every car
            continue
        for key in (k.key, *k.aliases):
            kw = _tokens(key)
            if (words - _QUALIFIERS) == (kw - _QUALIFIERS) and _same_dimension(unit, k.units[0]):
                return f"{k.stage}.{k.key}"
    return None


def builtin_published_values(fmu, mapping, *, experiment: str = "", kept: tuple = ()) -> list[str]:
    """The FMU's parameters that keep their built-in start value although the workbook publishes them.

    A parameter (``causality="parameter"``) that the mapping's ``[parameters]`` do not set (no
    element of an FMU array either; an open range ``"gear_ratio[1..]"`` sets its array) and that
    :func:`workbook_match` finds in the workbook: the FMU then runs with its own number.

    Parameters
    ----------
    fmu : path
        The experiment FMU.
    mapping : carparam.fmu.mapping.ExperimentMapping
        Its mapping.
    experiment : str
        The experiment's name (for the message).
    kept : tuple of str
        FMU parameters whose built-in values the car keeps on purpose (car.toml
        ``[experiments.<name>] keep_builtin``): not listed.

    Returns
    -------
    list of str
        One sentence each: the FMU variable, its built-in start value and unit, the workbook
        parameter and how to set it (a ``[parameters]`` entry of the mapping).

    Raises
    ------
    InputFileError
        A ``kept`` name that is no parameter of the FMU (with the closest names).
    """
    from carparam.fmu.description import model_variables

    set_bases = {n.split("[", 1)[0] for n in mapping.fmu_variables}
    mapping_path = mapping.path
    groups: dict[str, list] = {}
    for v in model_variables(fmu).values():
        if v.causality == "parameter":
            groups.setdefault(v.name.split("[", 1)[0], []).append(v)
    out = []
    where = f" (mapping {Path(mapping_path).name})" if mapping_path else ""
    unknown = [k for k in kept if k not in groups]
    if unknown:
        from carparam.errors import InputFileError
        from carparam.io.car import closest

        raise InputFileError(
            f"[experiments.{experiment}] keep_builtin names {', '.join(map(repr, unknown))}"
            f"{closest(unknown[0], groups)}; expected parameters of {Path(fmu).name}"
        )
    for base, members in groups.items():
        if base in set_bases or base in kept:
            continue
        unit = members[0].unit or (members[0].declaredType.unit if members[0].declaredType is not None else None)
        match = workbook_match(base, unit)
        if match is None:
            continue
        starts = [m.start for m in members]
        shown = starts[0] if len(starts) == 1 else f"[{', '.join(str(x) for x in starts)}]"
        stage, key = match.split(".", 1)
        entry = f'"{base}[1..]"' if len(members) > 1 or members[0].name != base else base
        how = (
            "the aero map is not a start value of this FMU: check that the FMU's own aero matches the car's"
            if match == "aero.network"
            else f'set it in the mapping\'s [parameters], e.g. {entry} = {{ source = "{stage}:{key}" }}'
        )
        out.append(
            f"{experiment + ' ' if experiment else ''}FMU {Path(fmu).name}{where}: {base} keeps the FMU's built-in "
            f"start value {shown}{' ' + unit if unit else ''}, not set by carparam; the workbook publishes "
            f"{match}: {how}"
        )
    return out
