"""refcar.fmubuild: FMUs from the project's C sources (validation, contents, stamps, arrays, FMU state)."""

from __future__ import annotations

import os
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from refcar.fmubuild import BuildError, build_fmu, read_model_spec

REPO = Path(__file__).resolve().parents[2]
STATIC = REPO / "src" / "refcar" / "fmus" / "static"
RES = REPO / "tests" / "resources" / "fmus"

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="needs gcc")


@pytest.fixture(scope="module")
def static_fmu(tmp_path_factory):
    return build_fmu(STATIC, tmp_path_factory.mktemp("static") / "static.fmu")


@pytest.fixture(scope="module")
def array_fmu(tmp_path_factory):
    return build_fmu(RES / "array_model", tmp_path_factory.mktemp("array") / "array_model.fmu")


def _variables(fmu: Path) -> dict[str, ET.Element]:
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return {sv.attrib["name"]: sv for sv in root.iter("ScalarVariable")}


def _real(sv: ET.Element) -> ET.Element:
    """The ``<Real>`` element of a scalar variable."""
    real = sv.find("Real")
    assert real is not None, sv.attrib
    return real


def _start(fmu: Path, name: str) -> float:
    return float(_real(_variables(fmu)[name]).attrib["start"])


# --- validity and contents --------------------------------------------------------------------


def test_static_fmu_passes_fmpy_validation(static_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(static_fmu)) == []


def test_fmu_carries_sources_build_description_and_binary(static_fmu):
    with zipfile.ZipFile(static_fmu) as z:
        names = set(z.namelist())
        bd = ET.fromstring(z.read("sources/buildDescription.xml"))
    for f in ("model.c", "fmi2_cs.c", "model_vars.h", "buildDescription.xml", "refcar_model.h"):
        assert f"sources/{f}" in names, f
    assert "modelDescription.xml" in names
    assert any(n.startswith("binaries/linux64/") and n.endswith(".so") for n in names)
    listed = {e.attrib["name"] for e in bd.iter("SourceFile")}
    assert {"model.c", "fmi2_cs.c"} <= listed
    assert all(n.endswith(".c") for n in listed)


def test_model_description_matches_variables_toml(static_fmu):
    spec = read_model_spec(STATIC)
    md = _variables(static_fmu)
    assert list(md) == [v.name for v in spec.variables]
    for i, v in enumerate(spec.variables):
        el = md[v.name]
        assert int(el.attrib["valueReference"]) == i
        assert el.get("causality") == v.causality
    assert float(_real(md["m_chassis"]).attrib["start"]) == 497.0
    assert _real(md["total_mass"]).get("start") is None  # outputs carry no start


# --- skip when up to date, rebuild on change ---------------------------------------------------


def test_second_build_is_skipped_and_changed_start_rebuilds(tmp_path):
    out = tmp_path / "s.fmu"
    build_fmu(STATIC, out, {"m_driver": 80.0})
    t0 = out.stat().st_mtime_ns
    data0 = out.read_bytes()
    os.utime(out, ns=(t0 - 10**9, t0 - 10**9))  # make any rewrite visible even on coarse clocks
    t_old = out.stat().st_mtime_ns
    build_fmu(STATIC, out, {"m_driver": 80.0})
    assert out.stat().st_mtime_ns == t_old, "identical inputs must not rebuild"
    assert out.read_bytes() == data0
    build_fmu(STATIC, out, {"m_driver": 91.5})
    assert out.stat().st_mtime_ns != t_old
    assert _start(out, "m_driver") == 91.5
    assert _start(out, "m_chassis") == 497.0  # the others keep their variables.toml start
    # a changed source file also rebuilds (the stamp covers the model folder)
    model = tmp_path / "model"
    shutil.copytree(RES / "failing_model", model)
    f = build_fmu(model, tmp_path / "f.fmu")
    t1 = f.stat().st_mtime_ns
    os.utime(f, ns=(t1 - 10**9, t1 - 10**9))
    t1 = f.stat().st_mtime_ns
    (model / "model.c").write_text((model / "model.c").read_text() + "\n/* touched */\n")
    build_fmu(model, f)
    assert f.stat().st_mtime_ns != t1


def test_force_rebuilds(tmp_path):
    out = build_fmu(RES / "failing_model", tmp_path / "f.fmu")
    t0 = out.stat().st_mtime_ns
    os.utime(out, ns=(t0 - 10**9, t0 - 10**9))
    t_old = out.stat().st_mtime_ns
    build_fmu(RES / "failing_model", out, force=True)
    assert out.stat().st_mtime_ns != t_old


