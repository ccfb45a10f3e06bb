"""Aero network: training (torch), the numpy evaluation of aero_nn.json, validation, sensitivity."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from carparam.aero import (INPUT_NAMES, OUTPUT_NAMES, AeroNetwork, TrainingOptions, build_input_table,
                           interpolate_map, plot_lap_comparison, plot_sensitivity, run_sensitivity_study,
                           train_network, validate_network)
from carparam.errors import InputFileError, StageError
from refcar.aeromap import make_logged_lap, make_reference_map

torch = pytest.importorskip("torch")


def _smooth_table(n=1500, seed=0):
    """A smooth known function of the five inputs on [-1, 1]^5."""
    x = np.random.default_rng(seed).uniform(-1, 1, (n, 5))
    df = pd.DataFrame(x, columns=list(INPUT_NAMES))
    df["a"] = np.sin(1.5 * x[:, 0]) * (1 + 0.3 * x[:, 1])
    df["b"] = x[:, 2] ** 2 - 0.5 * x[:, 3] * x[:, 4]
    return df


FAST = dict(hidden_layers=(16, 16), output_names=("a", "b"), max_iterations=60, patience=60)


@pytest.fixture(scope="module")
def small_result():
    return train_network(_smooth_table(), TrainingOptions(**FAST))


def _torch_model(net: AeroNetwork):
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


def test_numpy_json_equals_torch(small_result, tmp_path):
    path = small_result.network.save(tmp_path / "aero_nn.json")
    net = AeroNetwork.load(path)
    x = np.random.default_rng(3).uniform(-1, 1, (200, 5))
    with torch.no_grad():
        yn = _torch_model(net)(torch.as_tensor((x - net.input_offset) / net.input_scale)).numpy()
    y_torch = net.output_offset + net.output_scale * yn
    np.testing.assert_allclose(net.evaluate(x), y_torch, rtol=0, atol=1e-6)
    np.testing.assert_allclose(net.evaluate(x[7]), y_torch[7], rtol=0, atol=1e-6)   # single point
    doc = json.loads(open(path).read())
    assert doc["activation"] == "tanh" and doc["layer_sizes"] == [5, 16, 16, 2]
    assert [i["unit"] for i in doc["inputs"]] == ["m", "m", "rad", "rad", "rad"]


def test_training_is_deterministic(small_result):
    again = train_network(_smooth_table(), TrainingOptions(**FAST))
    for w1, w2 in zip(small_result.network.weights, again.network.weights):
        np.testing.assert_array_equal(w1, w2)
    assert small_result.validation_losses == again.validation_losses


def test_small_training_converges_on_smooth_function():
    res = train_network(_smooth_table(3000), TrainingOptions(hidden_layers=(32, 32), output_names=("a", "b"),
                                                             max_iterations=300))
    assert res.validation_losses[-1] < 0.02 * res.validation_losses[0]
    assert max(res.validation_rms_pct.values()) < 1.0    # RMS below 1 % of each output's range
    assert res.n_validation == 450 and res.n_train == 2550


def test_load_evaluates_without_torch(small_result, tmp_path):
    path = small_result.network.save(tmp_path / "nn.json")
    x = [0.1, -0.2, 0.3, 0.0, 0.5]
    code = ("import sys, json; from carparam.aero import AeroNetwork; "
            f"print(json.dumps(AeroNetwork.load({str(path)!r}).evaluate({x}).tolist())); "
            "print('torch' in sys.modules)")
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
    with pytest.raises(StageError, match=r"lacks columns \['Cx'"):
        train_network(_smooth_table(50), TrainingOptions(max_iterations=1))


def test_reference_car_offgrid_and_lap_accuracy(tmp_path):
    """Small, fast training (2 x 50, <= 25 s) on the reference map: off-grid p99 below 2.5 % of range."""
    m = make_reference_map()
    tab = build_input_table()
    tab[list(OUTPUT_NAMES)] = interpolate_map(m.axes, m.tables, tab.to_numpy())
    res = train_network(tab, TrainingOptions(hidden_layers=(50, 50), max_iterations=60, time_limit_s=25.0))
    lap = make_logged_lap(m)
    val = validate_network(res.network, m.axes, m.tables, lap)
    for c in OUTPUT_NAMES:
        assert val.metrics["offgrid"][c]["p99_pct"] < 2.5, (c, val.metrics["offgrid"][c])
    for c in ("Cx", "Czf", "Czr"):
        assert val.metrics["lap"]["network_vs_interpolation"][c]["max_pct"] < 2.5
        # both models sit inside the logged noise: their error to the log is the noise, not the model
        n_vs_log = val.metrics["lap"]["network_vs_logged"][c]["mean_pct"]
        i_vs_log = val.metrics["lap"]["interpolation_vs_logged"][c]["mean_pct"]
        assert n_vs_log == pytest.approx(i_vs_log, rel=0.25)
    assert val.metrics["lap_points_outside_training_domain"] == 0
    paths = plot_lap_comparison(val, tmp_path)
    assert [p.name for p in paths] == ["lap_Cx.png", "lap_Czf.png", "lap_Czr.png"]


def test_validation_rejects_domain_outside_map(small_result):
    m = make_reference_map()
    with pytest.raises(StageError, match="outputs \\['a', 'b'\\] are not tables"):
        validate_network(small_result.network, m.axes, m.tables)
    net = AeroNetwork.from_dict(dict(small_result.network.to_dict(), outputs=[
        dict(o, name=n) for o, n in zip(small_result.network.to_dict()["outputs"], ("Cx", "Czf"))]))
    with pytest.raises(StageError, match="training domain leaves the map.*front_ride_height"):
        validate_network(net, m.axes, m.tables)   # domain [-1, 1] m is far outside the map


def test_sensitivity_study_table_and_plot(tmp_path):
    study = run_sensitivity_study(_smooth_table(800), nodes=(4, 24),
                                  options=TrainingOptions(output_names=("a", "b"), max_iterations=80, patience=80))
    t = study.table
    assert list(t["nodes"]) == [4, 24]
    assert set(t.columns) >= {"training_time_s", "validation_accuracy_pct", "validation_p99_pct"}
    assert t["validation_rms_pct"].iloc[1] < t["validation_rms_pct"].iloc[0]   # more nodes fit better
    assert plot_sensitivity(study, tmp_path).exists()
