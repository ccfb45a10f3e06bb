"""The run's HTML report (``out/<car>/report.html``): every figure, the parameter table of each stage, provenance.

The report is one self-contained file: figures are embedded as PNG data URIs (and linked, so the
full-size file opens from it), other artefacts (CSV, JSON) are linked: by their URL under the output
file server (or ``file://``, :func:`artefact_href`), so the links hold from ``out/<car>/report.html``
and from each retained run's own copy alike; the workbook and JSON relatively (beside the report). Nothing here imports Prefect: the flow's publishing task calls :func:`write_report` and links
the file from a Prefect artifact.
"""

from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from carparam.io.atomic import atomic_write_text
from carparam.runs.diff import DEFAULTS as DIFF_DEFAULTS
from carparam.runs.diff import (
    archive_run,
    attribute_changes,
    changes_markdown,
    diff_fields,
    diff_inputs,
    diff_parameters,
    format_value,
    run_label,
)

__all__ = [
    "DEFAULTS",
    "figure_records",
    "basis_term_unit",
    "build_report_html",
    "write_report",
    "RunReport",
    "finish_run",
]

#: report settings (one place)
DEFAULTS: dict[str, Any] = {
    "filename": "report.html",
    "digits": 6,  # significant digits of values in the tables
    "embed_figures": True,  # PNGs as data URIs (self-contained) in addition to the relative link
    "max_curve_points_shown": 400,  # longer curves are summarised only
}

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;max-width:1100px;
color:#222;padding:0 1em}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #ddd;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f4f4f4}td.num{text-align:right;font-variant-numeric:tabular-nums}
code{font-size:.9em}.figs{display:flex;flex-wrap:wrap;gap:1em}
figure{margin:0;max-width:520px}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#555}details{font-size:.85em}nav a{margin-right:.8em}
.changed{background:#fff6d6}
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def figure_records(doc: dict) -> dict:
    """stage -> list of (what, record) of the PNG artefacts of each stage (from ``doc["artefacts"]``)."""
    out = {}
    for stage, recs in (doc.get("artefacts") or {}).items():
        figs = [
            (what.removeprefix("figure:"), r)
            for what, r in (recs or {}).items()
            if isinstance(r, dict) and str(r.get("path", "")).lower().endswith(".png")
        ]
        if figs:
            out[stage] = figs
    return out


def _unit_power(unit: str, power: int) -> str:
    if unit in ("", "1") or power == 0:
        return ""
    u = unit if all(ch.isalnum() for ch in unit) else f"({unit})"
    return u if power == 1 else f"{u}^{power}"


def basis_term_unit(term: str, unit: str, variables: dict) -> str:
    """Unit of the coefficient of one basis term of a fit: ``unit / (term's unit)``.

    Parameters
    ----------
    term : str
        A monomial as written in a fit's ``basis``: ``"1"``, ``"z"``, ``"z^2"``, ``"dz*z_avg"``.
    unit : str
        Unit of the fitted quantity (e.g. ``"m/rad"``; ``"1"`` dimensionless).
    variables : dict
        Variable name -> unit (``{"z": "m"}``).

    Returns
    -------
    str
        e.g. ``basis_term_unit("z^2", "m/rad", {"z": "m"}) == "m/rad/m^2"``; ``unit`` itself for
        ``"1"``; ``"1/m^2"`` for ``"dz*z_avg"`` of a dimensionless quantity with both in m.

    Raises
    ------
    ValueError
        A variable of the term has no unit in ``variables``.
    """
    powers: dict[str, int] = {}
    if term.strip() != "1":
        for factor in term.split("*"):
            name, _, exp = factor.strip().partition("^")
            if name not in variables:
                raise ValueError(f"basis term {term!r}: variable {name!r} has no unit in {sorted(variables)}")
            powers[name] = powers.get(name, 0) + (int(exp) if exp else 1)
    by_unit: dict[str, int] = {}
    for n, k in powers.items():
        by_unit[variables[n]] = by_unit.get(variables[n], 0) + k
    den = [d for d in (_unit_power(u, k) for u, k in by_unit.items()) if d]
    base = unit if unit not in ("",) else "1"
    if not den:
        return base
    return base + "".join(f"/{d}" for d in den) if base != "1" else "1/" + "/".join(den)


def _value_cell(value, digits: int, max_points: int) -> str:
    if isinstance(value, (list, tuple)):
        summary = _e(format_value(value, "", digits))
        if len(value) <= max_points:
            body = ", ".join(_e(format_value(v, "", digits)) for v in value)
            return f"<td><details><summary>{summary}</summary>{body}</details></td>"
        return f"<td>{summary}</td>"
    cls = ' class="num"' if isinstance(value, (int, float)) and not isinstance(value, bool) else ""
    return f"<td{cls}>{_e(format_value(value, '', digits))}</td>"


def _param_table(params: dict, changed: set, digits: int, max_points: int) -> str:
    rows = ["<table><tr><th>parameter</th><th>value</th><th>unit</th><th>source</th><th>description</th></tr>"]
    for name, p in params.items():
        cls = ' class="changed"' if name in changed else ""
        value, basis = p.get("value"), p.get("basis")
        if isinstance(value, list) and isinstance(basis, list) and len(basis) == len(value):
            rows.append(_fit_rows(name, p, cls, digits))
            continue
        cell = _value_cell(value, digits, max_points)
        rows.append(
            f"<tr{cls}><td><code>{_e(name)}</code></td>{cell}<td>{_e(p.get('unit', ''))}</td>"
            f"<td>{_e(p.get('source', ''))}</td><td>{_e(p.get('description', ''))}</td></tr>"
        )
    rows.append("</table>")
    return "\n".join(rows)


def _fit_rows(name: str, p: dict, cls: str, digits: int) -> str:
    """A fit: a head row, then one row per coefficient with its basis term and that term's unit."""
    unit, variables = p.get("unit", ""), p.get("variables") or {}
    quality = ", ".join(f"{k} {format_value(p[k], '', digits)}" for k in ("r2", "rms", "max_residual") if k in p)
    rng = p.get("range")
    extra = "; ".join(
        x
        for x in (
            quality,
            f"range {_e(rng)}" if rng else "",
            "variables " + ", ".join(f"{k} [{v}]" for k, v in variables.items()) if variables else "",
        )
        if x
    )
    rows = [
        f"<tr{cls}><td><code>{_e(name)}</code></td><td>{len(p['value'])} coefficients</td>"
        f"<td>{_e(unit)}</td><td>{_e(p.get('source', ''))}</td>"
        f"<td>{_e(p.get('description', ''))}{('<br>' + extra) if extra else ''}</td></tr>"
    ]
    for k, (coef, term) in enumerate(zip(p["value"], p["basis"])):
        try:
            term_unit = basis_term_unit(str(term), unit, variables)
        except ValueError:
            term_unit = "?"  # shown, not guessed: the fit did not record the variable's unit
        rows.append(
            f"<tr{cls}><td><code>{_e(name)}[{k}]</code></td>"
            f'<td class="num">{_e(format_value(coef, "", digits))}</td><td>{_e(term_unit)}</td>'
            f"<td></td><td>coefficient of <code>{_e(term)}</code></td></tr>"
        )
    return "\n".join(rows)


def artefact_href(out_dir: Path | None, rel: str) -> str:
    """The link to an artefact (``rel``: relative to ``out/<car>``) that resolves from every copy of the report.

    The report is read as ``out/<car>/report.html`` and as ``out/<car>/runs/<run id>/report.html`` (the
    run's own, which the summary links): one relative path cannot hold for both, so the link is the
    artefact's URL (:func:`carparam.runs.links.link_url`: under the output file server, else ``file://``).
    """
    if out_dir is None:
        return rel
    from carparam.runs.links import link_url

    return link_url(out_dir / rel)


def _figure(out_dir: Path | None, what: str, rec: dict, embed: bool) -> str:
    rel = rec["path"]
    href = artefact_href(out_dir, rel)
    src = _e(href)
    if embed and out_dir is not None:
        f = out_dir / rel
        if f.is_file():
            src = "data:image/png;base64," + base64.b64encode(f.read_bytes()).decode("ascii")
    return (
        f'<figure><a href="{_e(href)}"><img src="{src}" alt="{_e(what)}"></a>'
        f"<figcaption>{_e(what)} (<code>{_e(rel)}</code>)</figcaption></figure>"
    )


def _relative(r: float | None, digits: int) -> str:
    return "-" if r is None else f"{r * 100:+.{max(digits - 3, 2)}g} %"


def _changes_section(previous: dict, doc: dict, out_dir: Path | None, digits: int, rel_tol: float) -> str:
    inputs = diff_inputs(previous, doc)
    changes = attribute_changes(previous, doc, out_dir=out_dir, rel_tol=rel_tol)
    fields = diff_fields(previous, doc, rel_tol=rel_tol)
    parts = [
        '<h2 id="changes">Changes since the previous run</h2>',
        f"<p>Previous run: <b>{_e(run_label(previous))}</b>; this run: <b>{_e(run_label(doc))}</b>; "
        f"changes at or below {rel_tol:g} (relative) are not listed.</p>",
    ]
    if inputs:
        parts.append("<table><tr><th>input</th><th>previous sha256</th><th>new sha256</th></tr>")
        parts += [
            f"<tr><td>{_e(i.name)}</td><td><code>{_e((i.old_sha256 or '-')[:12])}</code></td>"
            f"<td><code>{_e((i.new_sha256 or '-')[:12])}</code></td></tr>"
            for i in inputs
        ]
        parts.append("</table>")
    else:
        parts.append("<p>No input file changed.</p>")
    if fields:
        parts.append(
            "<table><tr><th>vehicle field</th><th>XML path</th><th>old</th><th>new</th><th>unit</th>"
            "<th>relative change</th></tr>"
        )
        parts += [
            f"<tr><td><code>{_e(f.key)}</code></td><td><code>{_e(f.path)}</code></td>"
            f"<td>{_e(format_value(f.old, '', digits))}</td><td>{_e(format_value(f.new, '', digits))}</td>"
            f'<td>{_e(f.unit)}</td><td class="num">{_e(_relative(f.relative_change, digits))}</td></tr>'
            for f in fields
        ]
        parts.append("</table>")
    if not changes:
        parts.append("<p>No parameter changed.</p>")
        return "\n".join(parts)
    parts.append(
        "<table><tr><th>parameter</th><th>old</th><th>new</th><th>relative change</th><th>input that changed</th></tr>"
    )
    for c in changes:
        kind = "" if c.kind == "changed" else f" ({c.kind})"
        parts.append(
            f"<tr><td><code>{_e(c.stage)}.{_e(c.name)}</code>{kind}"
            f"</td><td>{_e(format_value(c.old, c.old_unit or c.unit, digits))}</td>"
            f"<td>{_e(format_value(c.new, c.unit, digits))}</td>"
            f'<td class="num">{_e(_relative(c.relative_change, digits))}</td>'
            f"<td>{_e(', '.join(c.causes) or '-')}</td></tr>"
        )
    parts.append("</table>")
    return "\n".join(parts)


def build_report_html(
    doc: dict,
    *,
    out_dir: str | os.PathLike | None = None,
    previous: dict | None = None,
    run_info: dict | None = None,
    embed_figures: bool = DEFAULTS["embed_figures"],
    digits: int = DEFAULTS["digits"],
    rel_tol: float = DIFF_DEFAULTS["rel_tol"],
) -> str:
    """The report of one run as an HTML string.

    Parameters
    ----------
    doc : dict
        The run's ``parameters.json`` document (``car``, ``code_version``, ``inputs``, ``stages``,
        ``artefacts``).
    out_dir : path, optional
        The car's output folder (``out/<car>``), where artefact paths are relative to; needed to embed
        figures and to attribute changes to inputs. Without it figures are linked only.
    previous : dict, optional
        The previous run's document: adds a "changes since the previous run" section.
    run_info : dict, optional
        Extra provenance rows (e.g. ``{"flow run": name, "started": iso time}``).
    embed_figures : bool
        Embed PNGs as data URIs (self-contained file).
    rel_tol : float
        Significance threshold of the changes section [-].

    Returns
    -------
    str
        A complete HTML document.
    """
    out_dir = None if out_dir is None else Path(out_dir)
    car = doc.get("car", "?")
    # stages with parameters, then stages that only left artefacts (e.g. aero_training: its training curve)
    stages = dict(doc.get("stages", {}))
    stages.update({s: {} for s in (doc.get("artefacts") or {}) if s not in stages})
    figs = figure_records(doc)
    changed: dict[str, set[str]] = {}
    if previous is not None:
        for c in diff_parameters(previous, doc, rel_tol=rel_tol):
            changed.setdefault(c.stage, set()).add(c.name)
    max_points = DEFAULTS["max_curve_points_shown"]
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(car)}: carparam report</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(car)}: parameters of the lap-time model</h1>",
        _checks_failed_banner(doc),
        "<nav>"
        + "".join(f'<a href="#stage-{_e(s)}">{_e(s)}</a>' for s in stages)
        + ('<a href="#changes">changes</a>' if previous is not None else "")
        + '<a href="#provenance">provenance</a></nav>',
    ]
    if previous is not None:
        parts.append(_changes_section(previous, doc, out_dir, digits, rel_tol))
    for stage, params in stages.items():
        parts += _stage_section(
            doc, stage, params, figs.get(stage), changed.get(stage, set()), out_dir, digits, max_points, embed_figures
        )
    parts += _provenance_section(doc, car, run_info)
    return "\n".join(parts) + "\n"


