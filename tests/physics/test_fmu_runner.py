"""carparam.fmu: simulate_fmu / run_batch against closed forms, bad FMUs, failures, mappings."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from carparam.errors import FmuError, InputFileError
from carparam.fmu.batch import BatchCase, run_batch
from carparam.fmu.description import check_variables
from carparam.fmu.mapping import read_experiment_mapping
from carparam.fmu.simulate import simulate_fmu

REPO = Path(__file__).resolve().parents[2]
RES = REPO / "tests" / "resources" / "fmus"
STATIC_MAPPING = REPO / "data" / "cars" / "f3-ref" / "mappings" / "static.toml"

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="needs gcc")

# oscillator defaults (tests/resources/fmus/oscillator/variables.toml)
M, K, C, X0 = 2.0, 300.0, 1.5, 0.01


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from refcar.fmubuild import build_fmu

    d = tmp_path_factory.mktemp("fmus")
    return {n: build_fmu(RES / n, d / f"{n}.fmu") for n in ("oscillator", "nan_model", "failing_model")}


def _free_response(t, x0, v0, m, k, c):
    wn = np.sqrt(k / m)
    zeta = c / (2.0 * np.sqrt(k * m))
    wd = wn * np.sqrt(1.0 - zeta**2)
    return np.exp(-zeta * wn * t) * (x0 * np.cos(wd * t) + (v0 + zeta * wn * x0) / wd * np.sin(wd * t))


def test_free_oscillation_matches_closed_form(fmus):
    r = simulate_fmu(fmus["oscillator"], start_values={"v0": 0.2}, output=["pos", "vel"])
    t = r["time"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.0) and len(t) == 2001
    assert_allclose(r["pos"], _free_response(t, X0, 0.2, M, K, C), rtol=0, atol=1e-10)


def _zoh_reference(times, u, x0, v0):
    """Exact discretisation of m x'' + c x' + k x = u with u held over each step (matrix exponential)."""
    from scipy.linalg import expm

    a = np.array([[0.0, 1.0], [-K / M, -C / M]])
    b = np.array([0.0, 1.0 / M])
    h = times[1] - times[0]
    big = np.zeros((3, 3))
    big[:2, :2] = a * h
    big[:2, 2] = b * h
    e = expm(big)
    ad, bd = e[:2, :2], e[:2, 2]
    s = np.empty((len(times), 2))
    s[0] = (x0, v0)
    for i in range(1, len(times)):
        s[i] = ad @ s[i - 1] + bd * u[i - 1]
    return s


def test_input_time_series_matches_independent_integrations(fmus):
    from scipy.integrate import solve_ivp

    tin = np.array([0.0, 0.4, 0.8, 1.2, 2.0])
    uin = np.array([0.0, 6.0, 6.0, -3.0, 0.0])  # [N]
    inputs = np.zeros(len(tin), dtype=[("time", float), ("u", float)])
    inputs["time"], inputs["u"] = tin, uin
    r = simulate_fmu(fmus["oscillator"], inputs=inputs, start_values={"x0": 0.0}, output=["pos", "vel"])
    t = r["time"]
    # 1) the documented semantics: u linearly interpolated at each communication point, held over the step
    ref = _zoh_reference(t, np.interp(t, tin, uin), 0.0, 0.0)
    assert_allclose(r["pos"], ref[:, 0], rtol=0, atol=1e-11)
    assert_allclose(r["vel"], ref[:, 1], rtol=0, atol=1e-9)
    # 2) an adaptive integration of the continuous input: agrees to O(step) (step 1 ms; holding u over a
    #    step lags it by half a step, about 0.4 % of the amplitude here; a whole-step lag would double it)
    sol = solve_ivp(
        lambda tt, y: [y[1], (np.interp(tt, tin, uin) - C * y[1] - K * y[0]) / M],
        (0.0, 2.0),
        [0.0, 0.0],
        t_eval=t,
        rtol=1e-10,
        atol=1e-12,
        max_step=0.01,
    )
    amplitude = np.max(np.abs(sol.y[0]))
    assert amplitude > 0.01  # the input really moved the mass (6 N / 300 N/m = 20 mm)
    assert np.max(np.abs(r["pos"] - sol.y[0])) < 5e-3 * amplitude
    # static deflection where the input is constant and the transient has decayed a little
    assert r["pos"][-1] == pytest.approx(ref[-1, 0], abs=1e-12)


def test_output_interval_and_stop_time(fmus):
    r = simulate_fmu(fmus["oscillator"], output=["pos"], stop_time=0.5, output_interval=0.1)
    assert_allclose(r["time"], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-12)
    assert_allclose(r["pos"], _free_response(r["time"], X0, 0.0, M, K, C), atol=1e-10)
    full = simulate_fmu(fmus["oscillator"], output=["pos"], stop_time=0.5)
    assert_allclose(full["pos"][::100], r["pos"], rtol=0, atol=0)  # same steps, just fewer recorded