# --- malformed variables.toml --------------------------------------------------------------------

_GOOD_HEAD = '[model]\nname = "T"\nidentifier = "t_model"\n\n'
_MODEL_C = (
    '#include "refcar_model.h"\nint model_setup(ModelInstance *m) { (void)m; return 0; }\n'
    "int model_step(ModelInstance *m, double t, double h) { (void)m; (void)t; (void)h; return 0; }\n"
)


def _model(tmp_path: Path, variables: str) -> Path:
    folder = tmp_path / "bad"
    folder.mkdir(exist_ok=True)
    (folder / "variables.toml").write_text(_GOOD_HEAD + variables)
    (folder / "model.c").write_text(_MODEL_C)
    return folder


@pytest.mark.parametrize(
    "variables, match",
    [
        ('[[variable]]\nname = "a"\ncausality = "paramter"\nstart = 1.0\n', r"\(a\): causality = 'paramter'"),
        ('[[variable]]\nname = "y_out"\ncausality = "output"\nstart = 1.0\n', r"\(y_out\): an output takes no start"),
        (
            '[[variable]]\nname = "a"\ncausality = "parameter"\nstart = 1.0\n'
            '[[variable]]\nname = "a"\ncausality = "local"\n',
            r"name 'a' declared twice",
        ),
        ('[[variable]]\nname = "k_in"\ncausality = "input"\n', r"\(k_in\): a input needs a start value"),
        ('[[variable]]\nname = "2bad"\ncausality = "local"\n', r"name = '2bad'; expected a C identifier"),
        (
            '[[variable]]\nname = "arr"\ncausality = "local"\ndims = [2]\nstart = [1.0, 2.0, 3.0]\n',
            r"\(arr\): 3 start values for 2 elements",
        ),
        ('[[variable]]\nname = "arr"\ncausality = "local"\ndims = [0]\n', r"\(arr\): dims = \[0\]"),
    ],
)
def test_bad_variables_toml_raises_build_error_naming_the_variable(tmp_path, variables, match):
    folder = _model(tmp_path, variables)
    with pytest.raises(BuildError, match=match):
        build_fmu(folder, tmp_path / "bad.fmu")
    assert not (tmp_path / "bad.fmu").exists()


def test_bad_start_value_override_and_compiler_error(tmp_path):
    with pytest.raises(BuildError, match=r"start value for 'no_such_var': no such variable"):
        build_fmu(STATIC, tmp_path / "s.fmu", {"no_such_var": 1.0})
    with pytest.raises(BuildError, match=r"start value for 'total_mass': it is an output"):
        build_fmu(STATIC, tmp_path / "s.fmu", {"total_mass": 1.0})
    folder = _model(tmp_path, '[[variable]]\nname = "a"\ncausality = "parameter"\nstart = 1.0\n')
    (folder / "model.c").write_text(_MODEL_C + "int broken( {\n")
    with pytest.raises(BuildError, match=r"compiling .* failed:\n.*model\.c"):
        build_fmu(folder, tmp_path / "b.fmu")
    assert not (tmp_path / "b.fmu").exists()


# --- array variables -------------------------------------------------------------------------------


def test_array_variables_expand_to_structured_names_and_contiguous_refs(array_fmu):
    md = _variables(array_fmu)
    names = list(md)
    assert names == [
        "gain",
        "p[1,1]",
        "p[1,2]",
        "p[1,3]",
        "p[2,1]",
        "p[2,2]",
        "p[2,3]",
        "col_sum[1]",
        "col_sum[2]",
        "col_sum[3]",
        "weighted",
    ]
    vrs = [int(md[n].attrib["valueReference"]) for n in names]
    assert vrs == list(range(len(names)))
    assert [float(_real(md[f"p[{i},{j}]"]).attrib["start"]) for i in (1, 2) for j in (1, 2, 3)] == [
        1.0,
        2.0,
        3.0,
        4.0,
        5.0,
        6.0,
    ]
    with zipfile.ZipFile(array_fmu) as z:
        header = z.read("sources/model_vars.h").decode()
    assert "#define VR_p 1" in header and "#define DIM_p_0 2" in header and "#define DIM_p_1 3" in header
    assert "#define VR_col_sum 7" in header


