"""Links to output files that open on another machine: ``http://`` under the output file server.

``make serve`` (and the ``carparam-files`` service, ``python -m deployments.files``) serve the output
root over HTTP. Runs started under it get two environment variables:

* ``CARPARAM_LINKS_BASE_URL``: the address the files are served at, e.g. ``http://127.0.0.1:4280/``;
* ``CARPARAM_LINKS_ROOT``: the folder served there (the output root).

:func:`link_url` turns an output file's path into ``<base>/<path relative to the root>`` when both are
set and the file lies under the root, else into a ``file://`` URI (a run outside any server: the link
opens on this machine only).
"""

from __future__ import annotations

import os
from pathlib import Path
from urllib.parse import quote

__all__ = ["ENV_BASE_URL", "ENV_ROOT", "link_url"]

ENV_BASE_URL = "CARPARAM_LINKS_BASE_URL"
ENV_ROOT = "CARPARAM_LINKS_ROOT"


def link_url(path: str | os.PathLike, environ=os.environ) -> str:
    """The URL a person's browser opens for an output file (see module docstring)."""
    p = Path(path).resolve()
    base, root = environ.get(ENV_BASE_URL), environ.get(ENV_ROOT)
    if base and root:
        root_p = Path(root).resolve()
        if p.is_relative_to(root_p):
            return base.rstrip("/") + "/" + quote(p.relative_to(root_p).as_posix())
    return p.as_uri()
