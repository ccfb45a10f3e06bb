"""The one result shape of every stage: :class:`StageResult` and the values it holds.

A stage returns a :class:`StageResult`; the workbook, ``parameters.json``, the HTML report, the
run summary and ``carparam diff`` read only this shape. It holds

* ``parameters``: scalar or short-vector values (:class:`ParameterValue`: value, unit, source,
  description),
* ``curves``: y over x (:class:`Curve`; curves sharing an x axis name share one x column),
* ``fits``: fitted functions (:class:`Fit`: polynomial or Magic Formula, with basis terms,
  variables and the validity range),
* ``tables``: data frames stored as CSV artefacts (:class:`Table`, with the unit of each column),
* ``files``: other output files (:class:`OutputFile`, e.g. ``aero_nn.json``),
* ``metrics`` (JSON-able numbers about the run) and ``notes`` (sentences for people).

Published, a result is one ordered table ``name -> entry`` (:meth:`StageResult.parameter_table`),
each entry ``{"kind", "value", "unit", "source", "description", ...}``: ``kind`` is ``scalar``,
``curve`` (``value`` = y, plus ``x``: the name of the x entry) or ``fit`` (``value`` = coefficients,
plus ``basis``, ``variables``, ``range`` and the fit statistics). :meth:`StageResult.to_json` /
:meth:`StageResult.from_json` round-trip the whole result (tables and files by name only).
Names follow ``docs/nomenclature.md``: axle or corner last, units never in a name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["ParameterValue", "Curve", "Fit", "Table", "OutputFile", "StageResult"]


@dataclass(frozen=True)
class ParameterValue:
    """One published scalar (or short vector) parameter of the simple model.

    Parameters
    ----------
    value : float, int, str or list
        The value in SI (``unit``); a list for short vectors (e.g. one value per shift).
    unit : str
        Its SI unit (``"1"`` for dimensionless, ``""`` for text).
    description : str
        What it is, for people.
    source : str
        Where it came from (experiment signal, formula, file).
    extra : dict
        Further JSON-able fields written with the entry.
    """

    value: object
    unit: str
    description: str = ""
    source: str = ""
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        out = {"value": self.value, "unit": self.unit}
        if self.description:
            out["description"] = self.description
        if self.source:
            out["source"] = self.source
        out.update(self.extra)
        return out


@dataclass(frozen=True)
class Curve:
    """A published curve ``y(x)``.

    Parameters
    ----------
    x_name : str
        Name of the x axis entry (e.g. ``wheel_speed``); curves with the same ``x_name`` in one
        result must have the same ``x`` and share one entry.
    x : list of float
        x values [``x_unit``].
    x_unit : str
        SI unit of x.
    y : list of float
        y values [``unit``], one per x.
    unit : str
        SI unit of y.
    description, source : str
        As for :class:`ParameterValue`.
    x_description : str
        Description of the x entry.
    """

    x_name: str
    x: list
    x_unit: str
    y: list
    unit: str
    description: str = ""
    source: str = ""
    x_description: str = ""

    def __post_init__(self):
        if len(self.x) != len(self.y):
            raise ValueError(f"curve over {self.x_name}: {len(self.x)} x values but {len(self.y)} y values")


@dataclass(frozen=True)
class Fit:
    """A fitted function: coefficients in the order of their basis terms, valid over ``validity``.

    Parameters
    ----------
    kind : {"polynomial", "magic_formula"}
        The function family.
    coefficients : list of float
        One per basis term (SI).
    basis : list of str
        The basis terms (``"1"``, ``"z"``, ``"z^2"`` ...; or ``"B"``, ``"C"``, ``"D"``, ``"E"``).
    variables : dict
        Input variable -> SI unit.
    validity : dict
        Input variable -> ``[min, max]`` the fit is valid for (the data range) [SI].
    unit : str
        SI unit of the fitted quantity.
    description, source : str
        As for :class:`ParameterValue`.
    statistics : dict
        Fit quality (``r2``, ``rms``, ``max_residual``, ``n_rows`` ...), written with the entry.
    """

    kind: str
    coefficients: list
    basis: list
    variables: dict
    validity: dict
    unit: str
    description: str = ""
    source: str = ""
    statistics: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in ("polynomial", "magic_formula"):
            raise ValueError(f"fit kind {self.kind!r}; expected 'polynomial' or 'magic_formula'")
        if len(self.coefficients) != len(self.basis):
            raise ValueError(f"fit: {len(self.coefficients)} coefficients but {len(self.basis)} basis terms")

    def to_json(self) -> dict:
        out = {
            "kind": "fit",
            "fit": self.kind,
            "value": [float(c) for c in self.coefficients],
            "unit": self.unit,
            "basis": list(self.basis),
            "variables": dict(self.variables),
        }
        out.update(self.statistics)
        out["range"] = {k: [float(a), float(b)] for k, (a, b) in self.validity.items()}
        if self.description:
            out["description"] = self.description
        if self.source:
            out["source"] = self.source
        return out


@dataclass(frozen=True)
class Table:
    """A data frame the stage stores as a CSV artefact (``<stage>/<name>__<hash>.csv``).

    Parameters
    ----------
    frame : pandas.DataFrame
        The data (SI).
    units : dict
        Column -> SI unit (written to the artefact's sidecar).
    description : str
        What the table is.
    meta : dict
        Further JSON-able sidecar fields.
    """

    frame: object
    units: dict = field(default_factory=dict)
    description: str = ""
    meta: dict = field(default_factory=dict)


@dataclass(frozen=True)
class OutputFile:
    """Bytes the stage stores as an artefact (``<stage>/<name>__<hash>.<ext>``).

    Parameters
    ----------
    ext : str
        File extension without the dot (``json``, ``csv``).
    data : bytes
        The content.
    units : dict
        Sidecar units.
    meta : dict
        Further JSON-able sidecar fields.
    """

    ext: str
    data: bytes
    units: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)


@dataclass(frozen=True)
class StageResult:
    """What a stage publishes (one shape for every stage).

    Parameters
    ----------
    stage : str
        Stage name.
    parameters : dict of str -> ParameterValue
        Scalars and short vectors, in publishing order.
    curves : dict of str -> Curve
        Curves, published after the parameters.
    fits : dict of str -> Fit
        Fitted functions, published after the curves.
    tables : dict of str -> Table
        Data frames stored as CSV artefacts (not in the parameter table).
    files : dict of str -> OutputFile
        Other artefacts (not in the parameter table).
    metrics : dict
        JSON-able numbers about the run (not parameters of the model).
    notes : tuple of str
        Sentences for people (e.g. what was dropped and why).
    defaults_used : tuple of str
        Sentences naming each default the stage took where an input lacked a value (the run
        summary's "defaults used", e.g. the .tir coefficients ``allow_tir_defaults`` let in).
    exports : dict of str -> str
        Files published beside the workbook: file name (``aero_nn.json``) -> the artefact's path,
        relative to the car's output folder.
    detail : object
        In-memory objects the stage's ``figures`` draw from; never persisted or compared.
    """

    stage: str
    parameters: dict = field(default_factory=dict)
    curves: dict = field(default_factory=dict)
    fits: dict = field(default_factory=dict)
    tables: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    notes: tuple = ()
    defaults_used: tuple = ()
    exports: dict = field(default_factory=dict)
    detail: Any = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        names = list(self.parameters) + list(self.curves) + list(self.fits)
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"stage {self.stage}: names used twice in parameters/curves/fits: {dupes}")

    def parameter_table(self) -> dict:
        """The published table ``name -> entry`` (parameters, then curves with their x, then fits)."""
        out = {}
        for name, p in self.parameters.items():
            out[name] = {"kind": "scalar", **p.to_json()}
        for name, c in self.curves.items():
            if c.x_name in out:
                if out[c.x_name].get("kind") != "curve_axis" or out[c.x_name]["value"] != list(c.x):
                    raise ValueError(
                        f"stage {self.stage}: curve {name}: x axis {c.x_name} differs from the entry of that name"
                    )
            else:
                out[c.x_name] = {
                    "kind": "curve_axis",
                    "value": list(c.x),
                    "unit": c.x_unit,
                    **({"description": c.x_description} if c.x_description else {}),
                    **({"source": c.source} if c.source else {}),
                }
            out[name] = {
                "kind": "curve",
                "value": list(c.y),
                "unit": c.unit,
                "x": c.x_name,
                **({"description": c.description} if c.description else {}),
                **({"source": c.source} if c.source else {}),
            }
        for name, f in self.fits.items():
            out[name] = f.to_json()
        return out

    def to_json(self) -> dict:
        """The whole result as JSON: ``stage``, ``parameters`` (the published table), ``metrics``,
        ``notes``, the names of ``tables`` and ``files`` (their content is in the artefacts), and
        ``defaults_used`` and ``exports`` where the stage has them."""
        doc = {
            "stage": self.stage,
            "parameters": self.parameter_table(),
            "metrics": self.metrics,
            "notes": list(self.notes),
            "tables": {k: dict(t.units) for k, t in self.tables.items()},
            "files": sorted(self.files),
        }
        if self.defaults_used:
            doc["defaults_used"] = list(self.defaults_used)
        if self.exports:
            doc["exports"] = dict(self.exports)
        return doc

    @classmethod
    def from_json(cls, doc: dict) -> StageResult:
        """Rebuild a result from :meth:`to_json` (tables and files are not restored, only named)."""
        params, curves, fits = {}, {}, {}
        table = doc.get("parameters", {})
        axes = {n: e for n, e in table.items() if e.get("kind") == "curve_axis"}
        for name, e in table.items():
            kind = e.get("kind", "scalar")
            text = {"description": e.get("description", ""), "source": e.get("source", "")}
            if kind == "scalar":
                extra = {k: v for k, v in e.items() if k not in ("kind", "value", "unit", "description", "source")}
                params[name] = ParameterValue(e["value"], e.get("unit", ""), extra=extra, **text)
            elif kind == "curve":
                ax = axes[e["x"]]
                curves[name] = Curve(
                    e["x"],
                    list(ax["value"]),
                    ax.get("unit", ""),
                    list(e["value"]),
                    e.get("unit", ""),
                    x_description=ax.get("description", ""),
                    **text,
                )
            elif kind == "fit":
                stats = {
                    k: v
                    for k, v in e.items()
                    if k not in ("kind", "fit", "value", "unit", "basis", "variables", "range", "description", "source")
                }
                fits[name] = Fit(
                    e["fit"],
                    list(e["value"]),
                    list(e["basis"]),
                    dict(e.get("variables", {})),
                    dict(e.get("range", {})),
                    e.get("unit", ""),
                    statistics=stats,
                    **text,
                )
        return cls(
            doc["stage"],
            params,
            curves,
            fits,
            metrics=dict(doc.get("metrics", {})),
            notes=tuple(doc.get("notes", ())),
            defaults_used=tuple(doc.get("defaults_used", ())),
            exports=dict(doc.get("exports", {})),
        )

    def value(self, name: str):
        """The value of a parameter, a curve's y or a fit's coefficients, by name.

        Raises
        ------
        KeyError
            No such name, with the names the result has.
        """
        for group in (self.parameters, self.curves, self.fits):
            if name in group:
                item = group[name]
                return (
                    item.value
                    if isinstance(item, ParameterValue)
                    else (item.y if isinstance(item, Curve) else item.coefficients)
                )
        for c in self.curves.values():
            if c.x_name == name:
                return c.x
        raise KeyError(
            f"stage {self.stage} publishes no {name!r}; it has "
            f"{', '.join(list(self.parameters) + list(self.curves) + list(self.fits))}"
        )
