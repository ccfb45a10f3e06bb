"""Build FMI 2.0 co-simulation FMUs of the reference car from the project's own C sources.

A model is a folder with ``variables.toml`` and ``model.c`` (see ``docs/fmu-models.md``). The builder
generates ``model_vars.h`` and ``modelDescription.xml``, compiles the model with the project's
generic wrapper (``refcar/fmi2/fmi2_cs.c``) using gcc, and zips the FMU with its sources inside
(``sources/`` + ``buildDescription.xml``), so that ``fmpy compile`` can rebuild it elsewhere.

A build is skipped when the FMU at the target path carries a stamp of the same sources, generated
sources and start values.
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
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

__all__ = ["ModelVariable", "ModelSpec", "read_model_spec", "build_fmu", "BuildError"]

WRAPPER_DIR = Path(__file__).resolve().parent / "fmi2"
STAMP_NAME = "resources/refcar_build_stamp.json"
BUILDER_VERSION = "1"

_CAUSALITIES = {"parameter", "input", "output", "local"}
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

# SI base-unit exponents of the units the reference models use (for UnitDefinitions).
_BASE_UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1}, "kg": {"kg": 1}, "s": {"s": 1}, "rad": {"rad": 1}, "1": {},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}, "kg.m2": {"kg": 1, "m": 2},
    "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2}, "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2}, "Pa": {"kg": 1, "m": -1, "s": -2}, "m2": {"m": 2},
    "W": {"kg": 1, "m": 2, "s": -3}, "J": {"kg": 1, "m": 2, "s": -2}, "kg/m3": {"kg": 1, "m": -3},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "1/m": {"m": -1}, "m/rad": {"m": 1, "rad": -1}, "rpm": {"rad": 1, "s": -1},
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
            variables.append(ModelVariable(n, causality, variability, s, str(entry.get("unit", "1")),
                                           str(entry.get("description", "")), name))
    if not variables:
        raise BuildError(f"{path}: declares no variable")
    return ModelSpec(folder, model["name"], model["identifier"], str(model.get("description", "")),
                     float(model.get("start_time", 0.0)), float(model.get("stop_time", 1.0)),
                     float(model.get("step_size", 1e-3)), tuple(variables), arrays)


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


def _vars_header(spec: ModelSpec, starts: list[float | None], guid: str) -> str:
    n = len(spec.variables)
    lines = ["/* generated by refcar.fmubuild: do not edit */", "#ifndef MODEL_VARS_H", "#define MODEL_VARS_H",
             f'#define MODEL_IDENTIFIER "{spec.identifier}"', f'#define MODEL_GUID "{guid}"',
             f"#define NUM_REALS {n}"]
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
            lines.append(f"#define VR_{v.name} {i}")
    unused = "__attribute__((unused))"
    lines.append(f"static const double VAR_START[NUM_REALS] {unused} = {{"
                 + ", ".join(_c_double(s if s is not None else 0.0) for s in starts) + "};")
    lines.append(f"static const char *const VAR_NAMES[NUM_REALS] {unused} = {{"
                 + ", ".join(f'"{v.name}"' for v in spec.variables) + "};")
    for flag, pred in (("OUTPUT", lambda v: v.causality == "output"),
                       ("INPUT", lambda v: v.causality == "input"),
                       ("TUNABLE", lambda v: v.variability == "tunable")):
        lines.append(f"static const int VAR_IS_{flag}[NUM_REALS] {unused} = {{"
                     + ", ".join("1" if pred(v) else "0" for v in spec.variables) + "};")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def _model_description(spec: ModelSpec, starts: list[float | None], guid: str, sources: list[str]) -> str:
    units = sorted({v.unit for v in spec.variables if v.unit})
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="2.0" modelName="{escape(spec.name)}" guid="{guid}"'
           f' description="{escape(spec.description, {chr(34): "&quot;"})}" generationTool="refcar.fmubuild {BUILDER_VERSION}"'
           ' variableNamingConvention="structured" numberOfEventIndicators="0">',
           f'  <CoSimulation modelIdentifier="{spec.identifier}" canHandleVariableCommunicationStepSize="true"'
           ' canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">',
           "    <SourceFiles>"]
    out += [f'      <File name="{s}"/>' for s in sources if s.endswith(".c")]
    out += ["    </SourceFiles>", "  </CoSimulation>", "  <UnitDefinitions>"]
    for u in units:
        base = _BASE_UNITS.get(u)
        if base is None:
            out.append(f'    <Unit name="{escape(u)}"/>')
        else:
            attrs = " ".join(f'{k}="{e}"' for k, e in base.items())
            if u == "rpm":
                attrs += f' factor="{_RPM_FACTOR!r}"'
            out.append(f'    <Unit name="{escape(u)}"><BaseUnit {attrs}/></Unit>' if attrs
                       else f'    <Unit name="{escape(u)}"><BaseUnit/></Unit>')
    out.append("  </UnitDefinitions>")
    out.append(f'  <DefaultExperiment startTime="{spec.start_time!r}" stopTime="{spec.stop_time!r}"'
               f' stepSize="{spec.step_size!r}"/>')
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
            attrs += f' description="{escape(v.description, {chr(34): "&quot;"})}"'
        real = f'unit="{escape(v.unit)}"' if v.unit else ""
        if s is not None and not (v.causality == "local" and False):
            if v.causality != "output":
                real += f' start="{float(s)!r}"'
        out.append(f"    <ScalarVariable {attrs}><Real {real.strip()}/></ScalarVariable>")
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    if outputs:
        out.append("    <Outputs>")
        out += [f'      <Unknown index="{k}"/>' for k in outputs]
        out.append("    </Outputs>")
        out.append("    <InitialUnknowns>")
        out += [f'      <Unknown index="{k}"/>' for k in outputs]
        out.append("    </InitialUnknowns>")
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def _build_description(identifier: str, sources: list[str]) -> str:
    files = "\n".join(f'      <SourceFile name="{s}"/>' for s in sources if s.endswith(".c"))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{identifier}">\n'
            '    <SourceFileSet language="C99">\n'
            f"{files}\n"
            '      <PreprocessorDefinition name="_GNU_SOURCE"/>\n'
            "    </SourceFileSet>\n    <Library name=\"m\"/>\n  </BuildConfiguration>\n</fmiBuildDescription>\n")


def _fingerprint(spec: ModelSpec, starts, generated_sources: dict[str, str]) -> str:
    h = hashlib.sha256()
    h.update(BUILDER_VERSION.encode())
    for path in sorted(spec.folder.iterdir()):
        if path.is_file() and path.suffix in (".c", ".h", ".toml"):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    for path in sorted(WRAPPER_DIR.iterdir()):
        if path.is_file():
            h.update(path.name.encode())
            h.update(path.read_bytes())
    for name in sorted(generated_sources):
        h.update(name.encode())
        h.update(generated_sources[name].encode())
    h.update(json.dumps([None if s is None else float(s) for s in starts]).encode())
    return h.hexdigest()


def _existing_stamp(fmu: Path) -> str | None:
    try:
        with zipfile.ZipFile(fmu) as z:
            return json.loads(z.read(STAMP_NAME))["fingerprint"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def build_fmu(model_dir: str | os.PathLike, out_fmu: str | os.PathLike, start_values: dict | None = None,
              generated_sources: dict[str, str] | None = None, *, force: bool = False,
              cc: str | None = None) -> Path:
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
    spec = read_model_spec(model_dir)
    starts = _apply_start_values(spec, start_values)
    fingerprint = _fingerprint(spec, starts, generated_sources)
    if not force and out_fmu.exists() and _existing_stamp(out_fmu) == fingerprint:
        return out_fmu
    guid = "{" + str(_uuid_from(fingerprint)) + "}"

    with tempfile.TemporaryDirectory(prefix="refcar-fmu-") as tmp:
        tmp = Path(tmp)
        src = tmp / "fmu" / "sources"
        src.mkdir(parents=True)
        for path in sorted(model_dir.iterdir()):
            if path.is_file() and path.suffix in (".c", ".h"):
                shutil.copy2(path, src / path.name)
        for name, text in generated_sources.items():
            if "/" in name or not name.endswith((".c", ".h")):
                raise BuildError(f"generated source name {name!r}: expected a plain *.c or *.h file name")
            (src / name).write_text(text)
        for path in WRAPPER_DIR.iterdir():
            if path.is_file() and path.suffix in (".c", ".h"):
                shutil.copy2(path, src / path.name)
        (src / "model_vars.h").write_text(_vars_header(spec, starts, guid))
        sources = sorted(p.name for p in src.iterdir())
        (src / "buildDescription.xml").write_text(_build_description(spec.identifier, sources))
        (tmp / "fmu" / "modelDescription.xml").write_text(_model_description(spec, starts, guid, sources))
        bindir = tmp / "fmu" / "binaries" / "linux64"
        bindir.mkdir(parents=True)
        compiler = cc or os.environ.get("CC", "gcc")
        cmd = [compiler, "-shared", "-fPIC", "-O2", "-std=gnu99", "-fvisibility=default", "-I", str(src),
               "-o", str(bindir / f"{spec.identifier}.so")] + [str(src / s) for s in sources if s.endswith(".c")] + ["-lm"]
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
