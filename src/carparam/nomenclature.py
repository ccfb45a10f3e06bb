"""The parameter-key convention of every stage (``docs/nomenclature.md``), as a checkable rule.

A published key is lowercase-led snake case (Pacejka/coefficient letters keep their case:
``fx_B_front``, ``fx_dD_dFz_rear``, ``offgrid_Cx_mean_error``), puts the axle or corner LAST
(``wheel_load_front``, ``corner_damper_rear``; axles ``front``/``rear``, corners ``fl``, ``fr``,
``rl``, ``rr``) and never carries a unit: the unit is the entry's ``unit`` field.
"""

from __future__ import annotations

import re

__all__ = ["POSITIONS", "UNIT_TOKENS", "key_problems", "check_keys"]

#: axle and corner tokens: only ever the last token of a key
POSITIONS = ("front", "rear", "fl", "fr", "rl", "rr")
#: tokens that are units (``_n``, ``_m``, ``_pct`` ...): never part of a key (not ``bar``: ``torsion_bar``)
UNIT_TOKENS = (
    "n",
    "m",
    "mm",
    "cm",
    "km",
    "rad",
    "deg",
    "pct",
    "kg",
    "g",
    "nm",
    "pa",
    "kpa",
    "s",
    "ms",
    "rpm",
    "mps",
    "kph",
    "w",
    "kw",
    "j",
    "hz",
)
_KEY = re.compile(r"^[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*$")


def key_problems(name: str) -> list[str]:
    """What is wrong with one parameter key (empty when it follows the convention)."""
    problems = []
    if not _KEY.match(name):
        problems.append(f"{name!r}: expected letters and digits in '_'-separated words")
        return problems
    tokens = name.split("_")
    units = [t for t in tokens[1:] if t.lower() in UNIT_TOKENS]
    if units:
        problems.append(f"{name!r}: unit {units[-1]!r} in the key; expected the unit in the entry's 'unit' field")
    early = [t for t in tokens[:-1] if t in POSITIONS]
    if early:
        problems.append(
            f"{name!r}: axle/corner {early[0]!r} not last; expected e.g. "
            f"{'_'.join([t for t in tokens if t != early[0]] + [early[0]])!r}"
        )
    return problems


def check_keys(stages: dict) -> list[str]:
    """Every problem of a run's published tables (``{stage: {key: entry}}``), as ``stage.key: ...``."""
    return [f"{stage}.{p}" for stage, table in stages.items() for key in table for p in key_problems(key)]
