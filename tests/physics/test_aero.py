"""Aero maps, the map FMU and training-data generation (carparam.aero, refcar.aeromap)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from carparam.aero import (
    INPUT_NAMES,
    OUTPUT_NAMES,
    REFERENCE_MAPPING,
    AeroMap,
    TrainingDataOptions,
    build_input_table,
    build_training_points,
    generate_training_data,
    interior_points,
    interpolate_map,
    read_logged_lap,
    validate_map,
)
from carparam.aero.maps import parse_aero_element
from carparam.errors import FmuError, InputFileError, StageError
from refcar.aeromap import aero_element_text, fmu_build_inputs, make_reference_map, write_aero_element

ROOT = Path(__file__).resolve().parents[2]
DEG = math.pi / 180


@pytest.fixture(scope="module")
def ref_map() -> AeroMap:
    return make_reference_map()


@pytest.fixture(scope="module")
def map_fmu(ref_map, tmp_path_factory):
    fmubuild = pytest.importorskip("refcar.fmubuild")
    sv, gen = fmu_build_inputs(ref_map.axes, ref_map.tables)
    return fmubuild.build_fmu(
        ROOT / "src/refcar/fmus/aero_map", tmp_path_factory.mktemp("aero") / "aero_map.fmu", sv, gen
    )


def _random_points(m: AeroMap, n: int, seed: int) -> np.ndarray:
    lo = np.array([a[0] for a in m.axes.values()])
    hi = np.array([a[-1] for a in m.axes.values()])
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, 5))


# ------------------------------------------------------------------ synthetic map shape


def test_reference_map_magnitudes_at_peak(ref_map):
    t = ref_map.tables
    i = (2, 4, 2, 2, 2)  # FRH 18 mm, RRH 60 mm, yaw = roll = steer = 0
    cla = t["Czf"][i] + t["Czr"][i]
    assert 2.5 <= cla <= 3.5
    assert 1.0 <= t["Cx"][i] <= 1.2
    assert t["Czf"][i] / cla == pytest.approx(0.40, abs=0.02)
    # downforce peak in the ride-height plane at zero angles is at that node
    cz0 = (t["Czf"] + t["Czr"])[:, :, 2, 2, 2]
    assert np.unravel_index(np.argmax(cz0), cz0.shape) == (2, 4)


def test_reference_map_stall_and_balance(ref_map):
    t = ref_map.tables
    czf = t["Czf"][:, 4, 2, 2, 2]
    assert czf[0] < 0.8 * czf[2]  # front stall at 6 mm
    bal = t["Czf"][:, :, 2, 2, 2] / (t["Czf"] + t["Czr"])[:, :, 2, 2, 2]
    assert bal[1:, :].max() - bal[1:, :].min() > 0.1  # balance moves across the map


def test_reference_map_symmetry(ref_map):
    """Mirror symmetry: Cx, Cz even and Cy, Cmx odd under (yaw, roll, steer) -> -(yaw, roll, steer)."""
    t = ref_map.tables
    mirror = (slice(None), slice(None), slice(None, None, -1), slice(None, None, -1), slice(None, None, -1))
    for n in ("Cx", "Czf", "Czr"):
        np.testing.assert_array_equal(t[n], t[n][mirror])
        np.testing.assert_array_equal(t[n], t[n][:, :, ::-1])  # even in yaw alone
    for n in ("Cyf", "Cyr", "Cmx"):
        np.testing.assert_array_equal(t[n], -t[n][mirror])
        assert np.all(t[n][:, :, 2, 2, 2] == 0.0)
    # quadratic fall-off with yaw: loss at 6 deg is 4x the loss at 3 deg (to table rounding)
    cz = (t["Czf"] + t["Czr"])[2, 4, :, 2, 2]
    assert (cz[2] - cz[4]) / (cz[2] - cz[3]) == pytest.approx(4.0, rel=0.01)


def test_xml_round_trip(ref_map, tmp_path):
    import defusedxml.ElementTree as ET

    from carparam.aero import read_aero_map

    text = aero_element_text(ref_map)
    back = parse_aero_element(ET.fromstring(text))
    for n in INPUT_NAMES:
        np.testing.assert_array_equal(back.axes[n], ref_map.axes[n])
    for n in OUTPUT_NAMES:
        np.testing.assert_array_equal(back.tables[n], ref_map.tables[n])
    # insertion before </vehicle>, then replacement of the element, nothing else touched
    f = tmp_path / "vehicle.xml"
    f.write_text('<vehicle name="x">\n  <mass unit="kg">1</mass>\n</vehicle>\n')
    write_aero_element(f, text)
    write_aero_element(f, text)
    src = f.read_text()
    assert src.count("<aero ") == 1 and '<mass unit="kg">1</mass>' in src
    assert read_aero_map(f).shape == (8, 8, 5, 5, 5)


# ------------------------------------------------------------------ the map FMU


def test_fmu_matches_regular_grid_interpolator(ref_map, map_fmu):
    from fmpy.validation import validate_fmu

    from carparam.fmu.simulate import simulate_fmu

    assert validate_fmu(str(map_fmu)) == []
    pts = _random_points(ref_map, 400, seed=1)
    pts[0] = [a[0] for a in ref_map.axes.values()]  # a corner
    pts[1] = [a[3] for a in ref_map.axes.values()]  # a node
    inp = np.zeros(len(pts), dtype=[("time", float)] + [(n, float) for n in INPUT_NAMES])
    inp["time"] = np.arange(len(pts))
    for j, n in enumerate(INPUT_NAMES):
        inp[n] = pts[:, j]
    r = simulate_fmu(
        map_fmu,
        inputs=inp,
        output=list(OUTPUT_NAMES) + ["out_of_range"],
        start_time=0.0,
        stop_time=float(len(pts)),
        step_size=1.0,
    )
    got = np.column_stack([r[n][1:] for n in OUTPUT_NAMES])
    np.testing.assert_allclose(got, interpolate_map(ref_map.axes, ref_map.tables, pts), rtol=0, atol=1e-9)
    assert np.all(r["out_of_range"] == 0)


def test_fmu_flags_and_clamps_out_of_range(ref_map, map_fmu):
    from carparam.fmu.simulate import simulate_fmu

    inside = {n: float(a[2]) for n, a in ref_map.axes.items()}
    outside = dict(inside, front_ride_height=0.001)  # below the 6 mm axis start
    r = simulate_fmu(map_fmu, start_values=outside, output=["Czf", "out_of_range"], stop_time=1.0, step_size=1.0)
    assert r["out_of_range"][-1] == 1.0
    clamped = interpolate_map(
        ref_map.axes, ref_map.tables, [dict(inside, front_ride_height=0.006)[n] for n in INPUT_NAMES], names=("Czf",)
    )
    assert r["Czf"][-1] == pytest.approx(clamped[0], abs=1e-12)
    with pytest.raises(FmuError, match="front_ride_height"):
        simulate_fmu(
            map_fmu, start_values=dict(outside, fail_out_of_range=1.0), output=["Czf"], stop_time=1.0, step_size=1.0
        )


# ------------------------------------------------------------------ training data


def test_training_table_equals_interpolation(ref_map, map_fmu):
    ranges = {
        "front_ride_height": (0.013, 0.045, 0.004),
        "rear_ride_height": (0.025, 0.085, 0.0075),
        "yaw_angle": (-5 * DEG, 5 * DEG, 2.5 * DEG),
        "roll_angle": (-2 * DEG, 2 * DEG, 1 * DEG),
        "steer_angle": (-8 * DEG, 8 * DEG, 4 * DEG),
    }
    done = []
    tab = generate_training_data(
        map_fmu,
        REFERENCE_MAPPING,
        ranges,
        n_jobs=1,
        chunk_size=777,
        domain=ref_map.axes,
        progress=lambda d, n: done.append((d, n)),
    )
    assert len(tab) == 9 * 9 * 5 * 5 * 5 and list(tab.columns) == [*INPUT_NAMES, "map_node", *OUTPUT_NAMES]
    ref = interpolate_map(ref_map.axes, ref_map.tables, tab[list(INPUT_NAMES)].to_numpy())
    np.testing.assert_allclose(tab[list(OUTPUT_NAMES)].to_numpy(), ref, rtol=0, atol=1e-9)
    assert done[-1] == (len(tab), len(tab))


def test_training_table_of_map_nodes_and_sobol_points(ref_map, map_fmu):
    """Nodes + interior points through the FMU: the FMU's values are the map's own at the nodes."""
    opt = TrainingDataOptions(n_interior_points=512, chunk_size=3000)
    tab = generate_training_data(map_fmu, REFERENCE_MAPPING, opt, domain=ref_map.axes)
    nodes = tab[tab["map_node"] == 1]
    assert len(nodes) == 7 * 8 * 5 * 5 * 5 and len(tab) == 7000 + 512
    # at a node the multilinear map is its table value (no interpolation involved)
    i = (2, 4, 2, 2, 2)  # FRH 18 mm (the downforce peak), RRH 60 mm, zero angles
    at = nodes[
        np.isclose(nodes["front_ride_height"], 0.018)
        & np.isclose(nodes["rear_ride_height"], 0.060)
        & (nodes["yaw_angle"] == 0)
        & (nodes["roll_angle"] == 0)
        & (nodes["steer_angle"] == 0)
    ]
    assert len(at) == 1
    for n in OUTPUT_NAMES:
        assert at[n].iloc[0] == pytest.approx(ref_map.tables[n][i], abs=1e-9)
    ref = interpolate_map(ref_map.axes, ref_map.tables, tab[list(INPUT_NAMES)].to_numpy())
    np.testing.assert_allclose(tab[list(OUTPUT_NAMES)].to_numpy(), ref, rtol=0, atol=1e-9)


def test_default_training_points_hold_every_map_node_in_the_box(ref_map):
    pts = build_training_points(None, ref_map.axes)
    nodes = pts[pts["map_node"] == 1]
    assert len(nodes) == 7 * 8 * 5 * 5 * 5 and len(pts) == 7000 + 16384
    # the nodes the earlier 4 mm / 7 mm / 2 deg grid skipped are there: 18, 30, 42 mm; 30..80 mm; +-3 deg
    frh = np.unique(np.round(nodes["front_ride_height"] * 1e3, 9))
    np.testing.assert_array_equal(frh, [12, 18, 24, 30, 36, 42, 48])
    np.testing.assert_array_equal(np.unique(np.round(nodes["rear_ride_height"] * 1e3, 9)), np.arange(20, 91, 10))
    np.testing.assert_allclose(np.unique(nodes["yaw_angle"]) / DEG, [-6, -3, 0, 3, 6], atol=1e-12)
    inner = pts[pts["map_node"] == 0][list(INPUT_NAMES)].to_numpy()
    box = TrainingDataOptions().box
    lo, hi = np.array([box[n][0] for n in INPUT_NAMES]), np.array([box[n][1] for n in INPUT_NAMES])
    assert np.all(inner >= lo) and np.all(inner <= hi)
    # space-filling: every one of the 2**14 / 2**4 = 1024 equal slabs along each input holds 16 points
    # (a scrambled Sobol set of 2**m points is a (0, m, 1)-net in each single coordinate)
    u = (inner - lo) / (hi - lo)
    for j in range(5):
        counts = np.bincount(np.floor(u[:, j] * 1024).astype(int), minlength=1024)
        assert counts.min() == counts.max() == 16
    # seeded: the same options give the same points, another seed other points
    np.testing.assert_array_equal(build_training_points(None, ref_map.axes).to_numpy(), pts.to_numpy())
    other = build_training_points(TrainingDataOptions(sampling_seed=1), ref_map.axes)
    assert not np.allclose(other[list(INPUT_NAMES)].to_numpy()[7000:], inner)


def test_latin_hypercube_interior_points():
    box = TrainingDataOptions().box
    p = interior_points(box, 200, sampling="lhs", seed=3)
    for j, n in enumerate(INPUT_NAMES):  # one point in each of the 200 strata of every input
        u = (p[:, j] - box[n][0]) / (box[n][1] - box[n][0])
        np.testing.assert_array_equal(np.sort(np.floor(u * 200).astype(int)), np.arange(200))


def test_training_data_options_from_car_toml_keys():
    opt = TrainingDataOptions.from_options(
        {
            "front_ride_height_mm": [14.0, 40.0],
            "yaw_angle_deg": [-4, 4],
            "n_interior_points": 1024,
            "interior_sampling": "lhs",
            "sampling_seed": 7,
        }
    )
    assert opt.box["front_ride_height"] == pytest.approx((0.014, 0.040))
    assert opt.box["yaw_angle"] == pytest.approx((-4 * DEG, 4 * DEG))
    assert opt.box["steer_angle"] == pytest.approx((-10 * DEG, 10 * DEG))  # the default box
    assert (opt.n_interior_points, opt.interior_sampling, opt.sampling_seed, opt.grid_steps) == (1024, "lhs", 7, False)
    with pytest.raises(StageError, match=r"\[options.aero_training_data\] \['n_points'\] unknown"):
        TrainingDataOptions.from_options({"n_points": 5})
    with pytest.raises(StageError, match=r"rear_ride_height_mm = \[90.0, 20.0\]; expected \[min, max\]"):
        TrainingDataOptions.from_options({"rear_ride_height_mm": [90.0, 20.0]})
    with pytest.raises(StageError, match="unit 'kg'"):
        TrainingDataOptions.from_options({"yaw_angle_kg": [-1, 1]})
    with pytest.raises(StageError, match="interior_sampling = 'random'"):
        TrainingDataOptions(interior_sampling="random")
    with pytest.raises(StageError, match="map_nodes = true needs the map's axes"):
        build_training_points(TrainingDataOptions())


def test_training_range_outside_map_raises(ref_map, map_fmu):
    bad = {n: (float(a[0]), float(a[-1]), float(a[-1] - a[0])) for n, a in ref_map.axes.items()}
    bad["rear_ride_height"] = (0.010, 0.090, 0.010)  # map starts at 20 mm
    with pytest.raises(StageError, match="rear_ride_height.*leaves the aero map axis"):
        generate_training_data(map_fmu, REFERENCE_MAPPING, bad, domain=ref_map.axes)
    # without the domain, the FMU's out_of_range flag on the corners catches it
    with pytest.raises(StageError, match="flags .* out of range"):
        generate_training_data(map_fmu, REFERENCE_MAPPING, bad)
    box = dict(TrainingDataOptions().ranges, front_ride_height=(0.004, 0.048))  # map starts at 6 mm
    with pytest.raises(StageError, match="front_ride_height = \\[0.004, 0.048\\] m leaves the aero map axis"):
        generate_training_data(map_fmu, REFERENCE_MAPPING, TrainingDataOptions(ranges=box), domain=ref_map.axes)


def test_bad_ranges_and_mapping(map_fmu):
    with pytest.raises(StageError, match="whole number of steps"):
        build_input_table({n: (0.0, 1.0, 0.3) for n in INPUT_NAMES})
    with pytest.raises(StageError, match="lack"):
        build_input_table({"front_ride_height": (0.01, 0.02, 0.01)})
    mapping = dict(REFERENCE_MAPPING, Cx="drag_coefficient")
    with pytest.raises(FmuError, match="drag_coefficient"):
        generate_training_data(
            map_fmu,
            mapping,
            {n: (0.0, 0.0, 1.0) for n in INPUT_NAMES}
            | {"front_ride_height": (0.02, 0.02, 1.0), "rear_ride_height": (0.06, 0.06, 1.0)},
        )


# ------------------------------------------------------------------ bad maps and laps


def test_map_with_nan_or_non_monotone_axis_raises(ref_map):
    tables = dict(ref_map.tables)
    tables["Czr"] = tables["Czr"].copy()
    tables["Czr"][1, 2, 3, 4, 0] = np.nan
    with pytest.raises(InputFileError, match=r"Czr value at grid index \(1, 2, 3, 4, 0\) = nan"):
        validate_map(ref_map.axes, tables)
    axes = dict(ref_map.axes)
    axes["yaw_angle"] = axes["yaw_angle"][[0, 2, 1, 3, 4]]
    with pytest.raises(InputFileError, match="yaw_angle is not strictly increasing"):
        AeroMap(axes=axes, tables=ref_map.tables)
    with pytest.raises(InputFileError, match="outside the aero map axis"):
        interpolate_map(ref_map.axes, ref_map.tables, [0.002, 0.05, 0, 0, 0])


def test_logged_lap_file(ref_map, tmp_path):
    path = ROOT / "data/cars/f3-ref/logged_lap.csv"
    lap = read_logged_lap(path)
    assert lap["time"].iloc[-1] > 60 and len(lap) > 1000
    ref = interpolate_map(ref_map.axes, ref_map.tables, lap[list(INPUT_NAMES)].to_numpy(), names=("Cx", "Czf", "Czr"))
    resid = lap[["Cx", "Czf", "Czr"]].to_numpy() - ref
    np.testing.assert_allclose(resid.std(axis=0), [0.006, 0.02, 0.02], rtol=0.15)  # the stated noise
    np.testing.assert_allclose(resid.mean(axis=0), 0.0, atol=0.003)
    bad = tmp_path / "lap.csv"
    lap.drop(columns=["Czr"]).to_csv(bad, index=False)
    with pytest.raises(InputFileError, match=r"lacks column\(s\) \['Czr'\]"):
        read_logged_lap(bad)


def test_import_does_not_load_torch():
    code = "import sys, carparam.aero; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
