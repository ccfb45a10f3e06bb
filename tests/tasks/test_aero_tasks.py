"""The aero stage tasks through ``.fn()``: training data, training, validation, sensitivity.

The aero-map FMU is built into a private copy of the reference car; the Prefect artifacts
(``publish_*``, the progress artifact) are replaced by no-ops / a recorder.
"""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from carparam.aero import INPUT_NAMES, OUTPUT_NAMES, AeroNetwork, interpolate_map, read_aero_map
from carparam.errors import InputFileError, StageError
from carparam.inputs import CarInputs, FileRecord
from carparam.stage_key import stage_fingerprint
from carparam.stages import aero

REPO = Path(__file__).resolve().parents[2]

#: A small training grid: 7 x 8 x 5 x 5 x 5 = 7,000 points (ranges in mm / deg as in car.toml).
SMALL_RANGES = {
    "front_ride_height_mm": [12.0, 48.0, 6.0],
    "rear_ride_height_mm": [20.0, 90.0, 10.0],
    "yaw_angle_deg": [-6.0, 6.0, 3.0],
    "roll_angle_deg": [-3.0, 3.0, 1.5],
    "steer_angle_deg": [-10.0, 10.0, 5.0],
    "n_interior_points": 0,
    "chunk_size": 1500,
}
N_SMALL = 7 * 8 * 5 * 5 * 5  # this grid is the map's nodes inside the box: no extra points
#: Adam + L-BFGS iterations of the fast training
FAST_ADAM_ITERATIONS, FAST_LBFGS_ITERATIONS = 40, 20
FAST_TRAINING_ITERATIONS = FAST_ADAM_ITERATIONS + FAST_LBFGS_ITERATIONS
#: Fast training for tests (a couple of seconds). The time limit is the stage's guard against a hang
#: (never a stopping rule: the network is the same at any load), set well above the training's time on
#: a shared machine: 20 s was passed at Adam epoch 36 of 40 at load 28 on 2 cores.
FAST_TRAINING = {
    "hidden_layers": [24, 24],
    "max_iterations": FAST_ADAM_ITERATIONS,
    "lbfgs_iterations": FAST_LBFGS_ITERATIONS,
    "time_limit_s": 300.0,
    "seed": 0,
}
#: Off-grid p99 error bound of the fast network [% of range] (measured: 1.5-4 %).
OFFGRID_P99_BOUND_PCT = 8.0


@pytest.fixture(scope="module")
def ta():
    pytest.importorskip("torch")
    import tasks.stage_task as module

    return module


@pytest.fixture(scope="module")
def progress_calls():
    return []


@pytest.fixture(scope="module", autouse=True)
def no_prefect_artifacts(ta, progress_calls):
    """publish_* and the progress artifact need a Prefect run: no-ops (progress calls recorded)."""

    @contextlib.contextmanager
    def recorder(car, stage, total, **kw):
        yield lambda done, total_: progress_calls.append((stage, done, total_))

    mp = pytest.MonkeyPatch()
    mp.setattr(ta, "task_progress", recorder)
    yield
    mp.undo()


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    """A copy of the reference car with its aero-map FMU built from the copy's vehicle XML."""
    from refcar.build import build_car_fmus

    folder = tmp_path_factory.mktemp("car") / "f3-ref"
    shutil.copytree(REPO / "data/cars/f3-ref", folder, ignore=shutil.ignore_patterns("fmus"))
    built = build_car_fmus(folder, only=["aero_map"])
    assert built["aero_map"].is_file()
    return CarInputs.from_folder(folder, experiments=["aero_map"])


def _run(ta, stage, car, out_dir, upstream=None, options=None):
    return ta.run_stage.fn(
        stage=stage, car=car, upstream=upstream or {}, out_dir=str(out_dir), n_jobs=1, options=options
    )


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("out") / "f3-ref")


