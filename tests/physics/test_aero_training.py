"""Aero network: training (torch), the numpy evaluation of aero_nn.json, validation, sensitivity."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from carparam.aero import (
    INPUT_NAMES,
    OUTPUT_NAMES,
    AeroNetwork,
    TrainingDataOptions,
    TrainingOptions,
    build_training_points,
    interpolate_map,
    plot_lap_comparison,
    plot_sensitivity,
    plot_training_curve,
    run_sensitivity_study,
    train_network,
    validate_network,
)
from carparam.aero.training import _knot_layer, knot_planes
from carparam.errors import InputFileError, StageError
from refcar.aeromap import make_logged_lap, make_reference_map


@pytest.fixture(scope="module")
def torch():
    """torch, imported when a test needs it (not at collection: it takes seconds)."""
    return pytest.importorskip("torch")


DEG = np.pi / 180


def _smooth_table(n=1500, seed=0):
    """A smooth known function of the five inputs on [-1, 1]^5."""
    x = np.random.default_rng(seed).uniform(-1, 1, (n, 5))
    df = pd.DataFrame(x, columns=list(INPUT_NAMES))
    df["a"] = np.sin(1.5 * x[:, 0]) * (1 + 0.3 * x[:, 1])
    df["b"] = x[:, 2] ** 2 - 0.5 * x[:, 3] * x[:, 4]
    return df


FAST = TrainingOptions(
    hidden_layers=(16, 16),
    output_names=("a", "b"),
    max_iterations=60,
    patience=60,
    lbfgs_iterations=50,
    first_layer_init="random",
)


def _map_table(m, opt: TrainingDataOptions):
    """Training table of the map's own values (the FMU equals this to 1e-9: test_aero.py)."""
    tab = build_training_points(opt, m.axes)
    tab[list(OUTPUT_NAMES)] = interpolate_map(m.axes, m.tables, tab[list(INPUT_NAMES)].to_numpy())
    return tab


@pytest.fixture(scope="module")
def small_result():
    return train_network(_smooth_table(), FAST)


def _torch_model(net: AeroNetwork, torch):
    layers = []
    for k, (w, b) in enumerate(zip(net.weights, net.biases)):
        lin = torch.nn.Linear(w.shape[1], w.shape[0]).double()
        with torch.no_grad():
            lin.weight.copy_(torch.as_tensor(w))
            lin.bias.copy_(torch.as_tensor(b))
        layers.append(lin)
        if k < len(net.weights) - 1:
            layers.append(torch.nn.Tanh())
    return torch.nn.Sequential(*layers)


def test_numpy_json_equals_torch(small_result, tmp_path, torch):
    path = small_result.network.save(tmp_path / "aero_nn.json")
    net = AeroNetwork.load(path)
    x = np.random.default_rng(3).uniform(-1, 1, (200, 5))
    with torch.no_grad():
        yn = _torch_model(net, torch)(torch.as_tensor((x - net.input_offset) / net.input_scale)).numpy()
    y_torch = net.output_offset + net.output_scale * yn
    np.testing.assert_allclose(net.evaluate(x), y_torch, rtol=0, atol=1e-6)
    np.testing.assert_allclose(net.evaluate(x[7]), y_torch[7], rtol=0, atol=1e-6)  # single point
    doc = json.loads(open(path).read())
    assert doc["activation"] == "tanh" and doc["layer_sizes"] == [5, 16, 16, 2]
    assert [i["unit"] for i in doc["inputs"]] == ["m", "m", "rad", "rad", "rad"]