def _stage_section(doc, stage, params, stage_figs, changed, out_dir, digits, max_points, embed_figures) -> list[str]:
    """A stage's part of the report: its heading, parameter table, figures (``stage_figs``: None, no block) and links to its other artefacts."""
    parts = [f'<h2 id="stage-{_e(stage)}">{_e(stage)}</h2>']
    if params:
        parts.append(_param_table(params, changed, digits, max_points))
    if stage_figs is not None:
        parts.append(
            '<div class="figs">' + "".join(_figure(out_dir, w, r, embed_figures) for w, r in stage_figs) + "</div>"
        )
    others = [
        (w, r)
        for w, r in ((doc.get("artefacts") or {}).get(stage) or {}).items()
        if isinstance(r, dict) and "path" in r and not str(r["path"]).lower().endswith(".png")
    ]
    if others:
        parts.append(
            "<p>Artefacts: "
            + ", ".join(f'<a href="{_e(artefact_href(out_dir, r["path"]))}">{_e(w)}</a>' for w, r in others)
            + "</p>"
        )
    return parts


def _provenance_section(doc: dict, car: str, run_info: dict | None) -> list[str]:
    """The report's provenance table (car, run, code version, inputs, failed checks, skips, warnings) and file links."""
    parts = ['<h2 id="provenance">Provenance</h2><table><tr><th>item</th><th>value</th></tr>']
    rows = [("car", car), ("run", run_label(doc)), ("code version (carparam sources)", doc.get("code_version", ""))]
    rows += [(k, v) for k, v in (run_info or {}).items()]
    rows += [(f"input: {k}", v) for k, v in (doc.get("inputs") or {}).items()]
    rows += [(f"check failed: {k}", v) for k, v in (doc.get("checks_failed") or {}).items()]
    rows += [(f"skipped stage: {k}", v) for k, v in (doc.get("skipped") or {}).items()]
    rows += [(f"warning: {k}", w) for k, ws in (doc.get("warnings") or {}).items() for w in ws]
    parts += [f"<tr><td>{_e(k)}</td><td><code>{_e(v)}</code></td></tr>" for k, v in rows]
    parts.append(
        '</table><p>Workbook: <a href="parameters.xlsx">parameters.xlsx</a>, '
        'JSON: <a href="parameters.json">parameters.json</a></p></body></html>'
    )
    return parts


