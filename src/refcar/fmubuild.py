"""Build FMUs of the reference car (FMI 2.0 / 3.0, co-simulation / model exchange) from its C sources.

A model is a folder with ``variables.toml`` and ``model.c`` (see ``docs/fmu-models.md``). The builder
generates ``model_vars.h`` and ``modelDescription.xml``, compiles the model with the project's
generic wrapper of the requested kind (:data:`KINDS`: ``refcar/fmi2/fmi2_cs.c`` (+ ``fmi2_me.c``) or
``refcar/fmi3/fmi3_wrapper.c``) using gcc, and zips the FMU with its sources inside (``sources/`` +
``buildDescription.xml``), so that ``fmpy compile`` can rebuild it elsewhere.

Model exchange: a model that lists continuous ``states`` in ``[model]`` (and implements
``model_derivatives``) is integrated by the importer; a model without states is a sampled model,
stepped at time events every ``step_size`` seconds with its inputs held over the period, as
co-simulation steps it.

A build is skipped when the FMU at the target path carries a stamp of the same sources, generated
sources, start values and kind.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
import tomllib
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from xml.sax.saxutils import escape

__all__ = [
    "ModelVariable",
    "ModelSpec",
    "read_model_spec",
    "build_fmu",
    "BuildError",
    "KINDS",
    "kind_of_path",
    "kind_path",
    "rename_variables",
]

WRAPPER_DIR = Path(__file__).resolve().parent / "fmi2"
WRAPPER3_DIR = Path(__file__).resolve().parent / "fmi3"
STAMP_NAME = "resources/refcar_build_stamp.json"
BUILDER_VERSION = "2"

#: FMU kinds: name -> (FMI major version, co-simulation interface, model-exchange interface).
#: ``cs2`` is the default; ``csme2`` / ``csme3`` carry both interfaces.
KINDS: dict[str, tuple[int, bool, bool]] = {
    "cs2": (2, True, False),
    "me2": (2, False, True),
    "cs3": (3, True, False),
    "me3": (3, False, True),
    "csme2": (2, True, True),
    "csme3": (3, True, True),
}


def kind_of_path(path: str | os.PathLike) -> str:
    """The FMU kind a file name asks for: ``static_me3.fmu`` -> ``me3``; no kind suffix -> ``cs2``."""
    stem = Path(path).stem
    suffix = stem.rsplit("_", 1)[-1] if "_" in stem else ""
    return suffix if suffix in KINDS else "cs2"


def kind_path(path: str | os.PathLike, kind: str) -> Path:
    """The path of the ``kind`` variant of an FMU path: ``fmus/static.fmu``, ``me2`` -> ``fmus/static_me2.fmu``."""
    if kind not in KINDS:
        raise BuildError(f"FMU kind {kind!r}; expected one of {', '.join(KINDS)}")
    path = Path(path)
    stem = path.stem
    if kind_of_path(path) != "cs2" or stem.endswith("_cs2"):
        stem = stem.rsplit("_", 1)[0]
    return path.with_name(stem + ("" if kind == "cs2" else f"_{kind}") + path.suffix)


_CAUSALITIES = {"parameter", "input", "output", "local"}
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

# SI base-unit exponents of the units the reference models use (for UnitDefinitions).
_BASE_UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1},
    "kg": {"kg": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "1": {},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m2": {"m": 2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "J": {"kg": 1, "m": 2, "s": -2},
    "kg/m3": {"kg": 1, "m": -3},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "1/m": {"m": -1},
    "m/rad": {"m": 1, "rad": -1},
    "rpm": {"rad": 1, "s": -1},
}
_RPM_FACTOR = 2.0 * 3.141592653589793 / 60.0


class BuildError(RuntimeError):
    """A model folder is malformed or gcc failed; the message says which file and why."""


@dataclass(frozen=True)
class ModelVariable:
    """One scalar Real variable of a model (arrays are expanded to scalars)."""

    name: str
    causality: str
    variability: str
    start: float | None
    unit: str
    description: str
    base: str  # the C identifier of the declared variable (array name for elements)


@dataclass(frozen=True)
class ModelSpec:
    """Contents of a model's ``variables.toml``, arrays expanded."""

    folder: Path
    name: str
    identifier: str
    description: str
    start_time: float
    stop_time: float
    step_size: float
    variables: tuple[ModelVariable, ...]
    arrays: dict = field(default_factory=dict)  # base name -> (first index, dims)
    states: tuple[int, ...] = ()  # indices (into variables) of the continuous states, in order
    state_nominals: tuple[float, ...] = ()  # nominal value of each state (model exchange tolerances)

    def index(self, name: str) -> int:
        for i, v in enumerate(self.variables):
            if v.name == name:
                return i
        raise KeyError(name)