@pytest.mark.parametrize("step", [0.3, 0.28])
def test_run_ends_exactly_at_stop_time(fmus, step):
    r = simulate_fmu(fmus["oscillator"], output=["pos"], stop_time=1.0, step_size=step)
    assert r["time"][-1] == pytest.approx(1.0, abs=1e-12)
    assert r["pos"][-1] == pytest.approx(_free_response(1.0, X0, 0.0, M, K, C), abs=1e-9)


def test_concurrent_threads_get_their_own_results(fmus):
    import threading
    from concurrent.futures import ThreadPoolExecutor

    ks = [100.0 + 10.0 * i for i in range(24)]
    serial = [
        simulate_fmu(fmus["oscillator"], start_values={"k": k}, output=["pos"], stop_time=1.0)["pos"][-1] for k in ks
    ]
    barrier = threading.Barrier(4)

    def run(k):
        try:
            barrier.wait(timeout=5)
        except threading.BrokenBarrierError:
            pass
        return simulate_fmu(fmus["oscillator"], start_values={"k": k}, output=["pos"], stop_time=1.0)["pos"][-1]

    with ThreadPoolExecutor(4) as ex:
        futures = [ex.submit(run, k) for k in ks]
    got = []
    for f in futures:
        try:
            got.append(f.result())
        except FmuError:
            got.append(None)
    assert got == serial


def test_run_batch_chunk_cache_reuses_finished_chunks(fmus, tmp_path, monkeypatch):
    import carparam.fmu.batch as batch

    cases = [BatchCase(start_values={"k": 100.0 + 50.0 * i}) for i in range(6)]
    first = run_batch(
        fmus["oscillator"], cases, output=["pos"], chunk_size=2, stop_time=0.5, chunk_cache=tmp_path / "chunks"
    )
    assert len(list((tmp_path / "chunks").glob("*.npz"))) == 3

    def must_not_run(*args, **kwargs):
        raise AssertionError("a cached chunk was simulated again")

    monkeypatch.setattr(batch, "_run_chunk", must_not_run)
    again = run_batch(
        fmus["oscillator"], cases, output=["pos"], chunk_size=2, stop_time=0.5, chunk_cache=tmp_path / "chunks"
    )
    assert all(a.tobytes() == b.tobytes() for a, b in zip(first, again))
    monkeypatch.undo()
    # a changed case re-runs its chunk only
    calls: list[int] = []
    real = batch._run_chunk

    def counted(*a, **k):
        calls.append(len(a[1]))
        return real(*a, **k)

    monkeypatch.setattr(batch, "_run_chunk", counted)
    changed = cases[:5] + [BatchCase(start_values={"k": 999.0})]
    out = run_batch(
        fmus["oscillator"],
        changed,
        output=["pos"],
        chunk_size=2,
        stop_time=0.5,
        chunk_cache=tmp_path / "chunks",
        isolate=False,  # the counting stand-in runs in this process
    )
    assert calls == [2]
    assert out[5]["pos"][-1] == pytest.approx(_free_response(0.5, X0, 0.0, M, 999.0, C), abs=1e-10)
    assert out[0].tobytes() == first[0].tobytes()


def test_run_batch_parallel_equals_serial_bitwise(fmus):
    cases = [BatchCase(start_values={"k": 100.0 + 20.0 * i, "x0": 0.001 * i}) for i in range(12)]
    cases.append(BatchCase(start_values={"k": 250.0}, stop_time=0.3))
    seen = []
    serial = run_batch(
        fmus["oscillator"],
        cases,
        output=["pos", "vel"],
        n_jobs=1,
        stop_time=1.0,
        progress=lambda done, total: seen.append((done, total)),
    )
    parallel = run_batch(fmus["oscillator"], cases, output=["pos", "vel"], n_jobs=2, chunk_size=3, stop_time=1.0)
    assert len(serial) == len(parallel) == len(cases)
    for a, b in zip(serial, parallel):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    # case order kept, each case its own parameters: compare with the closed form
    for i in (0, 5, 11):
        assert_allclose(
            serial[i]["pos"], _free_response(serial[i]["time"], 0.001 * i, 0.0, M, 100.0 + 20.0 * i, C), atol=1e-10
        )
    assert serial[-1]["time"][-1] == pytest.approx(0.3)  # per-case stop time wins over the batch option
    assert seen[-1] == (len(cases), len(cases)) and [d for d, _ in seen] == sorted(d for d, _ in seen)
    assert run_batch(fmus["oscillator"], [], output=["pos"]) == []


