"""An FMU's model description: reading it (FMI 2.0 / 3.0) with one clear refusal, its kind and its variables."""

from __future__ import annotations

import difflib
import os
import zipfile
from collections.abc import Iterable
from pathlib import Path

from carparam.errors import FmuError


def _check_archive(path: Path, z: zipfile.ZipFile) -> None:
    for name in z.namelist():
        parts = name.replace("\\", "/").split("/")
        if name.startswith(("/", "\\")) or ".." in parts or (len(name) > 1 and name[1] == ":"):
            raise FmuError(
                f"{path}: archive entry {name!r} escapes the extraction folder; refused (expected paths inside the FMU)"
            )


def read_fmu_description(path: str | os.PathLike):
    """Read an FMU's model description (FMI 2.0 or 3.0), raising :class:`FmuError` if it is not a usable FMU.

    Refused with a message naming what was found: not a zip, no ``modelDescription.xml``, malformed
    XML, an archive entry that escapes the extraction folder (``../``), FMI 1.0, or no interface.
    """
    import fmpy

    path = Path(path)
    if not path.exists():
        raise FmuError(f"{path}: FMU not found")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path}: not an FMU (not a zip archive); expected an FMI 2.0 or 3.0 .fmu")
    with zipfile.ZipFile(path) as z:
        if "modelDescription.xml" not in z.namelist():
            raise FmuError(f"{path}: not an FMU (no modelDescription.xml inside)")
        _check_archive(path, z)
        version = _declared_version(z.read("modelDescription.xml"))
    if version is not None and not (version == "2.0" or version.startswith("3.")):
        raise FmuError(f"{path}: FMI version {version}; expected 2.0 or 3.0 (FMI 1.0 is not supported)")
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain exceptions on malformed XML
        raise FmuError(f"{path}: unreadable modelDescription.xml: {exc}") from None
    version = str(md.fmiVersion)
    if not (version == "2.0" or version.startswith("3.")):
        raise FmuError(f"{path}: FMI version {version}; expected 2.0 or 3.0 (FMI 1.0 is not supported)")
    if md.coSimulation is None and md.modelExchange is None:
        raise FmuError(f"{path}: neither a CoSimulation nor a ModelExchange interface in modelDescription.xml")
    return md


def _declared_version(xml: bytes) -> str | None:
    """The ``fmiVersion`` of the root element, read before the full parse (None if unreadable)."""
    import re

    m = re.search(rb"<fmiModelDescription[^>]*?\sfmiVersion\s*=\s*[\"']([^\"']*)[\"']", xml[:4096])
    return m.group(1).decode("ascii", "replace") if m else None


def fmu_kind(path: str | os.PathLike, interface: str = "auto") -> str:
    """The kind a run of this FMU uses: ``cs2``, ``me2``, ``cs3`` or ``me3``.

    Parameters
    ----------
    path : path
        The ``.fmu``.
    interface : {"auto", "cs", "me"}
        ``auto``: co-simulation where the FMU has it, else model exchange.
    """
    md = read_fmu_description(path)
    return _pick_interface(Path(path), md, interface) + ("2" if md.fmiVersion == "2.0" else "3")


def _pick_interface(path: Path, md, interface: str) -> str:
    if interface not in ("auto", "cs", "me"):
        raise FmuError(f"{path}: interface = {interface!r}; expected 'auto', 'cs' or 'me'")
    has = {"cs": md.coSimulation is not None, "me": md.modelExchange is not None}
    if interface == "auto":
        return "cs" if has["cs"] else "me"
    if not has[interface]:
        name = {"cs": "CoSimulation", "me": "ModelExchange"}[interface]
        other = [k for k, v in has.items() if v]
        raise FmuError(
            f"{path}: interface = {interface!r} asked but the FMU has no {name} interface (it has: {', '.join(other)})"
        )
    return interface


def model_variables(path: str | os.PathLike) -> dict:
    """Map variable name -> fmpy ScalarVariable for an FMU."""
    return {v.name: v for v in read_fmu_description(path).modelVariables}


def check_variables(
    path: str | os.PathLike, names: Iterable[str], *, what: str = "mapped variable", mapping_file: str | None = None
) -> None:
    """Check that every name exists in the FMU, else raise one :class:`FmuError` listing them all.

    Each missing name is given with the closest existing names, so a typo or a renamed Dymola
    variable is found at a glance.
    """
    variables = model_variables(path)
    missing = [n for n in names if n not in variables]
    if not missing:
        return
    lines = []
    for n in missing:
        close = difflib.get_close_matches(n, variables.keys(), n=3, cutoff=0.5)
        hint = f" (closest: {', '.join(close)})" if close else ""
        lines.append(f"'{n}'{hint}")
    src = f" (mapping {mapping_file})" if mapping_file else ""
    raise FmuError(f"{path}: {len(missing)} {what}(s){src} not in the FMU: " + "; ".join(lines))