def _expand_names(base: str, dims: list[int]) -> list[str]:
    names = [base]
    for d in dims:
        names = [f"{n}{'[' if n == base else ','}{k}" for n in names for k in range(1, d + 1)]
    return [n + "]" for n in names] if dims else names


def read_model_spec(folder: str | os.PathLike) -> ModelSpec:
    """Read and check ``variables.toml`` of a model folder.

    Raises
    ------
    BuildError
        On any malformed entry, naming the file, the variable and the field.
    """
    folder = Path(folder)
    path = folder / "variables.toml"
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise BuildError(f"{path}: not found; a model folder needs variables.toml") from None
    except tomllib.TOMLDecodeError as exc:
        raise BuildError(f"{path}: not valid TOML: {exc}") from None
    model = doc.get("model", {})
    for key in ("name", "identifier"):
        if not isinstance(model.get(key), str):
            raise BuildError(f"{path} [model] {key} missing; expected a string")
    if not _IDENT.match(model["identifier"]):
        raise BuildError(f"{path} [model] identifier = {model['identifier']!r}; expected a C identifier")
    variables: list[ModelVariable] = []
    arrays: dict[str, tuple[int, tuple[int, ...]]] = {}
    seen: set[str] = set()
    for k, entry in enumerate(doc.get("variable", []), start=1):
        where = f"{path} variable #{k}"
        name = entry.get("name")
        if not isinstance(name, str) or not _IDENT.match(name):
            raise BuildError(f"{where}: name = {name!r}; expected a C identifier")
        if name in seen:
            raise BuildError(f"{where}: name {name!r} declared twice")
        seen.add(name)
        causality = entry.get("causality")
        if causality not in _CAUSALITIES:
            raise BuildError(f"{where} ({name}): causality = {causality!r}; expected one of {sorted(_CAUSALITIES)}")
        variability = entry.get("variability", "fixed" if causality == "parameter" else "continuous")
        if causality == "parameter" and variability not in ("fixed", "tunable"):
            raise BuildError(f"{where} ({name}): variability = {variability!r}; a parameter is fixed or tunable")
        if causality != "parameter" and variability not in ("continuous", "discrete"):
            raise BuildError(f"{where} ({name}): variability = {variability!r}; expected continuous or discrete")
        start = entry.get("start")
        if causality in ("parameter", "input") and start is None:
            raise BuildError(f"{where} ({name}): a {causality} needs a start value")
        if causality == "output" and start is not None:
            raise BuildError(f"{where} ({name}): an output takes no start value (initial = calculated)")
        dims = entry.get("dims", [])
        if not isinstance(dims, list) or not all(isinstance(d, int) and d > 0 for d in dims):
            raise BuildError(f"{where} ({name}): dims = {dims!r}; expected a list of positive integers")
        names = _expand_names(name, dims)
        starts: list[float | None]
        if start is None:
            starts = [None] * len(names)
        elif isinstance(start, list):
            if len(start) != len(names):
                raise BuildError(f"{where} ({name}): {len(start)} start values for {len(names)} elements")
            starts = [float(s) for s in start]
        else:
            starts = [float(start)] * len(names)
        if dims:
            arrays[name] = (len(variables), tuple(dims))
        for n, s in zip(names, starts):
            variables.append(
                ModelVariable(
                    n, causality, variability, s, str(entry.get("unit", "1")), str(entry.get("description", "")), name
                )
            )
    if not variables:
        raise BuildError(f"{path}: declares no variable")
    states, nominals = _read_states(path, model, doc, variables, arrays)
    return ModelSpec(
        folder,
        model["name"],
        model["identifier"],
        str(model.get("description", "")),
        float(model.get("start_time", 0.0)),
        float(model.get("stop_time", 1.0)),
        float(model.get("step_size", 1e-3)),
        tuple(variables),
        arrays,
        states,
        nominals,
    )