def test_missing_variable_lists_closest_names(fmus):
    with pytest.raises(FmuError, match=r"'posn' \(closest: pos"):
        simulate_fmu(fmus["oscillator"], output=["posn"])
    with pytest.raises(FmuError, match=r"2 .*not in the FMU: 'kk' \(closest: k\); 'vell' \(closest: vel"):
        run_batch(fmus["oscillator"], [BatchCase(start_values={"kk": 1.0})], output=["vell"])
    with pytest.raises(FmuError, match=r"\(mapping my\.toml\).*'total_mas' \(closest: total_mass"):
        check_variables(_static_fmu_path(fmus), ["total_mas", "total_mass"], mapping_file="my.toml")


def _static_fmu_path(fmus) -> Path:
    from refcar.fmubuild import build_fmu

    return build_fmu(REPO / "src" / "refcar" / "fmus" / "static", fmus["oscillator"].parent / "static.fmu")


def test_input_must_be_an_input_variable(fmus):
    bad = np.zeros(2, dtype=[("time", float), ("k", float)])
    bad["time"] = [0.0, 1.0]
    with pytest.raises(FmuError, match=r"'k' is given as an input but its causality is parameter"):
        simulate_fmu(fmus["oscillator"], inputs=bad)
    with pytest.raises(FmuError, match=r"structured array with a 'time' field"):
        simulate_fmu(fmus["oscillator"], inputs=np.zeros((2, 2)))


def test_not_an_fmu(tmp_path):
    text = tmp_path / "notes.fmu"
    text.write_text("this is not a zip archive\n")
    with pytest.raises(FmuError, match=r"notes\.fmu: not an FMU \(not a zip archive\)"):
        simulate_fmu(text)
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("readme.txt", "no model description here")
    with pytest.raises(FmuError, match=r"empty\.fmu: not an FMU \(no modelDescription\.xml inside\)"):
        simulate_fmu(empty)
    with pytest.raises(FmuError, match=r"not an FMU"):
        run_batch(empty, [BatchCase()], output=["y"])
    with pytest.raises(FmuError, match=r"FMU not found"):
        run_batch(tmp_path / "missing.fmu", [BatchCase()], output=["y"])
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(broken, "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'")
    with pytest.raises(FmuError, match=r"unreadable modelDescription\.xml"):
        simulate_fmu(broken)


def test_missing_fmu_file_raises_fmu_error(tmp_path):
    with pytest.raises(FmuError, match=r"missing\.fmu: FMU not found"):
        simulate_fmu(tmp_path / "missing.fmu")


def test_nan_output_names_the_variable_and_time(fmus):
    with pytest.raises(FmuError, match=r"output 'y' is nan at t = 0\.5 s"):
        simulate_fmu(fmus["nan_model"])
    # a non-output recorded variable turning NaN is caught by the runner's own check
    with pytest.raises(FmuError, match=r"output 'z' is nan at t = 0\.3 s"):
        simulate_fmu(fmus["nan_model"], start_values={"t_nan": 10.0, "t_nan_local": 0.3}, output=["y", "z"])
    r = simulate_fmu(
        fmus["nan_model"], start_values={"t_nan": 10.0, "t_nan_local": 0.3}, output=["z"], check_finite=False
    )
    assert np.isnan(r["z"][-1]) and r["z"][0] == 1.0
    # and after the failures the same FMU runs cleanly
    ok = simulate_fmu(fmus["nan_model"], start_values={"t_nan": 10.0})
    assert_allclose(ok["y"], np.sin(ok["time"]), atol=1e-15)


def test_failing_model_reports_its_message_and_reuse_works(fmus):
    f = fmus["failing_model"]
    with pytest.raises(FmuError, match=r"parameter p = -1; expected > 0 \(test model refuses\)"):
        simulate_fmu(f)
    r = simulate_fmu(f, start_values={"p": 2.0})
    assert_allclose(r["y"], 2.0 * r["time"], rtol=1e-15)
    with pytest.raises(FmuError, match=r"solver blew up at t = 0\.5 s"):
        simulate_fmu(f, start_values={"p": 2.0, "fail_at": 0.5})
    # the failed run's start values must not leak into the next run (reset to the FMU's own starts)
    with pytest.raises(FmuError, match=r"parameter p = -1"):
        simulate_fmu(f)
    r = simulate_fmu(f, start_values={"p": 3.0})
    assert r["y"][-1] == pytest.approx(3.0)
    # a batch with one failing case raises; the next batch succeeds
    with pytest.raises(FmuError, match=r"p = -4"):
        run_batch(f, [BatchCase({"p": 1.0}), BatchCase({"p": -4.0})], output=["y"])
    out = run_batch(f, [BatchCase({"p": 1.0}), BatchCase({"p": 5.0})], output=["y"])
    assert [o["y"][-1] for o in out] == pytest.approx([1.0, 5.0])


def test_rebuilt_fmu_at_same_path_is_reopened(tmp_path):
    from refcar.fmubuild import build_fmu

    path = build_fmu(RES / "oscillator", tmp_path / "osc.fmu", {"x0": 0.01})
    assert simulate_fmu(path, output=["pos"])["pos"][0] == 0.01
    build_fmu(RES / "oscillator", path, {"x0": 0.03})
    assert simulate_fmu(path, output=["pos"])["pos"][0] == 0.03