def test_evaluation_equals_the_file_format_formula(small_result):
    """Batches in blocks (sizes around the block length) and one point equal the documented formula."""
    from carparam.aero.network import BATCH_BLOCK

    net = small_result.network
    doc = net.to_dict()
    x = np.random.default_rng(5).uniform(-1, 1, (2 * BATCH_BLOCK + 3, 5))

    def formula(xs):  # aero_nn.json module docstring, written out without the folded layers
        h = (xs - [i["offset"] for i in doc["inputs"]]) / np.array([i["scale"] for i in doc["inputs"]])
        for layer in doc["layers"][:-1]:
            h = np.tanh(h @ np.array(layer["weights"]).T + layer["biases"])
        yn = h @ np.array(doc["layers"][-1]["weights"]).T + doc["layers"][-1]["biases"]
        return np.array([o["offset"] for o in doc["outputs"]]) + np.array([o["scale"] for o in doc["outputs"]]) * yn

    for n in (1, BATCH_BLOCK - 1, BATCH_BLOCK, BATCH_BLOCK + 1, len(x)):
        np.testing.assert_allclose(net.evaluate(x[:n]), formula(x[:n]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(net.evaluate(x[3]), formula(x[3:4])[0], rtol=0, atol=1e-12)
    w, b = np.array([[0.5, 0, 0, 0, 2.0], [0, 1.0, 0, 0, 0]]), np.array([0.1, -0.2])
    linear = AeroNetwork.from_dict(dict(doc, layers=[{"weights": w.tolist(), "biases": b.tolist()}]))  # no hidden layer
    want = linear.output_offset + linear.output_scale * (((x[:4] - linear.input_offset) / linear.input_scale) @ w.T + b)
    np.testing.assert_allclose(linear.evaluate(x[:4]), want, rtol=0, atol=1e-12)


def test_training_is_deterministic(small_result):
    again = train_network(_smooth_table(), FAST)
    for w1, w2 in zip(small_result.network.weights, again.network.weights):
        np.testing.assert_array_equal(w1, w2)
    assert small_result.validation_losses == again.validation_losses


def test_same_inputs_give_the_same_aero_nn_json_bytes(tmp_path):
    """The whole default method (map nodes, node-plane init, Adam, L-BFGS), twice: identical files."""
    m = make_reference_map()
    box = dict(TrainingDataOptions().ranges, yaw_angle=(0.0, 6 * DEG), roll_angle=(0.0, 0.0), steer_angle=(0.0, 0.0))
    tab = _map_table(m, TrainingDataOptions(ranges=box, n_interior_points=256))
    opt = TrainingOptions(hidden_layers=(20, 20), max_iterations=5, lbfgs_iterations=30)
    a = train_network(tab, opt, out_dir=tmp_path / "a")
    b = train_network(tab.copy(), opt, out_dir=tmp_path / "b")
    assert a.n_knot_neurons == b.n_knot_neurons == 12  # 5 + 6 + 1 interior node planes, 3 slopes, capped at 60 % of 20
    assert "lbfgs" in a.phases and "adam" in a.phases
    assert (tmp_path / "a" / "aero_nn.json").read_bytes() == (tmp_path / "b" / "aero_nn.json").read_bytes()
    assert (tmp_path / "a" / "training_curve.png").exists()


def test_training_under_cpu_load_gives_the_same_bytes(tmp_path):
    """The stopping rule counts iterations: a busy process beside the training changes no byte."""
    tab = _smooth_table(600)
    opt = replace(FAST, max_iterations=20, lbfgs_iterations=25)
    train_network(tab, opt, out_dir=tmp_path / "quiet")
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        loaded = train_network(tab.copy(), opt, out_dir=tmp_path / "loaded")
    finally:
        for p in busy:
            p.kill()
            p.wait()
    assert "lbfgs" in loaded.phases
    assert (tmp_path / "quiet" / "aero_nn.json").read_bytes() == (tmp_path / "loaded" / "aero_nn.json").read_bytes()


def test_time_limit_is_an_error_naming_the_option():
    opt = replace(FAST, time_limit_s=1e-6)
    with pytest.raises(StageError, match=r"aero_training: .*\[options.aero_training\] time_limit_s = 1e-06 s"):
        train_network(_smooth_table(300), opt)


def test_node_plane_neurons_sit_on_the_nodes():
    """Hand case: nodes at 0, 1, 3 on input 0 (domain [0, 3]): one interior plane at 1 (spacing 1)."""
    x_nodes = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.0, 5.0], [1.0, 5.0], [3.0, 5.0]])
    planes = knot_planes(x_nodes, np.array([0.0, 0.0]), np.array([3.0, 5.0]))
    assert planes == [(0, 1.0, 1.0)]
    off, sc = np.array([1.5, 2.5]), np.array([1.5, 2.5])  # inputs scaled to [-1, 1]
    rows = _knot_layer(planes, off, sc, width=10, steepness=(2.0, 5.0), share=0.6)
    assert len(rows) == 2
    for (j, w, b), k in zip(rows, (2.0, 5.0)):
        assert j == 0
        assert w == pytest.approx(k / (1.0 / 1.5))  # slope k / spacing, in scaled units
        assert -b / w == pytest.approx((1.0 - 1.5) / 1.5)  # tanh centred on the node
    assert len(_knot_layer(planes * 10, off, sc, width=10, steepness=(2.0,), share=0.6)) == 6  # capped