def _read_states(path: Path, model: dict, doc: dict, variables: list[ModelVariable], arrays: dict):
    """Indices and nominal values of ``[model] states`` (local continuous variables, arrays by base name)."""
    names = model.get("states", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise BuildError(f"{path} [model] states = {names!r}; expected a list of variable names")
    nominal_of = {e.get("name"): e.get("nominal", 1.0) for e in doc.get("variable", [])}
    index = {v.name: i for i, v in enumerate(variables)}
    states: list[int] = []
    nominals: list[float] = []
    for n in names:
        if n in arrays:
            first, dims = arrays[n]
            size = 1
            for d in dims:
                size *= d
            idx = list(range(first, first + size))
        elif n in index:
            idx = [index[n]]
        else:
            raise BuildError(f"{path} [model] states: {n!r} is not a declared variable")
        for i in idx:
            v = variables[i]
            if v.causality != "local" or v.variability != "continuous":
                raise BuildError(
                    f"{path} [model] states: {v.name!r} is {v.causality}/{v.variability}; "
                    "expected a local continuous variable"
                )
            if i in states:
                raise BuildError(f"{path} [model] states: {v.name!r} listed twice")
            nominal = nominal_of.get(v.base, 1.0)
            if not isinstance(nominal, (int, float)) or not nominal > 0:
                raise BuildError(f"{path} variable {v.base!r}: nominal = {nominal!r}; expected a number > 0")
            states.append(i)
            nominals.append(float(nominal))
    return tuple(states), tuple(nominals)


def rename_variables(spec: ModelSpec, renames: dict[str, str] | None) -> ModelSpec:
    """The model with its variables named as ``renames`` says (own name -> name in the FMU).

    A key is a scalar variable's name (``cog_z``, ``gear_ratio[2]``) or an array's base name
    (``gear_ratio`` -> ``gearbox.ratio``: every element keeps its index, ``gearbox.ratio[2]``). Only
    the names in ``modelDescription.xml`` and the C name table change; the C identifiers, value
    references, start values and physics stay as they are.

    Raises
    ------
    BuildError
        For a key that names no variable, or two variables given the same name.
    """
    if not renames:
        return spec
    names = {v.name for v in spec.variables}
    for key in renames:
        if key not in names and key not in spec.arrays:
            raise BuildError(f"rename {key!r}: no such variable or array in {spec.folder / 'variables.toml'}")
    out = []
    for v in spec.variables:
        new = renames.get(v.name)
        if new is None and v.base in spec.arrays and v.base in renames:
            new = renames[v.base] + v.name[len(v.base) :]
        out.append(v if new is None else replace(v, name=new))
    seen: dict[str, str] = {}
    for old, v in zip(spec.variables, out):
        if v.name in seen:
            raise BuildError(f"rename: {seen[v.name]!r} and {old.name!r} would both be named {v.name!r}")
        seen[v.name] = old.name
    return replace(spec, variables=tuple(out))


def _apply_start_values(spec: ModelSpec, start_values: dict | None) -> list[float | None]:
    starts = [v.start for v in spec.variables]
    names = {v.name: i for i, v in enumerate(spec.variables)}
    for key, value in (start_values or {}).items():
        if key in spec.arrays:  # a whole array given as a sequence
            first, dims = spec.arrays[key]
            size = 1
            for d in dims:
                size *= d
            flat = [float(x) for x in _flatten(value)]
            if len(flat) == 1:  # a scalar fills the whole array, as a scalar `start` in variables.toml does
                flat = flat * size
            if len(flat) > size:
                raise BuildError(f"start value for array {key!r}: {len(flat)} values; at most {size} fit")
            for j, x in enumerate(flat):
                starts[first + j] = x
            continue
        if key not in names:
            raise BuildError(f"start value for {key!r}: no such variable in {spec.folder / 'variables.toml'}")
        v = spec.variables[names[key]]
        if v.causality == "output":
            raise BuildError(f"start value for {key!r}: it is an output")
        starts[names[key]] = float(value)
    return starts


def _flatten(value):
    if isinstance(value, (list, tuple)):
        for item in value:
            yield from _flatten(item)
    elif hasattr(value, "ravel"):
        yield from value.ravel().tolist()
    else:
        yield value


def _c_double(x: float) -> str:
    return repr(float(x)) if x == x and abs(x) != float("inf") else "0.0"


def _vars_header(spec: ModelSpec, starts: list[float | None], guid: str, kind: str = "cs2") -> str:
    n = len(spec.variables)
    _, has_cs, has_me = KINDS[kind]
    lines = [
        "/* generated by refcar.fmubuild: do not edit */",
        "#ifndef MODEL_VARS_H",
        "#define MODEL_VARS_H",
        f'#define MODEL_IDENTIFIER "{spec.identifier}"',
        f'#define MODEL_GUID "{guid}"',
        f"#define NUM_REALS {n}",
        f"#define NUM_STATES {len(spec.states)}",
        f"#define FMU_HAS_CS {int(has_cs)}",
        f"#define FMU_HAS_ME {int(has_me)}",
        f"#define MODEL_SAMPLE_PERIOD {spec.step_size!r}",
    ]
    if spec.states:
        unused0 = "__attribute__((unused))"
        lines.append(f"static const int STATE_VR[NUM_STATES] {unused0} = {{" + ", ".join(map(str, spec.states)) + "};")
        lines.append(
            f"static const double STATE_NOMINAL[NUM_STATES] {unused0} = {{"
            + ", ".join(repr(x) for x in spec.state_nominals)
            + "};"
        )
    else:
        lines.append("static const int STATE_VR[1] __attribute__((unused)) = {0};")
        lines.append("static const double STATE_NOMINAL[1] __attribute__((unused)) = {1.0};")
    declared = set()
    for i, v in enumerate(spec.variables):
        if v.base in spec.arrays:
            if v.base not in declared:
                first, dims = spec.arrays[v.base]
                lines.append(f"#define VR_{v.base} {first}")
                for k, d in enumerate(dims):
                    lines.append(f"#define DIM_{v.base}_{k} {d}")
                declared.add(v.base)
        else:
            lines.append(f"#define VR_{v.base} {i}")
    unused = "__attribute__((unused))"
    lines.append(
        f"static const double VAR_START[NUM_REALS] {unused} = {{"
        + ", ".join(_c_double(s if s is not None else 0.0) for s in starts)
        + "};"
    )
    lines.append(
        f"static const char *const VAR_NAMES[NUM_REALS] {unused} = {{"
        + ", ".join(f'"{v.name}"' for v in spec.variables)
        + "};"
    )
    for flag, pred in (
        ("OUTPUT", lambda v: v.causality == "output"),
        ("INPUT", lambda v: v.causality == "input"),
        ("TUNABLE", lambda v: v.variability == "tunable"),
    ):
        lines.append(
            f"static const int VAR_IS_{flag}[NUM_REALS] {unused} = {{"
            + ", ".join("1" if pred(v) else "0" for v in spec.variables)
            + "};"
        )
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def _units_xml(spec: ModelSpec, extra: tuple[str, ...] = ()) -> list[str]:
    units = sorted({v.unit for v in spec.variables if v.unit} | set(extra))
    out = ["  <UnitDefinitions>"]
    for u in units:
        base = _BASE_UNITS.get(u)
        if base is None:
            out.append(f'    <Unit name="{escape(u)}"/>')
        else:
            attrs = " ".join(f'{k}="{e}"' for k, e in base.items())
            if u == "rpm":
                attrs += f' factor="{_RPM_FACTOR!r}"'
            out.append(
                f'    <Unit name="{escape(u)}"><BaseUnit {attrs}/></Unit>'
                if attrs
                else f'    <Unit name="{escape(u)}"><BaseUnit/></Unit>'
            )
    out.append("  </UnitDefinitions>")
    return out


def _attr(text: str) -> str:
    return escape(text, {chr(34): "&quot;"})


def _model_description(
    spec: ModelSpec, starts: list[float | None], guid: str, sources: list[str], kind: str = "cs2"
) -> str:
    version, has_cs, has_me = KINDS[kind]
    if version == 3:
        return _model_description3(spec, starts, guid, kind)
    n = len(spec.variables)
    files = (
        ["    <SourceFiles>"]
        + [f'      <File name="{s}"/>' for s in sources if s.endswith(".c")]
        + ["    </SourceFiles>"]
    )
    caps = 'canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true"'
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="{escape(spec.name)}" guid="{guid}"'
        f' description="{_attr(spec.description)}" generationTool="refcar.fmubuild {BUILDER_VERSION}"'
        ' variableNamingConvention="structured" numberOfEventIndicators="0">',
    ]
    if has_me:
        out += (
            [f'  <ModelExchange modelIdentifier="{spec.identifier}" completedIntegratorStepNotNeeded="true" {caps}>']
            + files
            + ["  </ModelExchange>"]
        )
    if has_cs:
        out += (
            [
                f'  <CoSimulation modelIdentifier="{spec.identifier}" canHandleVariableCommunicationStepSize="true"'
                f" {caps}>"
            ]
            + files
            + ["  </CoSimulation>"]
        )
    out += _units_xml(spec)
    out.append(
        f'  <DefaultExperiment startTime="{spec.start_time!r}" stopTime="{spec.stop_time!r}"'
        f' stepSize="{spec.step_size!r}"/>'
    )
    out.append("  <ModelVariables>")
    outputs = []
    for i, (v, s) in enumerate(zip(spec.variables, starts)):
        attrs = f'name="{escape(v.name)}" valueReference="{i}" causality="{v.causality}" variability="{v.variability}"'
        if v.causality == "output":
            attrs += ' initial="calculated"'
            outputs.append(i + 1)
        elif v.causality == "local":
            attrs += ' initial="exact"' if s is not None else ' initial="calculated"'
        elif v.causality == "parameter":
            attrs += ' initial="exact"'
        if v.description:
            attrs += f' description="{_attr(v.description)}"'
        real = f'unit="{escape(v.unit)}"' if v.unit else ""
        if s is not None and v.causality != "output":
            real += f' start="{float(s)!r}"'
        out.append(f"    <ScalarVariable {attrs}><Real {real.strip()}/></ScalarVariable>")
    derivatives = []
    if has_me:
        for k, i in enumerate(spec.states):
            v = spec.variables[i]
            derivatives.append(n + k + 1)
            out.append(
                f'    <ScalarVariable name="der({escape(v.name)})" valueReference="{n + k}" causality="local"'
                f' variability="continuous" initial="calculated"'
                f' description="time derivative of {escape(v.name)}"><Real derivative="{i + 1}"/></ScalarVariable>'
            )
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    if outputs:
        out.append("    <Outputs>")
        out += [f'      <Unknown index="{k}"/>' for k in outputs]
        out.append("    </Outputs>")
    if derivatives:
        out.append("    <Derivatives>")
        out += [f'      <Unknown index="{k}"/>' for k in derivatives]
        out.append("    </Derivatives>")
    if outputs or derivatives:
        out.append("    <InitialUnknowns>")
        out += [f'      <Unknown index="{k}"/>' for k in sorted(outputs + derivatives)]
        out.append("    </InitialUnknowns>")
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def _model_description3(spec: ModelSpec, starts: list[float | None], token: str, kind: str) -> str:
    """FMI 3.0 model description: value reference 0 is ``time``, variable i has i + 1."""
    _, has_cs, has_me = KINDS[kind]
    n = len(spec.variables)
    caps = 'canGetAndSetFMUState="true" canSerializeFMUState="true"'
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="3.0" modelName="{escape(spec.name)}" instantiationToken="{token}"'
        f' description="{_attr(spec.description)}" generationTool="refcar.fmubuild {BUILDER_VERSION}"'
        ' variableNamingConvention="structured">',
    ]
    if has_me:
        out.append(
            f'  <ModelExchange modelIdentifier="{spec.identifier}" needsCompletedIntegratorStep="false" {caps}/>'
        )
    if has_cs:
        out.append(
            f'  <CoSimulation modelIdentifier="{spec.identifier}" canHandleVariableCommunicationStepSize="true"'
            f" {caps}/>"
        )
    out += _units_xml(spec, ("s",))
    out.append(
        f'  <DefaultExperiment startTime="{spec.start_time!r}" stopTime="{spec.stop_time!r}"'
        f' stepSize="{spec.step_size!r}"/>'
    )
    out.append("  <ModelVariables>")
    out.append(
        '    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"'
        ' description="simulation time" unit="s"/>'
    )
    outputs = []
    for i, (v, s) in enumerate(zip(spec.variables, starts)):
        attrs = (
            f'name="{escape(v.name)}" valueReference="{i + 1}" causality="{v.causality}" variability="{v.variability}"'
        )
        if v.causality == "output":
            attrs += ' initial="calculated"'
            outputs.append(i + 1)
        elif v.causality == "local":
            attrs += ' initial="exact"' if s is not None else ' initial="calculated"'
        elif v.causality == "parameter":
            attrs += ' initial="exact"'
        if v.description:
            attrs += f' description="{_attr(v.description)}"'
        if v.unit:
            attrs += f' unit="{escape(v.unit)}"'
        if s is not None and v.causality != "output":
            attrs += f' start="{float(s)!r}"'
        out.append(f"    <Float64 {attrs}/>")
    derivatives = []
    if has_me:
        for k, i in enumerate(spec.states):
            v = spec.variables[i]
            vr = n + 1 + k
            derivatives.append(vr)
            out.append(
                f'    <Float64 name="der({escape(v.name)})" valueReference="{vr}" causality="local"'
                f' variability="continuous" initial="calculated" derivative="{i + 1}"'
                f' description="time derivative of {escape(v.name)}"/>'
            )
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    out += [f'    <Output valueReference="{k}"/>' for k in outputs]
    out += [f'    <ContinuousStateDerivative valueReference="{k}"/>' for k in derivatives]
    out += [f'    <InitialUnknown valueReference="{k}"/>' for k in sorted(outputs + derivatives)]
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def _build_description(identifier: str, sources: list[str]) -> str:
    files = "\n".join(f'      <SourceFile name="{s}"/>' for s in sources if s.endswith(".c"))
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
        f'  <BuildConfiguration modelIdentifier="{identifier}">\n'
        '    <SourceFileSet language="C99">\n'
        f"{files}\n"
        '      <PreprocessorDefinition name="_GNU_SOURCE"/>\n'
        '    </SourceFileSet>\n    <Library name="m"/>\n  </BuildConfiguration>\n</fmiBuildDescription>\n'
    )