def test_array_model_reads_its_block_row_major(array_fmu, tmp_path):
    from carparam.fmu.simulate import simulate_fmu

    r = simulate_fmu(array_fmu)[-1]
    # p = [[1, 2, 3], [4, 5, 6]]: column sums 5 7 9, weighted sum_k (k+1) p_k = 1+4+9+16+25+36
    assert (r["col_sum[1]"], r["col_sum[2]"], r["col_sum[3]"]) == (5.0, 7.0, 9.0)
    assert r["weighted"] == 91.0
    # start value of one element at run time
    r = simulate_fmu(array_fmu, start_values={"p[2,3]": 10.0, "gain": 2.0})[-1]
    assert r["col_sum[3]"] == 2.0 * 13.0 and r["weighted"] == 2.0 * (91.0 + 6.0 * 4.0)
    # a whole array baked in at build time, given as a nested sequence (row-major)
    f = build_fmu(RES / "array_model", tmp_path / "a2.fmu", {"p": np.array([[0.5, 0.0, 1.0], [2.0, 3.0, 4.0]])})
    r = simulate_fmu(f)[-1]
    assert (r["col_sum[1]"], r["col_sum[2]"], r["col_sum[3]"]) == (2.5, 3.0, 5.0)
    assert r["weighted"] == 0.5 + 3.0 + 4 * 2.0 + 5 * 3.0 + 6 * 4.0
    with pytest.raises(BuildError, match=r"array 'p': 7 values; at most 6"):
        build_fmu(RES / "array_model", tmp_path / "a3.fmu", {"p": list(range(7))})


# --- FMU state -------------------------------------------------------------------------------------


def _slave(fmu: Path, unzip: Path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    extract(str(fmu), str(unzip))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(unzip),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="state-test",
    )
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    return slave, vrs


def _advance(slave, t, h, n):
    for _ in range(n):
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
    return t


def test_get_set_fmu_state_round_trip_is_bitwise(static_fmu, tmp_path):
    slave, vrs = _slave(static_fmu, tmp_path / "unz")
    out = [vrs[n] for n in ("body_heave", "body_pitch", "fz_fl", "fz_rr", "wc_rl_z", "max_speed_residual")]
    out += list(range(vrs["q[1]"], vrs["q[1]"] + 7)) + list(range(vrs["qd[1]"], vrs["qd[1]"] + 7))
    h = 0.005
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.setReal([vrs["m_driver"]], [95.0])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        t = _advance(slave, 0.0, h, 200)  # 1 s
        state = slave.getFMUstate()
        snapshot = np.array(slave.getReal(out))
        t_end = _advance(slave, t, h, 200)  # 1 s more
        first = np.array(slave.getReal(out))
        assert not np.array_equal(first, snapshot)  # the run moved on
        slave.setFMUstate(state)
        assert np.array(slave.getReal(out)).tobytes() == snapshot.tobytes()
        assert _advance(slave, t, h, 200) == t_end
        second = np.array(slave.getReal(out))
        assert second.tobytes() == first.tobytes()
        # serialised state too
        blob = slave.serializeFMUstate(state)
        slave.freeFMUstate(state)
        state2 = slave.deSerializeFMUstate(blob)
        slave.setFMUstate(state2)
        _advance(slave, t, h, 200)
        assert np.array(slave.getReal(out)).tobytes() == first.tobytes()
        slave.freeFMUstate(state2)
        # reset brings back the start values (and the run repeats bitwise)
        slave.reset()
        slave.setupExperiment(startTime=0.0)
        slave.setReal([vrs["m_driver"]], [95.0])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        _advance(slave, 0.0, h, 400)
        assert np.array(slave.getReal(out)).tobytes() == first.tobytes()
        slave.terminate()
    finally:
        slave.freeInstance()


def test_fixed_parameter_cannot_be_set_after_initialisation(static_fmu, tmp_path):
    from fmpy.fmi1 import FMICallException

    slave, vrs = _slave(static_fmu, tmp_path / "unz")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        with pytest.raises(FMICallException):
            slave.setReal([vrs["m_driver"]], [1.0])
    finally:
        slave.freeInstance()


def test_scalar_start_value_for_an_array_fills_it_or_is_refused(tmp_path):
    try:
        f = build_fmu(RES / "array_model", tmp_path / "a.fmu", {"p": 2.0})
    except BuildError:
        return
    starts = [_start(f, f"p[{i},{j}]") for i in (1, 2) for j in (1, 2, 3)]
    assert starts == [2.0] * 6