# --- experiment mappings ---------------------------------------------------------------------------


def test_read_static_mapping():
    m = read_experiment_mapping(STATIC_MAPPING)
    assert m.stop_time == 3.0 and m.step_size == 0.005
    assert m.variable("yaw_inertia") == "total_izz"
    assert m.signals["settle_residual"].variable == "max_speed_residual"
    assert m.parameters["m_chassis"].kind == "vehicle" and m.parameters["m_chassis"].key == "chassis.mass"
    assert m.parameters["f_tyre_cz"].kind == "tir.front" and m.parameters["f_tyre_cz"].key == "VERTICAL_STIFFNESS"
    from carparam.stages.static import STATIC_SIGNALS

    assert set(STATIC_SIGNALS) <= set(m.signals)
    assert len(m.output_variables(STATIC_SIGNALS)) == len(STATIC_SIGNALS)


def _mapping(tmp_path, text) -> Path:
    p = tmp_path / "m.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, match",
    [
        # "xml:..." reads as a stage name: refused when the run is planned (no stage 'xml'); a kind that
        # can be neither a source kind nor a stage name is refused when read
        ('[parameters]\nk = { source = "tir.middle:FNOMIN" }\n', r"\[parameters\] k: source kind 'tir.middle'"),
        (
            '[parameters]\nk = { source = "chassis.mass" }\n',
            r"\[parameters\] k = .*expected \{ source = \"kind:key\" \}",
        ),
        ('[signals]\nposition = { unit = "mm" }\n', r"\[signals\] position = .*expected \{ variable ="),
        (
            '[signals]\nposition = { variable = "pos", unit = "zorkmid" }\n',
            r"\[signals\] position: unknown unit 'zorkmid'",
        ),
        ('[parameters]\nk = { source = "option:k", unit = "zorkpc" }\n', r"\[parameters\] k: unknown unit 'zorkpc'"),
        ("[signals\n", r"not valid TOML"),
    ],
)
def test_bad_mapping_raises_input_file_error(tmp_path, text, match):
    with pytest.raises(InputFileError, match=match) as info:
        read_experiment_mapping(_mapping(tmp_path, text))
    assert info.value.path is not None and info.value.path.endswith("m.toml")


def test_missing_signal_key_names_the_mapping(tmp_path):
    m = read_experiment_mapping(_mapping(tmp_path, '[signals]\nposition = "pos"\n'))
    with pytest.raises(InputFileError, match=r"m\.toml: mapping key 'velocity' missing in \[signals\].*have: position"):
        m.variable("velocity")
    with pytest.raises(InputFileError, match=r"mapping key 'velocity'"):
        m.output_variables(["position", "velocity"])
    with pytest.raises(InputFileError, match="mapping file not found"):
        read_experiment_mapping(tmp_path / "nope.toml")


def test_to_semantic_missing_signal_is_input_file_error(tmp_path):
    m = read_experiment_mapping(_mapping(tmp_path, '[signals]\nposition = "pos"\n'))
    result = np.zeros(2, dtype=[("time", float), ("pos", float)])
    with pytest.raises(InputFileError, match=r"mapping key 'velocity' missing"):
        m.to_semantic(result, ["position", "velocity"])


def test_to_semantic_and_start_values_convert_units(fmus, tmp_path):
    m = read_experiment_mapping(
        _mapping(
            tmp_path,
            """
[signals]
position = { variable = "pos_mm", unit = "mm" }
position_m = { variable = "pos", unit = "m" }
velocity = { variable = "vel", unit = "km/h" }

[parameters]
k = { source = "option:spring_rate", unit = "N/mm" }
x0 = { source = "option:x0" }
c = 1.5
m = { source = "value:2.0" }
""",
        )
    )
    sv = m.start_values(lambda kind, key: {"spring_rate": 300000.0, "x0": 0.004}[key])
    assert sv == {"k": 300.0, "x0": 0.004, "c": 1.5, "m": 2.0}  # 300000 N/m -> 300 N/mm
    r = simulate_fmu(fmus["oscillator"], start_values={"x0": 0.004}, output=m.output_variables())
    s = m.to_semantic(r)
    assert set(s) == {"time", "position", "position_m", "velocity"}
    assert_allclose(s["position"], r["pos_mm"] / 1000.0, rtol=1e-15)
    assert_allclose(s["position"], s["position_m"], rtol=1e-12, atol=1e-18)
    assert_allclose(s["velocity"], r["vel"] / 3.6, rtol=1e-15)
    assert s["position"][0] == pytest.approx(0.004, rel=1e-15)


# --- every FMU kind, bad input, hangs and crashes ---------------------------------------------------

KINDS = ("cs2", "me2", "cs3", "me3")


