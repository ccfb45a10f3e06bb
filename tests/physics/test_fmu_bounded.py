"""Every call into a user's FMU is bounded: a hang or a crash in any stage that runs an FMU ends with
one message naming the FMU, the case's start values, the simulated time reached and the timeout option.

The misbehaving test model (tests/resources/fmus/misbehaving_model) hangs in a ``doStep`` from
``hang_at`` on, calls ``abort()`` from ``abort_at`` on. Each stage is driven through its own code
path (the stage's ``run`` or the function it calls) with a mapping pointing at that model.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import psutil
import pytest

from carparam.errors import FmuError
from carparam.fmu.batch import BatchCase, run_batch
from carparam.fmu.mapping import read_experiment_mapping
from tests.tasks.cars import REFERENCE, write_car

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "tests" / "resources" / "fmus" / "misbehaving_model"
TIMEOUT_S = 2.0
#: what a hang's message must hold: the FMU, the simulated time, the timeout and the option to raise it
HUNG = r"misbehaving\w*\.fmu: FMU hung in case 0 \(start values: {sv}\) at simulated t = {t} s: no result within the 2 s timeout; worker killed; to allow longer, set timeout_s \(or wall_s_per_simulated_s\) in \[experiment\] of .*{mapping}"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """The model as built, and built to hang from t = 0.3 s / abort from t = 0.2 s without any start value."""
    from refcar.fmubuild import build_fmu

    d = tmp_path_factory.mktemp("bounded")
    return {
        "plain": build_fmu(MODEL, d / "misbehaving.fmu"),
        "hangs": build_fmu(MODEL, d / "misbehaving_hangs.fmu", {"hang_at": 0.3}),
        "aborts": build_fmu(MODEL, d / "misbehaving_aborts.fmu", {"abort_at": 0.2}),
    }


def _mapping(path: Path, signals, parameters: dict | None = None, inputs: dict | None = None) -> Path:
    lines = ["[experiment]", "stop_time = 1.0", "step_size = 0.01", f"timeout_s = {TIMEOUT_S}", "", "[signals]"]
    lines += [f'{s} = {{ variable = "y", unit = "1" }}' for s in signals]
    lines += ["", "[parameters]"] + [f'{k} = {{ source = "value:{v}" }}' for k, v in (parameters or {}).items()]
    if inputs:
        lines += ["", "[inputs]"] + [f'{k} = {{ variable = "{v}", unit = "m" }}' for k, v in inputs.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_single_run_that_hangs_is_killed_within_its_timeout(fmus):
    t0 = time.perf_counter()
    with pytest.raises(FmuError) as err:
        run_batch(
            fmus["plain"], [BatchCase({"hang_at": 0.25})], output=["y"], timeout_s=TIMEOUT_S, timeout_option="OPT"
        )
    took = time.perf_counter() - t0
    assert str(err.value).startswith(
        str(fmus["plain"].resolve()) + ": FMU hung in case 0 (start values: hang_at = 0.25)"
    )
    assert "at simulated t = 0.25 s: no result within the 2 s timeout; worker killed; to allow longer, set OPT" in str(
        err.value
    )
    assert TIMEOUT_S <= took < TIMEOUT_S + 8.0  # killed at the limit (plus the worker's start), not later


def test_a_single_run_that_aborts_is_reported_and_this_process_lives_on(fmus):
    with pytest.raises(
        FmuError,
        match=r"FMU crashed in case 0 \(start values: abort_at = 0\.5\) at simulated t = 0\.5 s: worker died with signal SIGABRT",
    ):
        run_batch(fmus["plain"], [BatchCase({"abort_at": 0.5})], output=["y"])
    (ok,) = run_batch(fmus["plain"], [BatchCase()], output=["y"])  # the guarded worker was replaced
    assert ok["y"][-1] == pytest.approx(1.0)


def test_the_default_timeout_follows_the_stated_cost():
    from carparam.fmu.defaults import default_timeout_s

    # 10 s start allowance + 10 x (stated cost [s/s]) x simulated span [s]
    assert default_timeout_s(0.1) == pytest.approx(11.0)
    assert default_timeout_s(3.0) == pytest.approx(40.0)
    assert default_timeout_s(2000.0, 0.001) == pytest.approx(30.0)


def test_mapping_timeouts_are_checked(tmp_path):
    from carparam.errors import InputFileError

    p = tmp_path / "m.toml"
    p.write_text("[experiment]\ntimeout_s = 0\n")
    with pytest.raises(InputFileError, match=r"\[experiment\] timeout_s = 0; expected a number > 0"):
        read_experiment_mapping(p)
    p.write_text("[experiment]\nwall_s_per_simulated_s = 0.25\n")
    assert read_experiment_mapping(p).run_limits()["wall_s_per_simulated_s"] == 0.25


def _stage_car(tmp_path: Path, experiment: str, fmu: Path, mapping: Path):
    from carparam.inputs import CarInputs

    folder = write_car(tmp_path / "car", {experiment: {"fmu": fmu, "mapping": mapping}})
    return CarInputs.from_folder(folder, experiments=[experiment])


@pytest.mark.parametrize("how", ["hang", "abort"])
def test_static_stage(fmus, tmp_path, how):
    from carparam.stage import StageInputs
    from carparam.stages.static import STATIC_SIGNALS, StaticStage

    key = {"hang": "hang_at", "abort": "abort_at"}[how]
    mapping = _mapping(tmp_path / "static.toml", STATIC_SIGNALS, {key: 0.05})
    car = _stage_car(tmp_path, "static", fmus["plain"], mapping)
    stage = StaticStage()
    expected = (
        HUNG.format(sv="hang_at = 0.05", t="0.05", mapping="static.toml")
        if how == "hang"
        else r"FMU crashed in case 0 \(start values: abort_at = 0\.05\) at simulated t = 0\.05 s: worker died with signal SIGABRT"
    )
    with pytest.raises(FmuError, match=expected):
        stage.run(StageInputs(car), stage.options(car))


def test_acceleration_stage(fmus, tmp_path):
    from carparam.stage import StageInputs
    from carparam.stages.acceleration import AccelerationStage

    signals = ("wheel_speed", "wheel_torque", "clutch")
    mapping = _mapping(tmp_path / "acceleration.toml", signals, {"hang_at": 0.1})
    car = _stage_car(tmp_path, "acceleration", fmus["plain"], mapping)
    stage = AccelerationStage()
    with pytest.raises(FmuError, match=HUNG.format(sv="hang_at = 0.1", t="0.1", mapping="acceleration.toml")):
        stage.run(StageInputs(car), stage.options(car).model_copy(update={"standing_start": False}))


def test_suspension_sweep(fmus, tmp_path):
    import numpy as np

    from carparam.suspension.sweeps import SweepCase, run_sweep

    mapping = _mapping(tmp_path / "sweep.toml", ["z_left", "z_right"], inputs={"z_left": "u1", "z_right": "u2"})
    t = np.linspace(0.0, 1.0, 11)
    case = SweepCase("parallel", 0.0, 0.0, t, 0.01 * t, 0.01 * t)
    with pytest.raises(FmuError, match=HUNG.format(sv="the FMU defaults", t="0.3", mapping="sweep.toml")):
        run_sweep(fmus["hangs"], [case], read_experiment_mapping(mapping))


def test_aero_training_data(fmus, tmp_path):
    import numpy as np

    from carparam.aero.defaults import INPUT_NAMES, OUTPUT_NAMES
    from carparam.aero.training_data import evaluate_map_fmu

    lines = ["[experiment]", f"timeout_s = {TIMEOUT_S}", "", "[signals]"]
    lines += [f'{n} = {{ variable = "u{i + 1}" }}' for i, n in enumerate(INPUT_NAMES)]
    lines += [f'{n} = {{ variable = "y" }}' for n in OUTPUT_NAMES]
    (tmp_path / "aero.toml").write_text("\n".join(lines) + "\n")
    mapping = read_experiment_mapping(tmp_path / "aero.toml")
    points = np.zeros((5, len(INPUT_NAMES)))
    # one chunk of 5 points = one run of 5 simulated seconds: it aborts in its first step after t = 0.2 s
    with pytest.raises(
        FmuError,
        match=r"FMU crashed in case 0 \(start values: the FMU defaults\) at simulated t = 1 s: worker died with signal SIGABRT",
    ):
        evaluate_map_fmu(fmus["aborts"], mapping, points, chunk_size=5)


def test_reference_manoeuvres(fmus, tmp_path):
    from carparam.io.tomlfile import read_toml
    from carparam.manoeuvres.cases import INPUTS, SIGNALS
    from carparam.manoeuvres.run import run_reference_manoeuvres
    from carparam.stages.reference_manoeuvres import ManoeuvreOptions

    # every semantic input onto a parameter the model ignores in co-simulation
    inputs = {n: "blowup_rate" for n in INPUTS}
    lines = ["[experiment]", f"timeout_s = {TIMEOUT_S}", "", "[signals]"]
    lines += [f'{s} = {{ variable = "y", unit = "1" }}' for s in SIGNALS]
    lines += ["", "[inputs]"] + [f'{k} = {{ variable = "{v}", unit = "1" }}' for k, v in inputs.items()]
    (tmp_path / "vd.toml").write_text("\n".join(lines) + "\n")
    mapping = read_experiment_mapping(tmp_path / "vd.toml")
    table = read_toml(REFERENCE / "car.toml")["options"]["reference_manoeuvres"]
    options = ManoeuvreOptions.from_table(table, stage="reference_manoeuvres")
    with pytest.raises(FmuError, match=HUNG.format(sv="blowup_rate = .*", t="0.3", mapping="vd.toml")):
        run_reference_manoeuvres(fmus["hangs"], mapping, options, brake_bias_front=0.6, wheelbase_m=2.8)


def test_no_extracted_fmu_of_a_killed_worker_is_left(fmus):
    import tempfile

    from carparam.fmu.instance import EXTRACT_PREFIX

    def orphans() -> set[str]:
        """Extraction folders (named by the extracting process's pid) whose process is gone.

        Other tests running beside this one extract into the same temporary folder; a live process's
        folders are its own business, a dead one's are what a killed worker would leave."""
        pids = {n: n[len(EXTRACT_PREFIX) :].split("-")[0] for n in os.listdir(tempfile.gettempdir())}
        return {
            n
            for n, pid in pids.items()
            if n.startswith(EXTRACT_PREFIX) and pid.isdigit() and not psutil.pid_exists(int(pid))
        }

    before = orphans()
    with pytest.raises(FmuError, match="FMU hung"):
        run_batch(fmus["hangs"], [BatchCase()], output=["y"], timeout_s=1.0)
    assert not (orphans() - before)