def _checks_failed_banner(doc: dict) -> str:
    """The flag at the top of the report: the checks that failed (the parameters are published)."""
    failed = doc.get("checks_failed") or {}
    if not failed:
        return ""
    items = "".join(f"<li><b>{_e(k)}</b>: {_e(v)}</li>" for k, v in failed.items())
    return (
        '<div class="checks-failed" style="border:2px solid #c00;padding:0.5em;margin:1em 0">'
        f"<b>Checks failed</b> (every parameter stage's result is published below):<ul>{items}</ul></div>"
    )


def write_report(
    out_dir: str | os.PathLike, doc: dict, *, previous: dict | None = None, run_info: dict | None = None
) -> Path:
    """Write ``<out_dir>/report.html`` atomically (through its link into the current run folder); return its path."""
    out_dir = Path(out_dir)
    text = build_report_html(doc, out_dir=out_dir, previous=previous, run_info=run_info)
    path = out_dir / DEFAULTS["filename"]
    if path.is_symlink():  # the committed layout (carparam.runs.commit): rewrite the current run's file, keep the link
        atomic_write_text(path.resolve(), text)
        return path
    return atomic_write_text(path, text)


@dataclass(frozen=True)
class RunReport:
    """What :func:`finish_run` wrote and computed for one run."""

    report_path: Path  #: ``out/<car>/report.html``
    changes_markdown: str  #: the "Changes since the previous run" markdown section
    archive_path: Path | None  #: ``out/<car>/history/<run name>.json`` (None without a run name)


def finish_run(
    out_dir: str | os.PathLike,
    doc: dict,
    *,
    previous: dict | None,
    run_name: str | None = None,
    run_info: dict | None = None,
) -> RunReport:
    """After the outputs are written: the report, the changes markdown and the archived copy of the run.

    Parameters
    ----------
    out_dir : path
        ``out/<car>``.
    doc : dict
        This run's ``parameters.json`` document.
    previous : dict or None
        The previous document, read with :func:`carparam.runs.diff.read_previous_run` BEFORE it was overwritten.
    run_name : str, optional
        Name of the run (e.g. the Prefect flow-run name): the document is archived under it for
        ``carparam diff``.
    run_info : dict, optional
        Extra provenance rows of the report.
    """
    out_dir = Path(out_dir)
    md = changes_markdown(previous, doc, out_dir=out_dir)
    path = write_report(out_dir, doc, previous=previous, run_info=run_info)
    archived = archive_run(out_dir, doc, run_name) if run_name else None
    return RunReport(path, md, archived)
