"""The ``carparam`` command: runs the project's command-line front end, ``flows/cli.py``.

The wheel installs the library only (``carparam``, and ``refcar`` for the reference car's FMU
sources): the orchestration folders ``flows/``, ``tasks/`` and ``deployments/`` are the project's
Prefect layer, kept at the top of the repository as the design asks, and not installed into
site-packages, where their generic names would clash with other packages. This shim finds them in
the checkout the package was installed from (``make``/``pip install -e .`` from a clone) and hands
over; it imports nothing of them at module level (``carparam`` stays importable without them).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

__all__ = ["project_root", "main"]


def project_root() -> Path | None:
    """The checkout holding ``flows/cli.py`` beside ``src/carparam``, or None (an installed wheel)."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "flows" / "cli.py").is_file() and (root / "tasks").is_dir() else None


def main(argv=None) -> int:
    """Entry point of the ``carparam`` console script."""
    root = project_root()
    if root is None:
        print(
            "carparam: error: the carparam command runs the project's flows (flows/, tasks/, deployments/), which "
            "are not part of the installed package; install it from a clone of the project with `make` or "
            "`pip install -e .` and run the command there",
            file=sys.stderr,
        )
        return 2
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    return importlib.import_module("flows.cli").main(argv)


if __name__ == "__main__":
    sys.exit(main())
