"""The flow parameters as the Prefect UI's run form shows them: type, default, description.

Prefect builds a deployment's parameter schema from the flow's signature; a description comes from
``Annotated[..., Field(description=...)]`` (Prefect parses Google-style docstrings only, this project
writes numpydoc). One place for the words, so the flow, ``deployments/prefect.yaml`` and the docs agree.
The UI renders a description as Markdown with HTML: no ``<word>`` placeholders (they vanish as tags);
:func:`check_descriptions` says so for every parameter.

Relative paths given to a run (``car``, ``out``) are resolved against the project root (the folder of
this repository), whatever folder the worker or serving process was started in: see
:func:`resolve_project_path`. The command line (``python -m flows.full_car``) resolves its own relative
arguments against the shell's folder first, as every command does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from pydantic import Field

__all__ = [
    "PROJECT_ROOT",
    "DEFAULTS",
    "CarFolder",
    "OutputRoot",
    "Jobs",
    "DaskAddress",
    "StageNames",
    "Concurrent",
    "TrackFile",
    "resolve_project_path",
    "check_descriptions",
]

PROJECT_ROOT = Path(__file__).resolve().parents[1]

#: defaults of the flow parameters (one place)
DEFAULTS: dict[str, Any] = {"car": "data/cars/f3-ref", "out": "out", "n_jobs": 2, "dask_address": None}

CarFolder = Annotated[
    str,
    Field(
        description="Car folder, the one with car.toml (e.g. data/cars/f3-ref). A relative path is relative to "
        "the project root."
    ),
]
OutputRoot = Annotated[
    str,
    Field(
        description="Output root: results go to OUT/CAR_ID/, OUT this folder and CAR_ID the id in car.toml "
        "(parameters.xlsx, parameters.json, report.html). A relative path is relative to the project root."
    ),
]
Jobs = Annotated[
    int,
    Field(
        ge=1, description="Local worker processes for the FMU sweeps (suspension, aero) when no Dask address is given."
    ),
]
DaskAddress = Annotated[
    str | None,
    Field(
        description="tcp://HOST:PORT of a standing Dask scheduler for the FMU sweeps; empty = local processes. "
        "Checked before the first stage runs."
    ),
]


def check_descriptions(descriptions) -> list[str]:
    """The descriptions (of a parameter schema) that hold ``<...>``, which the UI would render as an HTML tag."""
    import re

    return [d for d in descriptions if re.search(r"<[A-Za-z/][^>]*>", d or "")]


def resolve_project_path(path: str) -> str:
    """``path`` made absolute: a relative one against :data:`PROJECT_ROOT` (not the process's folder)."""
    p = Path(path).expanduser()
    return str(p if p.is_absolute() else (PROJECT_ROOT / p).resolve())


StageNames = Annotated[
    list[str] | None,
    Field(
        description='Run only these stages (and the stages they need), e.g. ["tyre"]; empty = every stage the car '
        "has the experiments for."
    ),
]
TrackFile = Annotated[
    str | None,
    Field(
        description="Track CSV the full vehicle drives the model's lap on (the reference_lap stage), instead of "
        "the track car.toml names; empty = car.toml's, or no driven lap if it names none. A relative path is "
        "relative to the project root."
    ),
]
Concurrent = Annotated[
    bool, Field(description="Run independent stages at the same time (Prefect's thread pool); off = one after another.")
]
