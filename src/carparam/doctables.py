"""Tables of the documentation generated from the code: experiment signals, units and the stages.

A document marks each generated block with ``<!-- generated: signals static -->`` (or
``<!-- generated: units -->``) and ``<!-- end generated -->``; :func:`render` rewrites what lies
between the marks. ``python -m carparam.doctables docs/fmu-mapping.md`` updates a file in place;
``tests/physics/test_docs.py`` checks that the committed docs equal their rendering.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

from carparam.io.atomic import atomic_write_text
from carparam.signals import EXPERIMENT_SIGNALS
from carparam.units import UNITS, factor

__all__ = ["signal_table", "units_table", "stage_table", "layout_tree", "render"]

_BLOCK = re.compile(r"(<!-- generated: (?P<what>[a-z_ ]+) -->\n)(?P<body>.*?)(<!-- end generated -->)", re.S)


def signal_table(experiment: str) -> str:
    """Markdown table of one experiment's signals: section, name, meaning, SI unit, required."""
    rows = ["| section | signal | meaning | SI unit | required |", "|---|---|---|---|---|"]
    for s in EXPERIMENT_SIGNALS[experiment]:
        need = "yes" if s.required else ("for " + s.note if s.note else "no")
        rows.append(f"| `[{s.section}]` | `{s.name}` | {s.description} | `{s.unit}` | {need} |")
    return "\n".join(rows) + "\n"


def units_table() -> str:
    """Markdown table of the common units by dimension, with their SI factors (from pint)."""
    rows = ["| dimension | SI unit | common units (x factor = SI) |", "|---|---|---|"]
    for dim, (si, common) in UNITS.items():
        listed = ", ".join(f"`{u}`" + ("" if factor(u) == 1.0 else f" (x {factor(u):.10g})") for u in common)
        rows.append(f"| {dim} | `{si}` | {listed} |")
    return "\n".join(rows) + "\n"


def stage_table() -> str:
    """Markdown table of the registry's stages (:mod:`carparam.registry`), in order."""
    from carparam.registry import FLOW_STAGES, STAGES

    def names(items) -> str:
        return ", ".join(f"`{x}`" for x in items) or "-"

    rows = ["| stage | what | experiments | upstream | options |", "|---|---|---|---|---|"]
    for s in [*STAGES, *FLOW_STAGES]:
        flow = " (own flow)" if s in FLOW_STAGES else ""
        options = names(s.Options.model_fields)
        rows.append(
            f"| `{s.name}`{flow} | {s.description} | {names(s.experiments)} | {names(s.upstream)} | {options} |"
        )
    return "\n".join(rows) + "\n"


def _summary(path: Path) -> str:
    """The first sentence of a module's docstring, roles (``:mod:`x```) as plain code."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    paragraph = " ".join(doc.strip().split("\n\n")[0].split())
    paragraph = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", paragraph).replace("``", "`")
    return re.split(r"(?<=[a-z)`])\.\s", paragraph, maxsplit=1)[0].rstrip(".")


def layout_tree() -> str:
    """The package tree of ``src/carparam`` in a code block: each package, then its modules, one line
    each with the first sentence of its docstring; the top-level modules last."""
    src = Path(__file__).resolve().parent
    modules = sorted(p for p in src.glob("*.py") if p.name != "__init__.py")
    packages = sorted(p.parent for p in src.glob("*/__init__.py"))
    inner = {pkg: sorted(m for m in pkg.glob("*.py") if m.name != "__init__.py") for pkg in packages}
    width = 2 + max(len(p.name) + 1 for p in [*modules, *packages, *(m for ms in inner.values() for m in ms)])
    lines = ["```", "src/carparam/"]
    for pkg, mods in inner.items():
        lines.append(f"  {pkg.name + '/':<{width}}  {_summary(pkg / '__init__.py')}")
        lines += [f"    {m.name:<{width - 2}}  {_summary(m)}" for m in mods]
    lines += [f"  {m.name:<{width}}  {_summary(m)}" for m in modules]
    return "\n".join([*lines, "```"]) + "\n"


def _generate(what: str) -> str:
    parts = what.split()
    if parts[0] == "units" and len(parts) == 1:
        return units_table()
    if parts[0] == "stages" and len(parts) == 1:
        return stage_table()
    if parts[0] == "layout" and len(parts) == 1:
        return layout_tree()
    if parts[0] == "signals" and len(parts) == 2 and parts[1] in EXPERIMENT_SIGNALS:
        return signal_table(parts[1])
    raise ValueError(
        f"unknown generated block {what!r}; expected 'units', 'stages', 'layout' or 'signals <experiment>' with "
        f"experiment one of {list(EXPERIMENT_SIGNALS)}"
    )


def render(text: str) -> str:
    """``text`` with every generated block replaced by its current content."""
    return _BLOCK.sub(lambda m: m.group(1) + _generate(m["what"].strip()) + m.group(4), text)


def main(argv=None) -> int:
    """Rewrite the generated blocks of the given markdown files in place."""
    for name in sys.argv[1:] if argv is None else argv:
        path = Path(name)
        text = path.read_text()
        new = render(text)
        if new != text:
            atomic_write_text(path, new)
            print(f"updated {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