def test_lbfgs_polish_lowers_the_held_out_loss():
    tab = _smooth_table(2000)
    adam = train_network(tab, replace(FAST, lbfgs_iterations=0))
    both = train_network(tab, replace(FAST, lbfgs_iterations=200))
    assert adam.phases[-1] == "adam" and both.phases[-1] == "lbfgs"
    assert min(both.validation_losses) < 0.5 * min(adam.validation_losses)
    assert both.best_iteration > 60  # the kept weights come from the polish


def test_early_stopping_rule_keeps_the_best_held_out_weights():
    """A stall (no 50 % relative improvement in 2 checks) ends each phase; the best weights are kept."""
    res = train_network(
        _smooth_table(800),
        replace(FAST, max_iterations=200, patience=2, lbfgs_iterations=500, lbfgs_patience=2, min_improvement=0.5),
    )
    assert "adam: early stopping" in res.stop_reason and "lbfgs: early stopping" in res.stop_reason
    assert res.iterations[-1] < 200 + 500
    k = int(np.argmin(res.validation_losses))
    assert res.best_iteration == res.iterations[k]
    # the returned network is the kept one: its held-out MSE (outputs scaled to [-1, 1]) is the minimum
    tab = _smooth_table(800)
    from carparam.aero.training import split_points

    _, i_val = split_points(len(tab), res.options.validation_fraction, res.options.seed)
    y = tab[["a", "b"]].to_numpy()[i_val]
    assert res.network.output_max is not None and res.network.output_min is not None
    half = (res.network.output_max - res.network.output_min) / 2
    mse = np.mean(((res.network.evaluate(tab[list(INPUT_NAMES)].to_numpy()[i_val]) - y) / half) ** 2)
    assert mse == pytest.approx(res.validation_losses[k], rel=1e-4)


def test_map_node_init_needs_map_nodes():
    with pytest.raises(StageError, match="first_layer_init = 'map_nodes' but the training table has no map nodes"):
        train_network(_smooth_table(100), replace(FAST, first_layer_init="map_nodes"))