@pytest.fixture(scope="module")
def data(ta, car, out_dir):
    return _run(ta, aero.TRAINING_DATA, car, out_dir, options=dict(SMALL_RANGES))


@pytest.fixture(scope="module")
def training(ta, car, data, out_dir):
    return _run(ta, aero.TRAINING, car, out_dir, {"aero_training_data": data}, dict(FAST_TRAINING))


@pytest.fixture(scope="module")
def validation(ta, car, training, out_dir):
    return _run(ta, aero.VALIDATION, car, out_dir, {"aero_training": training}, {"n_offgrid_points": 500})


def _p(result):
    return result["result"]["parameters"]


# ------------------------------------------------------------------------------------ data


def test_training_table_is_the_grid_through_the_fmu(data, car, out_dir, progress_calls):
    table = pd.read_csv(Path(out_dir) / data["artefacts"]["table"]["path"])
    assert list(table.columns) == [*INPUT_NAMES, "map_node", *OUTPUT_NAMES]
    assert len(table) == N_SMALL == _p(data)["training_points"]["value"]
    assert (table["map_node"] == 1).all() and _p(data)["training_map_nodes"]["value"] == N_SMALL
    assert _p(data)["training_box_ride_height_max_front"]["value"] == pytest.approx(0.048)
    assert _p(data)["fmu_runs"]["value"] == -(-N_SMALL // 1500)
    # every combination once, in SI: 12..48 mm step 6, -6..6 deg step 3
    assert np.allclose(np.unique(table["front_ride_height"]), np.arange(12, 49, 6) * 1e-3)
    assert np.allclose(np.unique(table["yaw_angle"]), np.deg2rad(np.arange(-6, 7, 3)))
    assert not table[list(INPUT_NAMES)].duplicated().any()
    # the FMU's outputs equal multilinear interpolation of the XML map (scipy, independent of the C code)
    m = read_aero_map(car.vehicle_xml.path)
    ref = interpolate_map(m.axes, m.tables, table[list(INPUT_NAMES)].to_numpy())
    np.testing.assert_allclose(table[list(OUTPUT_NAMES)].to_numpy(), ref, rtol=1e-10, atol=1e-12)
    assert ("aero_training_data", N_SMALL, N_SMALL) in progress_calls
    assert any(Path(out_dir, ".chunks").iterdir())  # finished FMU runs kept for a crash rerun


def test_data_cache_key_sees_ranges_and_content_not_training_options(car):
    key = stage_fingerprint(aero.TRAINING_DATA, car, options=dict(SMALL_RANGES))
    assert stage_fingerprint(aero.TRAINING_DATA, car, options={**SMALL_RANGES, "chunk_size": 999}) != key
    # the training options and the logged lap are no input of the data stage at all
    assert "aero_map_logged_lap" not in key["files"] and "aero_map_fmu" in key["files"]
    assert stage_fingerprint(aero.TRAINING_DATA, car, options=dict(SMALL_RANGES))["options"] == SMALL_RANGES
    assert set(key) == {"stage", "code", "files", "vehicle", "options", "values", "upstream"}
    # the vehicle XML enters through the aero group it reads, not through its sha256
    assert "vehicle_xml" not in key["files"] and set(key["vehicle"]["groups"]) == {"aero"}


def test_training_range_outside_map_raises(ta, car, tmp_path):
    bad = {**SMALL_RANGES, "front_ride_height_mm": [12.0, 60.0, 6.0]}  # the map ends at 48 mm
    with pytest.raises(StageError, match=r"front_ride_height = \[0.012, 0.06\] m leaves the aero map axis"):
        _run(ta, aero.TRAINING_DATA, car, tmp_path, options=bad)
    with pytest.raises(
        InputFileError,
        match=r"car\.toml: \[options.aero_training_data\] front_ride_height_kg = "
        r"\[1, 2, 1\]: unknown option",
    ):
        _run(ta, aero.TRAINING_DATA, car, tmp_path, options={"front_ride_height_kg": [1, 2, 1]})
    with pytest.raises(InputFileError, match=r"training range of front_ride_height given twice"):
        _run(
            ta,
            aero.TRAINING_DATA,
            car,
            tmp_path,
            options={"front_ride_height_mm": [12, 48, 6], "front_ride_height": [0.012, 0.048, 0.006]},
        )


# ------------------------------------------------------------------------------- training


def test_training_exports_network(training, data, out_dir):
    rec = training["artefacts"]["aero_nn"]
    assert _p(training)["network"]["value"] == rec["path"]
    assert rec["path"].startswith("artefacts/aero_training/aero_nn__") and rec["path"].endswith(".json")
    net = AeroNetwork.load(Path(out_dir) / rec["path"])
    assert net.layer_sizes == (5, 24, 24, 6)
    assert net.metadata["n_points"] == N_SMALL
    # the network reproduces its training table to a few % of each coefficient's range
    table = pd.read_csv(Path(out_dir) / data["artefacts"]["table"]["path"])
    y = table[list(OUTPUT_NAMES)].to_numpy()
    err = np.abs(net.evaluate(table[list(INPUT_NAMES)].to_numpy()) - y) / np.ptp(y, axis=0) * 100
    assert np.mean(err) < 2.0
    curve = pd.read_csv(Path(out_dir) / training["artefacts"]["training_curve"]["path"])
    assert list(curve.columns) == ["iteration", "train_loss", "validation_loss"]
    assert curve["validation_loss"].iloc[-1] < curve["validation_loss"].iloc[0] / 10
    assert (Path(out_dir) / training["artefacts"]["figure:training_curve"]["path"]).is_file()
    assert training["result"]["metrics"]["iterations"] <= (FAST_TRAINING_ITERATIONS)


def test_training_rejects_bad_options(ta, car, data, out_dir):
    up = {"aero_training_data": data}
    with pytest.raises(InputFileError, match=r"\[options.aero_training\] epochs = 5: unknown option"):
        _run(ta, aero.TRAINING, car, out_dir, up, {"epochs": 5})
    with pytest.raises(InputFileError, match=r"\[options.aero_training\]: bad training options: optimizer = 'sgd'"):
        _run(ta, aero.TRAINING, car, out_dir, up, {"optimizer": "sgd"})


# ----------------------------------------------------------------------------- validation


def test_validation_parameters_and_artefacts(validation, training, out_dir):
    assert validation["publish_as"] == "aero"
    p = _p(validation)
    assert p["network"]["value"] == training["artefacts"]["aero_nn"]["path"]
    net = AeroNetwork.load(Path(out_dir) / p["network"]["value"])
    assert net.layer_sizes == tuple(p["network_layer_sizes"]["value"])
    for c in OUTPUT_NAMES:
        for s in ("mean", "p99", "max"):
            assert p[f"offgrid_{c}_{s}_error"]["unit"] == "%"
        assert (
            0
            < p[f"offgrid_{c}_mean_error"]["value"]
            <= p[f"offgrid_{c}_p99_error"]["value"]
            <= p[f"offgrid_{c}_max_error"]["value"]
        )
        assert p[f"offgrid_{c}_p99_error"]["value"] < OFFGRID_P99_BOUND_PCT, c
    for c in ("Cx", "Czf", "Czr"):
        for comp in ("network_vs_interpolation", "network_vs_logged", "interpolation_vs_logged"):
            assert p[f"lap_{c}_{comp}_p99_error"]["unit"] == "%"
        # the log is the map plus noise: interpolation is nearer the log than zero error, never exact
        assert p[f"lap_{c}_interpolation_vs_logged_mean_error"]["value"] > 0.1
    metrics = validation["result"]["metrics"]
    assert metrics["n_offgrid_points"] == 500
    for c in OUTPUT_NAMES:  # the same errors over the logged lap's bounding box
        assert 0 < p[f"offgrid_lap_box_{c}_p99_error"]["value"] <= p[f"offgrid_lap_box_{c}_max_error"]["value"]
    lap_csv = pd.read_csv(REPO / "data/cars/f3-ref/logged_lap.csv", comment="#")
    assert p["lap_box_ride_height_min_front"]["value"] == lap_csv["front_ride_height"].min()
    assert p["lap_box_yaw_angle_max"]["value"] == lap_csv["yaw_angle"].max()
    assert p["training_box_ride_height_max_rear"]["value"] == pytest.approx(0.090)
    assert p["training_points"]["value"] == N_SMALL
    assert metrics["lap_points_outside_training_domain"] >= 0
    lap = pd.read_csv(Path(out_dir) / validation["artefacts"]["lap_traces"]["path"])
    assert {"time", "Cx_logged", "Cx_interpolation", "Cx_network", "Czr_network"} <= set(lap.columns)
    assert len(lap) == metrics["n_lap_points"] > 1000
    for what in ("figure:lap_cx", "figure:lap_czf", "figure:lap_czr", "figure:offgrid_errors"):
        assert (Path(out_dir) / validation["artefacts"][what]["path"]).is_file(), what
    offgrid = pd.read_csv(Path(out_dir) / validation["artefacts"]["offgrid"]["path"])
    assert len(offgrid) == 500 and "Czf_network" in offgrid


def test_validation_without_lap_and_with_bad_lap(ta, car, training, out_dir, tmp_path):
    import dataclasses

    up = {"aero_training": training}
    exp = car.experiments["aero_map"]
    no_lap = dataclasses.replace(car, experiments={"aero_map": dataclasses.replace(exp, logged_lap=None)})
    res = _run(ta, aero.VALIDATION, no_lap, out_dir, up, {"n_offgrid_points": 100})
    assert "lap" not in res["result"]["metrics"] and not any(k.startswith("lap_") for k in _p(res))
    lap = pd.read_csv(exp.logged_lap.path, comment="#").drop(columns=["Czr"])
    bad = tmp_path / "lap.csv"
    lap.to_csv(bad, index=False)
    bad_lap = dataclasses.replace(
        car, experiments={"aero_map": dataclasses.replace(exp, logged_lap=FileRecord.of(bad))}
    )
    with pytest.raises(InputFileError, match=r"logged lap lacks column\(s\) \['Czr'\]"):
        _run(ta, aero.VALIDATION, bad_lap, out_dir, up, {})
    with pytest.raises(InputFileError, match=r"\[options.aero_validation\] points = 3: unknown option"):
        _run(ta, aero.VALIDATION, car, out_dir, up, {"points": 3})


def test_validation_needs_its_upstream(ta, car, out_dir):
    with pytest.raises(StageError, match=r"stage aero_validation cannot run: its upstream stage aero_training failed"):
        _run(ta, aero.VALIDATION, car, out_dir, {})


# ---------------------------------------------------------------------------- sensitivity


def test_sensitivity_task(ta, car, data, out_dir, progress_calls):
    res = _run(
        ta,
        aero.SENSITIVITY,
        car,
        out_dir,
        {"aero_training_data": data},
        {"nodes": [8, 16], "sizes": [], "max_iterations": 5, "lbfgs_iterations": 5, "time_limit_s": 10.0},
    )
    t = pd.read_csv(Path(out_dir) / res["artefacts"]["table"]["path"])
    assert t["nodes"].tolist() == [8, 16] == _p(res)["nodes"]["value"]
    assert (t["training_time_s"] > 0).all() and (t["validation_accuracy_pct"] < 100).all()
    assert (t["offgrid_p99_pct"] > 0).all() and _p(res)["offgrid_p99_error"]["value"] == t["offgrid_p99_pct"].tolist()
    assert (Path(out_dir) / res["artefacts"]["figure:sensitivity"]["path"]).is_file()
    assert ("aero_sensitivity", 2, 2) in progress_calls
