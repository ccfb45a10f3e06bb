"""The suspension stage task: reference sweep FMUs built into a copy of the car, the CSV route, options.

Independent checks: the design-position MR of the table against the Python reference kinematics
(``refcar.kinematics.AxleModel``), the fitted corner-damper cubic against ``numpy.polyfit`` of the
Python reference's MRs at the same wheel travels, the CSV route against the polynomials the
resource CSVs were written from.
"""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from carparam.errors import InputFileError
from carparam.inputs import CarInputs
from carparam.runs.artefacts import ArtefactStore
from carparam.stage_key import stage_fingerprint
from carparam.stages.suspension import STAGE as SUSPENSION
from carparam.suspension import SweepSpec, run_sweep, sweep_cases
from tests.tasks.cars import write_car

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "data" / "cars" / "f3-ref"
RES = REPO / "tests" / "resources" / "suspension"
ELEMENTS = ("corner_damper", "torsion_bar", "heave_spring", "heave_damper", "arb")
RATES = ("spring_rate", "heave_spring_rate", "arb_rate", "damper_rate", "heave_damper_rate")
N_TERMS = {
    "front": {"corner_damper": 4, "torsion_bar": 4, "heave_spring": 10, "heave_damper": 10, "arb": 10},
    "rear": {"corner_damper": 4, "torsion_bar": 4, "heave_spring": 4, "heave_damper": 4, "arb": 6},
}


@contextlib.contextmanager
def _no_prefect(calls: list):
    """publish_* and the progress artifact replaced: ``.fn()`` runs without a Prefect server."""

    @contextlib.contextmanager
    def progress(car, stage, total, **kw):
        yield lambda done, n: calls.append((done, n))

    import tasks.stage_task as ts  # Prefect: imported when a test runs the task, not at collection

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ts, "task_progress", progress)
        yield


def _run(car, out, **kw):
    import tasks.stage_task as ts

    return ts.run_stage.fn(stage=SUSPENSION, car=car, upstream={}, out_dir=str(out), **kw)


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    pytest.importorskip("refcar.fmubuild")
    from refcar.build import build_car_fmus

    folder = tmp_path_factory.mktemp("car") / "f3-ref"
    shutil.copytree(CAR, folder, ignore=shutil.ignore_patterns("fmus"))
    (folder / "fmus").mkdir()
    built = build_car_fmus(folder, only=["suspension_front", "suspension_rear"])
    assert set(built) == {"suspension_front", "suspension_rear"}
    return CarInputs.from_folder(folder, experiments=["suspension_front", "suspension_rear"])