def test_load_evaluates_without_torch(small_result, tmp_path):
    path = small_result.network.save(tmp_path / "nn.json")
    x = [0.1, -0.2, 0.3, 0.0, 0.5]
    code = (
        "import sys, json; from carparam.aero import AeroNetwork; "
        f"print(json.dumps(AeroNetwork.load({str(path)!r}).evaluate({x}).tolist())); "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    np.testing.assert_allclose(json.loads(out[0]), small_result.network.evaluate(x), atol=1e-12)
    assert out[1] == "False"


def test_network_file_shape_mismatch_raises(small_result, tmp_path):
    doc = small_result.network.to_dict()
    doc["layers"][1]["weights"] = [row[:-1] for row in doc["layers"][1]["weights"]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(InputFileError, match=r"bad.json: layer 1 weights have shape \(16, 15\); expected \(n, 16\)"):
        AeroNetwork.load(bad)
    doc = small_result.network.to_dict()
    doc["outputs"] = doc["outputs"][:1]
    bad.write_text(json.dumps(doc))
    with pytest.raises(InputFileError, match="last layer has 2 outputs; expected 1"):
        AeroNetwork.load(bad)
    bad.write_text('{"format": "something-else"}')
    with pytest.raises(InputFileError, match="format = 'something-else'"):
        AeroNetwork.load(bad)


def test_bad_training_inputs():
    with pytest.raises(StageError, match="optimizer = 'sgd'"):
        TrainingOptions(optimizer="sgd")
    with pytest.raises(StageError, match="knot_steepness"):
        TrainingOptions(knot_steepness=(0.0,))
    with pytest.raises(StageError, match=r"lacks columns \['Cx'"):
        train_network(_smooth_table(50), TrainingOptions(max_iterations=1))


#: Targets on the reference car, % of each coefficient's range: off-grid p99 and max.
P99_BOUND_PCT, MAX_BOUND_PCT = 0.5, 1.0


@pytest.mark.slow  # a full-size training on the reference car (minutes)
def test_reference_car_offgrid_and_lap_accuracy(tmp_path):
    """The flow's default data and training (about 30 s on one core): off-grid p99 < 0.5 %, max < 1 %.

    Over 20,000 random points in the training box and 20,000 in the logged lap's bounding box,
    against multilinear interpolation of the map (what the map FMU computes).
    """
    m = make_reference_map()
    tab = _map_table(m, TrainingDataOptions())
    res = train_network(tab, TrainingOptions())
    lap = make_logged_lap(m)
    val = validate_network(res.network, m.axes, m.tables, lap)
    for box in ("offgrid", "offgrid_lap_box"):
        for c in OUTPUT_NAMES:
            s = val.metrics[box][c]
            assert s["p99_pct"] < P99_BOUND_PCT and s["max_pct"] < MAX_BOUND_PCT, (box, c, s)
    # the lap's box is the bounding box of its inputs, inside the training box
    for n in INPUT_NAMES:
        assert val.metrics["lap_box"][n] == [lap[n].min(), lap[n].max()]
    assert val.metrics["lap_box_inside_training_box"] is True
    for c in ("Cx", "Czf", "Czr"):
        assert val.metrics["lap"]["network_vs_interpolation"][c]["max_pct"] < MAX_BOUND_PCT
        # both models sit inside the logged noise: their error to the log is the noise, not the model
        n_vs_log = val.metrics["lap"]["network_vs_logged"][c]["mean_pct"]
        i_vs_log = val.metrics["lap"]["interpolation_vs_logged"][c]["mean_pct"]
        assert n_vs_log == pytest.approx(i_vs_log, rel=0.05)
    assert val.metrics["lap_points_outside_training_domain"] == 0
    paths = plot_lap_comparison(val, tmp_path)
    assert [p.name for p in paths] == ["lap_Cx.png", "lap_Czf.png", "lap_Czr.png"]
    assert plot_training_curve(res, tmp_path).exists()


def test_validation_rejects_domain_outside_map(small_result):
    m = make_reference_map()
    with pytest.raises(StageError, match="outputs \\['a', 'b'\\] are not tables"):
        validate_network(small_result.network, m.axes, m.tables)
    net = AeroNetwork.from_dict(
        dict(
            small_result.network.to_dict(),
            outputs=[dict(o, name=n) for o, n in zip(small_result.network.to_dict()["outputs"], ("Cx", "Czf"))],
        )
    )
    with pytest.raises(StageError, match="training domain leaves the map.*front_ride_height"):
        validate_network(net, m.axes, m.tables)  # domain [-1, 1] m is far outside the map


def test_sensitivity_study_table_and_plot(tmp_path):
    tab = _smooth_table(1200)
    tab["map_node"] = 0.0
    study = run_sensitivity_study(
        tab, nodes=(4, 24), sizes=(300, 1000), options=replace(FAST, max_iterations=80, patience=80)
    )
    t = study.table
    assert list(t["study"]) == ["neurons", "neurons", "training_size", "training_size"]
    assert list(t["nodes"]) == [4, 24, 16, 16] and list(t["n_interior_points"]) == [1200, 1200, 300, 1000]
    assert list(t["n_parameters"]) == [
        6 * 4 + 5 * 4 + 5 * 2,
        6 * 24 + 25 * 24 + 25 * 2,
        6 * 16 + 17 * 16 + 17 * 2,
        6 * 16 + 17 * 16 + 17 * 2,
    ]
    assert set(t.columns) >= {"training_time_s", "validation_accuracy_pct", "validation_p99_pct"}
    assert t["validation_rms_pct"].iloc[1] < t["validation_rms_pct"].iloc[0]  # more nodes fit better
    assert plot_sensitivity(study, tmp_path).exists()
    with pytest.raises(StageError, match=r"sizes \[5000\] exceed the table's 1200 interior points"):
        run_sensitivity_study(tab, nodes=(), sizes=(5000,), options=FAST)


def test_sensitivity_study_measures_offgrid_error_against_the_map():
    m = make_reference_map()
    box = dict(TrainingDataOptions().ranges, roll_angle=(0.0, 0.0), steer_angle=(0.0, 0.0))
    tab = _map_table(m, TrainingDataOptions(ranges=box, n_interior_points=512))
    study = run_sensitivity_study(
        tab,
        nodes=(8,),
        sizes=(128,),
        map_axes=m.axes,
        map_tables=m.tables,
        n_offgrid_points=500,
        options=TrainingOptions(hidden_layers=(8, 8), max_iterations=3, lbfgs_iterations=5),
    )
    t = study.table
    assert list(t["n_points"]) == [7 * 8 * 5 + 512, 7 * 8 * 5 + 128]
    # the study's number is validate_network's: the largest p99 over the coefficients
    val = validate_network(
        study.results[0].network,
        m.axes,
        m.tables,
        None,
        __import__("carparam.aero", fromlist=["ValidationOptions"]).ValidationOptions(n_offgrid_points=500),
    )
    assert t["offgrid_p99_pct"].iloc[0] == pytest.approx(max(v["p99_pct"] for v in val.metrics["offgrid"].values()))
