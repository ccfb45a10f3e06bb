"""Content-addressed artefact store under the output folder.

Every stage output goes to ``<out>/artefacts/<stage>/<what>__<hash12>.<ext>`` (``hash12`` = first 12
hex digits of the content's sha256) with a JSON sidecar ``<same name>.json`` that lists the input
sha256s, the code version and the units. Files are written atomically and never overwritten with
other content (a new content is a new name), so a failed stage leaves the previous results intact.
A stage returns small :func:`record` dicts (path relative to the output folder + sha256).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
from pathlib import Path

from carparam.errors import StageError
from carparam.io.atomic import atomic_write_bytes

__all__ = ["ArtefactStore", "code_version", "artefact_path"]

_NAME = re.compile(r"^[a-z0-9][a-z0-9_\-]*$")
_SRC = Path(__file__).resolve().parents[1]


def code_version(modules: list[str] | None = None) -> str:
    """sha256 (16 hex) of carparam's source files (all, or the given module paths relative to carparam)."""
    h = hashlib.sha256()
    files = (
        sorted(_SRC.rglob("*.py"))
        if modules is None
        else sorted(f for m in modules for f in ((_SRC / m).rglob("*.py") if (_SRC / m).is_dir() else [_SRC / m]))
    )
    for f in files:
        h.update(f.relative_to(_SRC).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def artefact_path(stage: str, what: str, ext: str, data: bytes) -> str:
    """Where :meth:`ArtefactStore.write_bytes` stores ``data``, relative to the output folder.

    Known before writing, so a stage can publish the path of a file it returns (e.g. the aero
    network's ``artefacts/aero_training/aero_nn__<hash12>.json``).
    """
    return f"artefacts/{stage}/{what}__{hashlib.sha256(data).hexdigest()[:12]}.{ext}"


class ArtefactStore:
    """Write artefacts of one car's run into ``<out_dir>/artefacts``."""

    def __init__(self, out_dir: str | os.PathLike):
        self.out_dir = Path(out_dir)
        self.root = self.out_dir / "artefacts"

    def write_bytes(
        self,
        stage: str,
        what: str,
        ext: str,
        data: bytes,
        *,
        inputs: dict | None = None,
        units: dict | None = None,
        code: str | None = None,
        meta: dict | None = None,
    ) -> dict:
        """Store ``data``; return its record ``{"path": relative path, "sha256": ...}``."""
        if not _NAME.match(stage) or not _NAME.match(what):
            raise StageError(f"artefact names must be lowercase letters, digits, '_' or '-': {stage!r}/{what!r}")
        sha = hashlib.sha256(data).hexdigest()
        path = self.root / stage / f"{what}__{sha[:12]}.{ext}"
        sidecar = path.with_name(path.name + ".json")
        if not (path.exists() and hashlib.sha256(path.read_bytes()).hexdigest() == sha):
            atomic_write_bytes(path, data)
        manifest = {
            "stage": stage,
            "what": what,
            "sha256": sha,
            "inputs": inputs or {},
            "code_version": code or code_version(),
            "units": units or {},
            **(meta or {}),
        }
        atomic_write_bytes(sidecar, json.dumps(manifest, indent=2, sort_keys=True).encode())
        return {"path": path.relative_to(self.out_dir).as_posix(), "sha256": sha}

    def write_json(self, stage: str, what: str, obj, **kw) -> dict:
        data = json.dumps(obj, indent=2, sort_keys=True, default=_json_default).encode()
        return self.write_bytes(stage, what, "json", data, **kw)

    def write_table(self, stage: str, what: str, frame, **kw) -> dict:
        """Store a pandas DataFrame as CSV (full float precision)."""
        buf = io.StringIO()
        frame.to_csv(buf, index=False, float_format="%.17g")
        return self.write_bytes(stage, what, "csv", buf.getvalue().encode(), **kw)

    def path(self, record: dict) -> Path:
        return self.out_dir / record["path"]

    def verify(self, record: dict) -> bool:
        """True when the record's file exists with the recorded content."""
        p = self.path(record)
        return p.is_file() and hashlib.sha256(p.read_bytes()).hexdigest() == record["sha256"]

    def read_json(self, record: dict):
        if not self.verify(record):
            raise StageError(f"artefact {record['path']} is missing or changed since it was written")
        return json.loads(self.path(record).read_text())


def json_default(obj):
    """``json.dumps`` default: numpy arrays and scalars, paths."""
    return _json_default(obj)


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")