@pytest.fixture(scope="module")
def run(car, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    calls: list = []
    with _no_prefect(calls):
        result = _run(car, out, n_jobs=1)
    return SimpleNamespace(
        result=result, out=out, calls=calls, store=ArtefactStore(out), params=result["result"]["parameters"]
    )


def _fits(params):
    return {k: v for k, v in params.items() if v["kind"] == "fit"}


@pytest.mark.slow  # the suspension sweeps through the FMUs (about 35 s, once per module)
def test_parameters_one_entry_per_element_and_axle(run):
    p = _fits(run.params)
    assert run.result["stage"] == "suspension"
    assert set(p) == {f"{e}_{a}" for a in ("front", "rear") for e in ELEMENTS}
    for name, entry in p.items():
        elem, axle = name.rsplit("_", 1)
        assert entry["fit"] == "polynomial"
        assert len(entry["value"]) == len(entry["basis"]) == N_TERMS[axle][elem], name
        assert entry["unit"] == ("m/rad" if elem in ("torsion_bar", "arb") else "1"), name
        assert entry["r2"] > 0.99 and entry["source"] and entry["description"], name
    assert p["corner_damper_front"]["basis"] == ["1", "z", "z^2", "z^3"]
    assert p["heave_spring_front"]["variables"] == {"z_avg": "m", "steer": "m"}  # rack travel
    # the fitted range is the sweep range of [options.suspension] (-30 .. 30 mm, rack -44 .. 44 mm)
    assert p["corner_damper_rear"]["range"]["z"] == pytest.approx([-0.030, 0.030], abs=1e-12)
    assert p["arb_front"]["range"]["steer"] == pytest.approx([-0.044, 0.044], abs=1e-12)
    assert "steer" not in p["arb_rear"]["range"]


@pytest.mark.slow  # the suspension sweeps through the FMUs (about 35 s, once per module)
def test_element_rates_are_the_xml_values_in_si(run):
    """vehicle.xml: front corner spring 130 N/mm, ARB 40 N.m/deg, corner damper 5 N.s/mm (mapping units)."""
    import math

    p = run.params
    assert {f"{r}_{a}" for r in RATES for a in ("front", "rear")} <= set(p)
    assert (p["spring_rate_front"]["value"], p["spring_rate_front"]["unit"]) == (130.0e3, "N/m")
    assert p["arb_rate_front"]["unit"] == "N.m/rad"
    assert p["arb_rate_front"]["value"] == pytest.approx(40.0 * 180.0 / math.pi, rel=1e-12)
    assert (p["damper_rate_front"]["value"], p["damper_rate_front"]["unit"]) == (5000.0, "N.s/m")
    assert "corner_damper_front" in p["damper_rate_front"]["description"]  # which MR it pairs with


@pytest.mark.slow  # the suspension sweeps through the FMUs (about 35 s, once per module)
def test_sweep_tables_are_artefacts_with_the_expected_columns(run):
    a = run.result["artefacts"]
    assert {"sweep_front", "sweep_rear", "parameters"} <= set(a)
    assert sorted(k for k in a if k.startswith("figure:")) == sorted(f"figure:{n}" for n in _fits(run.params))
    for axle, runs in (("front", 55), ("rear", 11)):  # 5 racks x (5 + 1 + 5) runs; 1 x 11
        rec = a[f"sweep_{axle}"]
        assert run.store.verify(rec) and rec["path"].endswith(".csv")
        t = pd.read_csv(run.store.path(rec))
        expected = {
            "case",
            "experiment",
            "steer_held",
            "held_m",
            "z_left",
            "z_right",
            "mr_corner_damper",
            "mr_torsion_bar",
            "mr_heave_spring",
            "mr_heave_damper",
            "mr_arb",
            "corner_damper_compression",
            "torsion_bar_twist",
            "heave_spring_compression",
            "heave_damper_compression",
            "arb_twist",
        }
        assert expected <= set(t.columns), axle
        assert ("steer" in t.columns) == (axle == "front")
        assert t["case"].nunique() == runs and len(t) == runs * 61  # every ramp point once, no repeats
        assert set(t["experiment"]) == {"one_wheel", "parallel", "opposite"}
        assert run.result["result"]["metrics"][f"{axle}_runs"] == runs
    assert run.calls[-1] == (66, 66) and all(b >= a for (a, _), (b, _) in zip(run.calls, run.calls[1:]))
    store_json = run.store.read_json(a["parameters"])
    assert store_json["parameters"] == run.params


@pytest.fixture(scope="module")
def reference_front(car):
    from refcar.kinematics import AxleModel, read_kinematics_xml

    return AxleModel(read_kinematics_xml(car.vehicle_xml.path)["front"])


@pytest.mark.slow  # the suspension sweeps through the FMUs (about 35 s, once per module)
def test_corner_damper_matches_python_reference_kinematics(run, reference_front):
    t = pd.read_csv(run.store.path(run.result["artefacts"]["sweep_front"]))
    design = t[(t["z_left"].abs() < 1e-12) & (t["z_right"].abs() < 1e-12) & (t["steer"].abs() < 1e-12)]
    ref0 = reference_front.solve(0.0, 0.0, 0.0).outputs["mr_damper_left"]
    assert len(design) > 0
    assert_allclose(design["mr_corner_damper"], ref0, rtol=0, atol=1e-9)
    # the fit's rows (opposite wheel at 0 within 0.5 mm, zero steer), MRs recomputed by the Python
    # reference at their wheel travels and fitted with numpy.polyfit: the same cubic
    rows = t[(t["z_right"].abs() <= 5e-4) & (t["steer"].abs() <= 1e-6)].sort_values("z_left")
    ref = reference_front.solve_path(rows["z_left"].to_numpy(), rows["z_right"].to_numpy(), np.zeros(len(rows)))
    expected = np.polyfit(rows["z_left"].to_numpy(), ref["mr_damper_left"], 3)[::-1]
    fit = run.params["corner_damper_front"]
    assert fit["n_rows"] == len(rows)
    assert fit["value"][0] == pytest.approx(expected[0], abs=1e-6)  # MR at z = 0
    assert_allclose(fit["value"], expected, rtol=1e-6, atol=1e-9)
    # and the cubic stays within its reported residual of the exact design MR
    assert abs(fit["value"][0] - ref0) <= fit["max_residual"]


def test_options_hold_the_xml_sweep_ranges():
    from refcar.kinematics import read_kinematics_xml
    from refcar.suspension import sweep_spec

    car = CarInputs.from_folder(CAR, experiments=[])  # car.toml and the XML only: no FMU built
    axles = read_kinematics_xml(car.vehicle_xml.path)
    opts = car.stage_options("suspension")
    for axle in ("front", "rear"):
        got, want = SweepSpec.from_options(opts[axle]), sweep_spec(axles[axle])
        for f in ("wheel_travel_min_m", "wheel_travel_max_m", "steer_min", "steer_max", "ramp_time_s"):
            assert getattr(got, f) == pytest.approx(getattr(want, f), abs=1e-12), (axle, f)
        for f in ("steer_steps", "opposite_steps", "ramp_points", "steer_unit", "experiments"):
            assert getattr(got, f) == getattr(want, f), (axle, f)


def _csv_car(folder, options=None):
    return write_car(
        folder,
        {
            "suspension_front": {"csv": RES / "front_sweep.csv", "mapping": RES / "mapping.toml"},
            "suspension_rear": {"csv": RES / "rear_sweep.csv", "mapping": RES / "mapping_rear.toml"},
        },
        {"suspension": options} if options else None,
        car_id="csv-car",
    )


@pytest.mark.slow  # the suspension stage on CSV sweeps (about 5 s)
def test_csv_route(tmp_path):
    calls: list = []
    car = CarInputs.from_folder(_csv_car(tmp_path / "car"))
    with _no_prefect(calls):
        res = _run(car, tmp_path / "out")
    p = res["result"]["parameters"]
    # the polynomials the resource CSVs were written from (tests/physics/test_suspension_fit.py)
    assert_allclose(p["corner_damper_front"]["value"], [1.0, -2.0, 30.0, 150.0], rtol=1e-7, atol=1e-9)
    assert_allclose(p["arb_rear"]["value"], [0.089, -0.001, -0.48, 0.5, 0.2, 3.0], rtol=1e-6, atol=1e-9)
    assert p["heave_spring_front"]["variables"]["steer"] == "rad"  # a steering angle in deg
    assert res["result"]["metrics"]["front_source"] == res["result"]["metrics"]["rear_source"] == "csv"
    t = pd.read_csv(ArtefactStore(tmp_path / "out").path(res["artefacts"]["sweep_front"]))
    assert {"z_left", "z_right", "steer", "mr_arb"} <= set(t.columns)
    assert t["z_left"].abs().max() == pytest.approx(0.03)  # mm -> m


# --- options, cache key, bad input (no FMU runs) -------------------------------------------
def test_sweep_spec_from_options_and_case_count():
    spec = SweepSpec.from_options(
        {
            "wheel_travel_min_mm": -25,
            "wheel_travel_max_mm": 35,
            "steer_angle_min_deg": -10,
            "steer_angle_max_deg": 10,
            "steer_steps": 3,
            "opposite_steps": 2,
            "ramp_points": 11,
        }
    )
    assert spec.wheel_travel_min_m == pytest.approx(-0.025) and spec.steer_unit == "rad"
    assert_allclose(spec.steer_values(), np.radians([-10, 0, 10]))
    cases = sweep_cases(spec)
    assert len(cases) == 3 * (2 + 1 + 2)
    for c in cases:  # every ramp stays inside the range and is smooth at its ends
        assert c.z_left_m.min() >= -0.025 - 1e-15 and c.z_left_m.max() <= 0.035 + 1e-15
        assert c.z_right_m.min() >= -0.025 - 1e-15 and c.z_right_m.max() <= 0.035 + 1e-15
    opp = [c for c in cases if c.experiment == "opposite"]
    for c in opp:  # opposite travel: the average travel stays at the held value
        assert_allclose(0.5 * (c.z_left_m + c.z_right_m), c.held_m, atol=1e-15)
    assert_allclose(sorted({c.held_m for c in opp}), [-0.0125, 0.0175])
    assert len(sweep_cases(spec, experiments=["parallel"])) == 3


@pytest.mark.parametrize(
    "opts,match",
    [
        ({"wheel_travel_min_mm": -30}, r"wheel_travel_max_mm missing"),
        ({"wheel_travel_min_mm": 5, "wheel_travel_max_mm": 30}, r"expected min < 0 < max"),
        ({"wheel_travel_min_mm": -30, "wheel_travel_max_mm": 30, "wheel_travel_min_deg": 1}, r"unit suffix 'deg'"),
        ({"wheel_travel_min_mm": -30, "wheel_travel_max_mm": 30, "bump_mm": 1}, r"bump_mm: unknown key"),
        (
            {
                "wheel_travel_min_mm": -30,
                "wheel_travel_max_mm": 30,
                "rack_travel_max_mm": 40,
                "steer_angle_min_deg": -20,
            },
            r"both rack_travel_\* and steer_angle_\*",
        ),
        (
            {"wheel_travel_min_mm": -30, "wheel_travel_max_mm": 30, "experiments": ["bounce"]},
            r"experiments \['bounce'\]",
        ),
    ],
)
def test_sweep_spec_bad_options(opts, match):
    with pytest.raises(InputFileError, match=r"\[options.suspension\] front.*" + match):
        SweepSpec.from_options(opts, where="[options.suspension] front")


def test_cache_key_sees_content_and_options_not_paths(tmp_path):
    base = CarInputs.from_folder(_csv_car(tmp_path / "a"))
    key = stage_fingerprint(SUSPENSION, base)
    # the same files from another folder: same key (content, not path)
    assert stage_fingerprint(SUSPENSION, CarInputs.from_folder(_csv_car(tmp_path / "b"))) == key
    # an option changes it
    assert stage_fingerprint(SUSPENSION, CarInputs.from_folder(_csv_car(tmp_path / "c", {"corner_degree": 2}))) != key
    # a CSV's content changes it
    csv = tmp_path / "front.csv"
    csv.write_text((RES / "front_sweep.csv").read_text() + "\n")
    moved = write_car(
        tmp_path / "d",
        {
            "suspension_front": {"csv": csv, "mapping": RES / "mapping.toml"},
            "suspension_rear": {"csv": RES / "rear_sweep.csv", "mapping": RES / "mapping_rear.toml"},
        },
    )
    assert stage_fingerprint(SUSPENSION, CarInputs.from_folder(moved))["files"] != key["files"]


def test_stage_bad_input(tmp_path):
    fake = tmp_path / "x.fmu"
    fake.write_bytes(b"not an fmu")
    car = CarInputs.from_folder(
        write_car(
            tmp_path / "car",
            {
                # an FMU with its (FMU) mapping but no [options.suspension] front table
                "suspension_front": {"fmu": fake, "mapping": CAR / "mappings" / "suspension_front.toml"},
                "suspension_rear": {"csv": RES / "rear_sweep.csv", "mapping": RES / "mapping_rear.toml"},
            },
        )
    )
    with _no_prefect([]):
        with pytest.raises(InputFileError, match=r"\[options.suspension\] front missing"):
            _run(car, tmp_path / "out")
        bad = CarInputs.from_folder(_csv_car(tmp_path / "car2", {"rear_degree": 2}))
        with pytest.raises(InputFileError, match=r"car\.toml: \[options.suspension\] rear_degree = 2: unknown option"):
            _run(bad, tmp_path / "out")


def test_run_sweep_needs_inputs_section(tmp_path):
    mapping = tmp_path / "m.toml"
    mapping.write_text('[signals]\nz_left = { variable = "zl", unit = "m" }\n')
    spec = SweepSpec(-0.03, 0.03, ramp_points=5)
    with pytest.raises(InputFileError, match=r"m\.toml: \[inputs\] missing"):
        run_sweep(tmp_path / "none.fmu", sweep_cases(spec), mapping)
    mapping.write_text('[inputs]\nz_left = "zl"\nz_right = { variable = "zr", unit = "deg" }\n')
    with pytest.raises(InputFileError, match=r"\[inputs\] z_right: unit 'deg' \(angle\); expected a length"):
        run_sweep(tmp_path / "none.fmu", sweep_cases(spec), mapping)
    mapping.write_text('[inputs]\nz_left = "zl"\nz_right = "zr"\n[signals]\nz_left = "a"\nz_right = "b"\n')
    steered = SweepSpec(-0.03, 0.03, steer_min=-0.01, steer_max=0.01, steer_steps=2, ramp_points=5)
    with pytest.raises(InputFileError, match=r"\[inputs\] steer missing but the sweep holds steer values"):
        run_sweep(tmp_path / "none.fmu", sweep_cases(steered), mapping)