@pytest.fixture(scope="module")
def kinds(tmp_path_factory):
    """The oscillator and the static model built as every kind (FMI 2.0 / 3.0, CS / ME)."""
    from refcar.fmubuild import build_fmu

    d = tmp_path_factory.mktemp("kinds")
    out = {}
    for kind in KINDS + ("csme3",):
        out["oscillator", kind] = build_fmu(RES / "oscillator", d / f"oscillator_{kind}.fmu")
        out["static", kind] = build_fmu(REPO / "src" / "refcar" / "fmus" / "static", d / f"static_{kind}.fmu")
    out["misbehaving", "cs2"] = build_fmu(RES / "misbehaving_model", d / "misbehaving.fmu")
    out["misbehaving", "me2"] = build_fmu(RES / "misbehaving_model", d / "misbehaving_me2.fmu")
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_matches_fmpy_on_the_same_fmu(kinds, kind):
    import fmpy

    from carparam.fmu.description import fmu_kind

    for model, outs in (("oscillator", ["pos", "vel"]), ("static", ["cog_z", "fz_fl", "body_pitch"])):
        f = kinds[model, kind]
        assert fmu_kind(f) == kind
        step = 0.001 if model == "oscillator" else 0.005
        mine = simulate_fmu(f, output=outs, step_size=step, output_interval=step)
        ref = fmpy.simulate_fmu(str(f), output=outs, step_size=step, output_interval=step, record_events=False)
        assert len(mine) == len(ref)
        assert_allclose(mine["time"], ref["time"], rtol=0, atol=1e-12)
        for o in outs:
            # co-simulation: the same communication steps; model exchange: the same CVode settings
            assert_allclose(mine[o], ref[o], rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(ref[o]))))


def test_model_exchange_agrees_with_closed_form_and_co_simulation(kinds):
    for kind in ("me2", "me3"):
        r = simulate_fmu(
            kinds["oscillator", kind],
            start_values={"v0": 0.2},
            output=["pos"],
            relative_tolerance=1e-9,
            output_interval=0.01,
        )
        # CVode at rtol 1e-9 (absolute 1e-9 x nominal 1): within 1e-7 of the exact free response
        assert_allclose(r["pos"], _free_response(r["time"], X0, 0.2, M, K, C), rtol=0, atol=1e-7)
        cs = simulate_fmu(kinds["oscillator", "cs2"], start_values={"v0": 0.2}, output=["pos"], output_interval=0.01)
        assert_allclose(r["pos"], cs["pos"], rtol=0, atol=1e-7)
    # static equilibrium: the settled state of CS (semi-implicit Euler) and ME (CVode, rtol 1e-5) within 1e-5 m
    cs = simulate_fmu(kinds["static", "cs2"], output=["cog_z", "ride_height_front", "fz_fl"])
    for kind in ("me2", "me3"):
        me = simulate_fmu(kinds["static", kind], output=["cog_z", "ride_height_front", "fz_fl"])
        assert abs(me["cog_z"][-1] - cs["cog_z"][-1]) < 1e-5
        assert abs(me["ride_height_front"][-1] - cs["ride_height_front"][-1]) < 1e-5
        # wheel load: 1e-4 relative (the run ends at 3 s with the body still settling by < 1 mm/s)
        assert abs(me["fz_fl"][-1] - cs["fz_fl"][-1]) < 1e-4 * cs["fz_fl"][-1]


def test_interface_option_on_an_fmu_with_both(kinds):
    f = kinds["oscillator", "csme3"]
    auto = simulate_fmu(f, output=["pos"], output_interval=0.01)
    cs = simulate_fmu(kinds["oscillator", "cs3"], output=["pos"], output_interval=0.01)
    me = simulate_fmu(f, output=["pos"], output_interval=0.01, interface="me", relative_tolerance=1e-9)
    assert auto.tobytes() == cs.tobytes()  # co-simulation unless asked otherwise
    assert me.tobytes() != cs.tobytes() and np.max(np.abs(me["pos"] - cs["pos"])) < 1e-7
    with pytest.raises(FmuError, match=r"interface = 'cs' asked but the FMU has no CoSimulation interface"):
        simulate_fmu(kinds["oscillator", "me2"], output=["pos"], interface="cs")


@dataclasses.dataclass(frozen=True)
class _BelowZero:
    """Stop once ``variable`` has been negative (module level: pickled to a worker)."""

    variable: str

    def __call__(self, rows) -> bool:
        return bool(np.any(rows[self.variable] < 0.0))


