"""carparam is the toolchain: importable without Prefect, never importing the reference car."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import carparam

SRC = Path(carparam.__file__).resolve().parent


def _modules() -> list[str]:
    mods = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods.append(".".join(parts))
    return mods


def test_importing_every_carparam_module_loads_no_prefect_refcar_or_torch():
    code = (
        "import sys, importlib\n"
        f"for m in {_modules()!r}:\n"
        "    importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('prefect', 'refcar', 'torch', 'tasks', 'flows'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == ""


def test_no_carparam_source_names_refcar_or_prefect():
    offenders = [
        str(p.relative_to(SRC))
        for p in SRC.rglob("*.py")
        if any(s in p.read_text() for s in ("import refcar", "from refcar", "import prefect", "from prefect"))
    ]
    assert offenders == []