def _wrapper_files(kind: str) -> list[Path]:
    """The wrapper sources an FMU of this kind is compiled with."""
    version, _, has_me = KINDS[kind]
    common = [WRAPPER_DIR / "refcar_model.h", WRAPPER_DIR / "refcar_sample.c"]
    if version == 2:
        names = ["fmi2_cs.c", "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"]
        if has_me:
            names.append("fmi2_me.c")
        return common + [WRAPPER_DIR / n for n in names]
    return common + [
        WRAPPER3_DIR / n for n in ("fmi3_wrapper.c", "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
    ]


def _fingerprint(spec: ModelSpec, starts, generated_sources: dict[str, str], kind: str = "cs2") -> str:
    h = hashlib.sha256()
    h.update(BUILDER_VERSION.encode())
    h.update(kind.encode())
    for path in sorted(spec.folder.iterdir()):
        if path.is_file() and path.suffix in (".c", ".h", ".toml"):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    for path in _wrapper_files(kind):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    for name in sorted(generated_sources):
        h.update(name.encode())
        h.update(generated_sources[name].encode())
    h.update(json.dumps([None if s is None else float(s) for s in starts]).encode())
    h.update(json.dumps([v.name for v in spec.variables]).encode())
    return h.hexdigest()


def _existing_stamp(fmu: Path) -> str | None:
    try:
        with zipfile.ZipFile(fmu) as z:
            return json.loads(z.read(STAMP_NAME))["fingerprint"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def build_fmu(
    model_dir: str | os.PathLike,
    out_fmu: str | os.PathLike,
    start_values: dict | None = None,
    generated_sources: dict[str, str] | None = None,
    *,
    force: bool = False,
    cc: str | None = None,
    kind: str | None = None,
    renames: dict[str, str] | None = None,
) -> Path:
    """Build (or reuse) the FMU of one reference-car model.

    Parameters
    ----------
    model_dir : path
        Folder holding ``variables.toml``, ``model.c`` and optional further ``*.c``/``*.h``.
    out_fmu : path
        Where the ``.fmu`` goes (written atomically).
    start_values : dict, optional
        Overrides of parameter/input start values, by variable name (arrays by their base name,
        given as a sequence, row-major).
    generated_sources : dict, optional
        Extra files generated at build time, ``{file name: C text}`` (e.g. tables from the XML).
    force : bool
        Rebuild even when the stamp matches.
    cc : str, optional
        C compiler (default: ``$CC`` or ``gcc``).
    kind : str, optional
        FMU kind, one of :data:`KINDS` (``cs2``: FMI 2.0 co-simulation, ``me2``, ``cs3``, ``me3``,
        ``csme2``/``csme3``: both interfaces); default: from the file name (:func:`kind_of_path`,
        ``static_me3.fmu`` -> ``me3``), else ``cs2``.
    renames : dict, optional
        The names the FMU gives its variables, by the model's own name (:func:`rename_variables`);
        start values are still given by the model's own names.

    Returns
    -------
    pathlib.Path
        The FMU path.

    Raises
    ------
    BuildError
        On a malformed model folder or a compiler error (with gcc's output).
    """
    model_dir = Path(model_dir)
    out_fmu = Path(out_fmu)
    generated_sources = dict(generated_sources or {})
    kind = kind_of_path(out_fmu) if kind is None else kind
    if kind not in KINDS:
        raise BuildError(f"FMU kind {kind!r} for {out_fmu}; expected one of {', '.join(KINDS)}")
    spec = read_model_spec(model_dir)
    starts = _apply_start_values(spec, start_values)
    spec = rename_variables(spec, renames)
    fingerprint = _fingerprint(spec, starts, generated_sources, kind)
    if not force and out_fmu.exists() and _existing_stamp(out_fmu) == fingerprint:
        return out_fmu
    guid = "{" + str(_uuid_from(fingerprint)) + "}"

    with tempfile.TemporaryDirectory(prefix="refcar-fmu-") as tmp_name:
        tmp = Path(tmp_name)
        src = tmp / "fmu" / "sources"
        src.mkdir(parents=True)
        for path in sorted(model_dir.iterdir()):
            if path.is_file() and path.suffix in (".c", ".h"):
                shutil.copy2(path, src / path.name)
        for name, text in generated_sources.items():
            if "/" in name or not name.endswith((".c", ".h")):
                raise BuildError(f"generated source name {name!r}: expected a plain *.c or *.h file name")
            (src / name).write_text(text)
        for path in _wrapper_files(kind):
            shutil.copy2(path, src / path.name)
        (src / "model_vars.h").write_text(_vars_header(spec, starts, guid, kind))
        sources = sorted(p.name for p in src.iterdir())
        (src / "buildDescription.xml").write_text(_build_description(spec.identifier, sources))
        (tmp / "fmu" / "modelDescription.xml").write_text(_model_description(spec, starts, guid, sources, kind))
        bindir = tmp / "fmu" / "binaries" / ("linux64" if KINDS[kind][0] == 2 else "x86_64-linux")
        bindir.mkdir(parents=True)
        compiler = cc or os.environ.get("CC", "gcc")
        cmd = (
            [
                compiler,
                "-shared",
                "-fPIC",
                "-O2",
                "-std=gnu99",
                "-fvisibility=default",
                "-I",
                str(src),
                "-o",
                str(bindir / f"{spec.identifier}.so"),
            ]
            + [str(src / s) for s in sources if s.endswith(".c")]
            + ["-lm"]
        )
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True)
        except FileNotFoundError:
            raise BuildError(f"C compiler {compiler!r} not found; install gcc or set CC") from None
        if proc.returncode != 0:
            raise BuildError(f"compiling {model_dir} failed:\n{proc.stderr.strip()}")
        res = tmp / "fmu" / "resources"
        res.mkdir()
        (res / Path(STAMP_NAME).name).write_text(json.dumps({"fingerprint": fingerprint, "model": spec.name}))
        out_fmu.parent.mkdir(parents=True, exist_ok=True)
        partial = out_fmu.with_name(out_fmu.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            root = tmp / "fmu"
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=(2020, 1, 1, 0, 0, 0))
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    z.writestr(info, path.read_bytes())
        os.replace(partial, out_fmu)
    return out_fmu


def _uuid_from(hexdigest: str):
    import uuid

    return uuid.UUID(hexdigest[:32])