@pytest.mark.parametrize("kind", KINDS)
def test_stop_when_ends_the_run_at_the_first_check_after_its_condition(kinds, kind):
    """The free oscillator from x0 = 10 mm first crosses zero near a quarter period (0.128 s): a run
    asked every 0.05 s ends at the first check at or after the first negative sample, with the
    leading samples of the full run bit for bit."""
    f = kinds["oscillator", kind]
    full = simulate_fmu(f, output=["pos"], output_interval=0.01)
    first = float(full["time"][np.argmax(full["pos"] < 0.0)])
    assert 0.1 < first < 0.16 and full["time"][-1] == pytest.approx(2.0)
    short = simulate_fmu(f, output=["pos"], output_interval=0.01, stop_when=_BelowZero("pos"), stop_check_s=0.05)
    assert short["time"][-1] == pytest.approx(np.ceil(first / 0.05 - 1e-9) * 0.05, abs=1e-12)
    assert short.tobytes() == full[: len(short)].tobytes()
    never = simulate_fmu(f, output=["pos"], output_interval=0.01, stop_when=_BelowZero("time"))
    assert never.tobytes() == full.tobytes()
    if kind == "cs2":  # through a worker process (the case pickled), and keyed apart in the chunk cache
        case = BatchCase(stop_when=_BelowZero("pos"))
        got = run_batch(f, [case, BatchCase()], output=["pos"], output_interval=0.01, n_jobs=1, isolate=True)
        assert got[0].tobytes() == full[: len(got[0])].tobytes() and len(got[0]) < len(got[1]) == len(full)


def test_model_exchange_inputs_and_batch(kinds):
    tin = np.array([0.0, 1.0, 2.0])
    inputs = np.zeros(3, dtype=[("time", float), ("u", float)])
    inputs["time"], inputs["u"] = tin, [0.0, 6.0, 6.0]
    cases = [BatchCase(start_values={"k": 200.0 + 50.0 * i}, inputs=inputs) for i in range(3)]
    for kind in ("me2", "me3"):
        out = run_batch(kinds["oscillator", kind], cases, output=["pos"], output_interval=0.01)
        one = simulate_fmu(
            kinds["oscillator", kind], start_values={"k": 300.0}, inputs=inputs, output=["pos"], output_interval=0.01
        )
        assert out[2].tobytes() == one.tobytes()
        # an adaptive integration of the continuous input: the ME run holds u between output points (10 ms)
        from scipy.integrate import solve_ivp

        t = one["time"]
        sol = solve_ivp(
            lambda tt, y: [y[1], (np.interp(tt, tin, inputs["u"]) - C * y[1] - 300.0 * y[0]) / M],
            (0.0, 2.0),
            [X0, 0.0],
            t_eval=t,
            rtol=1e-10,
            atol=1e-12,
            max_step=0.01,
        )
        amplitude = np.max(np.abs(sol.y[0]))
        assert np.max(np.abs(one["pos"] - sol.y[0])) < 2e-2 * amplitude


def test_model_exchange_solver_failure_names_time_and_state(kinds):
    # der(x) = a x^3 from x = 1 blows up at t = 1 / (2 a) = 0.5 s
    with pytest.raises(FmuError, match=r"model-exchange solver failed at t = 0\.49\d* s: CVode error.*states: x = "):
        simulate_fmu(kinds["misbehaving", "me2"], start_values={"blowup_rate": 1.0}, output=["xo"])


def _fmu_with(tmp_path, src: Path, name: str, edit) -> Path:
    out = tmp_path / name
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            res = edit(info.filename, data)
            if res is None:
                continue
            zout.writestr(res[0], res[1])
    return out


def test_fmi_1_is_refused_naming_the_version(kinds, tmp_path):
    f = _fmu_with(
        tmp_path,
        kinds["oscillator", "cs2"],
        "fmi1.fmu",
        lambda n, d: (n, d.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"') if n == "modelDescription.xml" else d),
    )
    with pytest.raises(FmuError, match=r"fmi1\.fmu: FMI version 1\.0; expected 2\.0 or 3\.0"):
        simulate_fmu(f)


def test_no_binary_for_this_platform_lists_those_present(kinds, tmp_path):
    f = _fmu_with(
        tmp_path,
        kinds["oscillator", "cs2"],
        "win.fmu",
        lambda n, d: (n.replace("binaries/linux64/oscillator.so", "binaries/win64/oscillator.dll"), d),
    )
    with pytest.raises(
        FmuError,
        match=r"no binary for this platform \(binaries/linux64/oscillator\.so\); "
        r"the FMU has binaries for: win64 \(it carries C sources",
    ):
        simulate_fmu(f)


def test_malformed_model_description(kinds, tmp_path):
    f = _fmu_with(
        tmp_path, kinds["oscillator", "cs3"], "bad.fmu", lambda n, d: (n, d[:200] if n == "modelDescription.xml" else d)
    )
    with pytest.raises(FmuError, match=r"bad\.fmu: unreadable modelDescription\.xml"):
        simulate_fmu(f)


def test_zip_entry_escaping_the_folder_is_refused_and_nothing_written(kinds, tmp_path):
    victim = tmp_path / "outside" / "evil.txt"
    f = _fmu_with(tmp_path, kinds["oscillator", "cs2"], "slip.fmu", lambda n, d: (n, d))
    with zipfile.ZipFile(f, "a") as z:
        z.writestr("../../outside/evil.txt", "written outside")
        z.writestr("resources/../../../outside/evil.txt", "written outside")
    import tempfile

    before = set(os.listdir(tempfile.gettempdir()))
    with pytest.raises(FmuError, match=r"archive entry '\.\./\.\./outside/evil\.txt' escapes the extraction folder"):
        simulate_fmu(f)
    with pytest.raises(FmuError, match=r"escapes the extraction folder"):
        run_batch(f, [BatchCase()], output=["pos"])
    assert not victim.exists()
    assert not [n for n in set(os.listdir(tempfile.gettempdir())) - before if n.startswith("carparam-fmu-")]


def test_hang_is_killed_and_reported_and_the_pool_goes_on(kinds, tmp_path):
    import time

    from carparam.fmu.pool import FmuPool

    f = kinds["misbehaving", "cs2"]
    cases = [BatchCase({"hang_at": 2.0 + i}) for i in range(8)]
    cases[3] = BatchCase({"hang_at": 0.5})
    with FmuPool(2) as pool:
        t0 = time.perf_counter()
        with pytest.raises(
            FmuError,
            match=r"misbehaving\.fmu: FMU hung in case 3 \(start values: hang_at = 0\.5\) "
            r"at simulated t = 0\.5 s: no result within the 1\.5 s timeout",
        ):
            run_batch(f, cases, output=["y"], pool=pool, timeout_s=1.5, chunk_size=1, chunk_cache=tmp_path / "chunks")
        assert time.perf_counter() - t0 < 20
        finished = len(list((tmp_path / "chunks").glob("*.npz")))
        assert finished >= 3  # the cases before the hang are kept
        # a rerun with the case fixed resumes: only the other chunks run
        fixed = cases[:3] + [BatchCase({"hang_at": 5.0})] + cases[4:]
        out = run_batch(f, fixed, output=["y"], pool=pool, timeout_s=1.5, chunk_size=1, chunk_cache=tmp_path / "chunks")
        assert [o["y"][-1] for o in out] == pytest.approx([1.0] * 8)


@pytest.mark.parametrize("param, signal_name", [("crash_at", "SIGSEGV"), ("abort_at", "SIGABRT")])
def test_crash_in_a_worker_names_fmu_and_case(kinds, param, signal_name):
    from carparam.fmu.pool import FmuPool

    f = kinds["misbehaving", "cs2"]
    cases = [BatchCase()] * 2 + [BatchCase({param: 0.25})] + [BatchCase()]
    with FmuPool(2) as pool:
        with pytest.raises(
            FmuError,
            match=rf"misbehaving\.fmu: FMU crashed in case 2 \(start values: {param} = "
            rf"0\.25\) at simulated t = 0\.25 s: worker died with signal {signal_name}",
        ):
            run_batch(f, cases, output=["y"], pool=pool, chunk_size=1)
        out = run_batch(f, [BatchCase()] * 4, output=["y"], pool=pool, chunk_size=1)  # the pool is usable again
        assert len(out) == 4 and out[3]["y"][-1] == pytest.approx(1.0)
    # without a pool: isolate=True guards a single-process batch the same way
    with pytest.raises(FmuError, match=rf"FMU crashed in case 2 .* {signal_name}"):
        run_batch(f, cases, output=["y"], isolate=True)


def test_pool_results_equal_in_process_bitwise(kinds):
    from carparam.fmu.pool import FmuPool

    cases = [BatchCase(start_values={"m_driver": 60.0 + 5.0 * i}) for i in range(8)]
    for kind in ("cs3", "me2"):
        f = kinds["static", kind]
        serial = run_batch(f, cases, output=["cog_z", "fz_fl"], isolate=False)
        with FmuPool(2) as pool:
            par = run_batch(f, cases, output=["cog_z", "fz_fl"], pool=pool, chunk_size=2)
        assert all(a.tobytes() == b.tobytes() for a, b in zip(serial, par))
        # the driver's mass moves the CoG: the cases really differ
        assert serial[0]["fz_fl"][-1] != serial[-1]["fz_fl"][-1]


def test_kept_run_pool_serves_the_next_run_on_the_same_workers_bitwise(kinds):
    from carparam.fmu.pool import keep_run_pools, run_pool

    f = kinds["static", "cs2"]
    cases = [BatchCase(start_values={"m_driver": 60.0 + 5.0 * i}) for i in range(4)]
    serial = run_batch(f, cases, output=["cog_z", "fz_fl"], isolate=False)
    with run_pool(2) as once:
        run_batch(f, cases[:2], output=["cog_z"], pool=once, chunk_size=1)
    assert not once.warm  # not kept by default: closed with its run
    keep_run_pools()
    try:
        runs, pids = [], []
        for _ in range(2):  # two runs of a long-lived process
            with run_pool(2) as pool:
                runs.append(run_batch(f, cases, output=["cog_z", "fz_fl"], pool=pool, chunk_size=1))
                pids.append([w.proc.pid for w in pool._workers])
        assert pids[0] == pids[1] and pool.warm  # the second run found the first run's workers started
    finally:
        keep_run_pools(False)
    assert not pool.warm  # closed when keeping stops
    for res in runs:
        assert all(a.tobytes() == b.tobytes() for a, b in zip(serial, res))
    assert serial[0]["fz_fl"][-1] != serial[-1]["fz_fl"][-1]  # the cases really differ


def test_start_values_of_other_types_are_converted_never_rounded():
    from carparam.fmu.instance import coerce_start_value

    assert coerce_start_value("x.fmu", "n", "Integer", 6.0) == 6 and coerce_start_value("x.fmu", "n", "Int32", 3) == 3
    assert coerce_start_value("x.fmu", "b", "Boolean", 1.0) is True
    assert coerce_start_value("x.fmu", "b", "Boolean", "false") is False
    with pytest.raises(FmuError, match=r"x\.fmu: start value of 'n' = 6\.5; expected a whole number \(Int64"):
        coerce_start_value("x.fmu", "n", "Int64", 6.5)
    with pytest.raises(FmuError, match=r"start value of 'b' = 0\.5; expected 0, 1, true or false"):
        coerce_start_value("x.fmu", "b", "Boolean", 0.5)
    with pytest.raises(FmuError, match=r"start value of 's' = 2\.0; expected a string"):
        coerce_start_value("x.fmu", "s", "String", 2.0)


def test_use_pool_routes_every_fanned_out_batch_to_the_flow_pool(kinds):
    from carparam.fmu.pool import FmuPool, use_pool

    f = kinds["misbehaving", "cs2"]
    cases = [BatchCase()] + [BatchCase({"crash_at": 0.5})]
    with FmuPool(2) as pool, use_pool(pool):
        # n_jobs > 1: runs on the pool's workers (a crash is reported, this process survives)
        with pytest.raises(FmuError, match=r"FMU crashed in case 1 .* SIGSEGV"):
            run_batch(f, cases, output=["y"], n_jobs=2, chunk_size=1)
        assert pool.warm  # the crashed worker was replaced
        ok = run_batch(f, [BatchCase()] * 3, output=["y"], n_jobs=2, chunk_size=1)
        assert [o["y"][-1] for o in ok] == pytest.approx([1.0] * 3)
    from carparam.fmu.pool import current_pool

    assert current_pool() is None


def test_every_test_fmu_of_every_kind_validates(kinds):
    from fmpy.validation import validate_fmu

    for (model, kind), path in kinds.items():
        assert validate_fmu(str(path)) == [], (model, kind)


def test_a_worker_whose_parent_is_gone_ends_without_a_traceback():
    """A pool worker finishing a chunk after its parent died (killed, SIGABRT) has nobody to send the
    result to: it ends quietly instead of printing two BrokenPipeError tracebacks into the run's stderr."""
    script = (
        "import multiprocessing as mp\n"
        "from carparam.fmu import pool\n"
        "parent, child = mp.Pipe()\n"
        "parent.send((1, 'no-such.fmu', [], 'out', {}, 0))\n"
        "parent.close()\n"
        "pool._worker_main(child, mp.RawArray('d', 3))\n"
        "print('ended')\n"
    )
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "ended"
    assert "Traceback" not in res.stderr, res.stderr[-2000:]


def test_pool_runs_whole_calls_in_parallel_and_bounds_each():
    """FmuPool.run_calls (a driven lap per worker): results in order, the calls overlap in time, a call
    past its timeout is killed and named, an exception is named, and the pool goes on."""
    import math
    import operator
    import time

    from carparam.errors import FmuError
    from carparam.fmu.pool import FmuPool

    with FmuPool(2) as pool:
        assert pool.run_calls(
            [(math.sqrt, (16.0,), {}), (math.hypot, (3.0, 4.0), {})], timeout_s=[10, 10], names=["a", "b"]
        ) == [4.0, 5.0]
        t0 = time.perf_counter()
        pool.run_calls([(time.sleep, (1.0,), {})] * 2, timeout_s=[10, 10], names=["s1", "s2"])
        assert time.perf_counter() - t0 < 1.9  # two 1 s calls on two workers: side by side
        with pytest.raises(FmuError, match=r"^slow: no result within the 0\.5 s timeout; worker killed$"):
            pool.run_calls([(time.sleep, (30.0,), {})], timeout_s=[0.5], names=["slow"])
        with pytest.raises(FmuError, match=r"^div: ZeroDivisionError: float division by zero$"):
            pool.run_calls([(operator.truediv, (1.0, 0.0), {})], timeout_s=[10], names=["div"])
        assert pool.run_calls([(math.sqrt, (9.0,), {})], timeout_s=[10], names=["after"]) == [3.0]
