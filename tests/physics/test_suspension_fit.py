"""MR fits: known polynomials recovered, the CSV route, the stage function, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from carparam.errors import InputFileError, StageError
from carparam.suspension import (
    compute_suspension_parameters,
    fit_polynomial,
    plot_suspension_fits,
    polynomial_basis,
    read_suspension_csv,
)

RES = Path(__file__).resolve().parents[1] / "resources" / "suspension"

# the polynomials the resource CSVs were written from (SI: m, rad)
CORNER_DAMPER = [1.0, -2.0, 30.0, 150.0]
TORSION = [0.09, -0.03, -5.0, 4.0]
HEAVE_SPRING = [1.0, -0.3, 0.05, 10.0, 0.2, 0.4, 40.0, 1.0, 0.3, 0.1]
HEAVE_DAMPER_REAR = [1.03, 2.6, 19.0, 200.0]
ARB_FRONT = [0.089, -0.001, -0.48, 0.01, 0.5, 0.2, 0.03, 3.0, 0.05, 0.02]
ARB_REAR = [0.089, -0.001, -0.48, 0.5, 0.2, 3.0]


def test_basis_order_is_the_thesis_order():
    names = fit_polynomial(
        "t", {"z_avg": np.linspace(-1, 1, 30), "steer": np.tile([-1, -0.3, 0.3, 1], 8)[:30]}, np.ones(30), 3
    ).basis
    assert names == [
        "1",
        "z_avg",
        "steer",
        "z_avg^2",
        "z_avg*steer",
        "steer^2",
        "z_avg^3",
        "z_avg^2*steer",
        "z_avg*steer^2",
        "steer^3",
    ]
    assert len(polynomial_basis(("dz", "z_avg", "steer"), 2)) == 10


def test_fit_recovers_known_cubic_exactly():
    z = np.linspace(-0.03, 0.03, 25)
    y = np.polyval(CORNER_DAMPER[::-1], z)
    fit = fit_polynomial("c", {"z": z}, y, 3)
    assert_allclose(fit.coefficients, CORNER_DAMPER, rtol=1e-8)
    assert fit.r2 == pytest.approx(1.0) and fit.max_residual < 1e-12
    assert fit.range == {"z": (-0.03, 0.03)}
    assert_allclose(fit.evaluate(z=0.01), np.polyval(CORNER_DAMPER[::-1], 0.01))


def test_fit_statistics_on_known_noise():
    rng = np.random.default_rng(1)
    z = np.linspace(-0.03, 0.03, 2001)
    noise = rng.choice([-1e-3, 1e-3], size=z.size)
    fit = fit_polynomial("c", {"z": z}, np.polyval(CORNER_DAMPER[::-1], z) + noise, 3)
    assert fit.rms == pytest.approx(1e-3, rel=0.01)  # +-1e-3 noise: RMS 1e-3
    assert fit.max_residual == pytest.approx(1e-3, rel=0.15)  # noise plus the fit's own error


@pytest.fixture(scope="module")
def csv_result():
    return compute_suspension_parameters(
        read_suspension_csv(RES / "front_sweep.csv", RES / "mapping.toml"),
        read_suspension_csv(RES / "rear_sweep.csv", RES / "mapping_rear.toml"),
    )


def test_stage_from_csv_recovers_known_polynomials(csv_result):
    p = csv_result.parameters
    assert set(p) == {
        f"{e}_{a}"
        for a in ("front", "rear")
        for e in ("corner_damper", "torsion_bar", "heave_spring", "heave_damper", "arb")
    }
    assert_allclose(p["corner_damper_front"]["value"], CORNER_DAMPER, rtol=1e-7, atol=1e-9)
    assert p["corner_damper_front"]["basis"] == ["1", "z", "z^2", "z^3"]
    assert_allclose(p["torsion_bar_front"]["value"], TORSION, rtol=1e-6)  # mm/deg -> m/rad
    assert p["torsion_bar_front"]["unit"] == "m/rad"
    assert_allclose(p["heave_spring_front"]["value"], HEAVE_SPRING, rtol=1e-6, atol=1e-9)  # deg -> rad
    assert_allclose(p["arb_front"]["value"], ARB_FRONT, rtol=1e-6, atol=1e-9)
    assert p["arb_front"]["basis"][:4] == ["1", "dz", "z_avg", "steer"]
    assert_allclose(p["heave_damper_rear"]["value"], HEAVE_DAMPER_REAR, rtol=1e-7)
    assert_allclose(p["arb_rear"]["value"], ARB_REAR, rtol=1e-6, atol=1e-9)
    assert p["heave_spring_front"]["range"]["steer"] == pytest.approx([-math.radians(10), math.radians(10)])
    assert p["corner_damper_rear"]["range"]["z"] == pytest.approx([-0.03, 0.03])
    for v in p.values():
        assert v["r2"] == pytest.approx(1.0, abs=1e-9) and v["rms"] < 1e-9


def test_stage_from_fmu_style_table_with_column_mapping():
    # a table named like a user's FMU outputs, mapped {semantic: column}
    df = read_suspension_csv(RES / "rear_sweep.csv", RES / "mapping_rear.toml")
    renamed = df.rename(columns={"z_left": "wtL", "z_right": "wtR", "mr_corner_damper": "mrD"})
    cols = {"z_left": "wtL", "z_right": "wtR", "mr_corner_damper": "mrD"}
    front = read_suspension_csv(RES / "front_sweep.csv", RES / "mapping.toml")
    res = compute_suspension_parameters(front, renamed, options={"columns": {"rear": cols}, "steer_unit": "rad"})
    assert_allclose(res.parameters["corner_damper_rear"]["value"], CORNER_DAMPER, rtol=1e-7)


def test_plots_written(csv_result, tmp_path):
    paths = plot_suspension_fits(csv_result, tmp_path)
    assert len(paths) == 10 and all(p.stat().st_size > 5000 for p in paths)


# --- bad input ------------------------------------------------------------------------
def _mapping():
    import tomllib

    return tomllib.loads((RES / "mapping.toml").read_text())["columns"]


def test_csv_missing_column(tmp_path):
    df = pd.read_csv(RES / "front_sweep.csv").drop(columns=["MR_ARB [mm/deg]"])
    path = tmp_path / "front.csv"
    df.to_csv(path, index=False)
    with pytest.raises(InputFileError, match=r"front\.csv:1: column 'MR_ARB' \(for mr_arb\) missing"):
        read_suspension_csv(path, _mapping())


def test_csv_wrong_unit(tmp_path):
    m = _mapping()
    m["z_left"] = {"column": "wheelTravel_L", "unit": "m"}
    with pytest.raises(
        InputFileError,
        match=r"front_sweep\.csv:1: column 'wheelTravel_L' \(for z_left\): "
        r"unit 'mm' seen; expected 'm'",
    ):
        read_suspension_csv(RES / "front_sweep.csv", m)
    m["z_left"] = {"column": "wheelTravel_L", "unit": "deg"}
    with pytest.raises(InputFileError, match=r"z_left: unit 'deg' is an angle; expected a length"):
        read_suspension_csv(RES / "front_sweep.csv", m)


def test_too_few_rows():
    df = read_suspension_csv(RES / "rear_sweep.csv", RES / "mapping_rear.toml")
    few = df[(df["z_right"] == 0.0) & (df["z_left"] < -0.015)]  # 3 corner rows: -30, -25, -20 mm
    with pytest.raises(StageError, match=r"corner_damper_rear: 3 rows; expected at least 4 .*opposite-wheel"):
        compute_suspension_parameters(read_suspension_csv(RES / "front_sweep.csv", RES / "mapping.toml"), few)


def test_too_few_distinct_steer_values():
    front = read_suspension_csv(RES / "front_sweep.csv", RES / "mapping.toml")
    two = front[front["steer"].abs() > math.radians(6)]  # steer only +-10 deg
    two = pd.concat([two, front[front["steer"] == 0.0]])  # and 0: 3 values for a cubic
    rear = read_suspension_csv(RES / "rear_sweep.csv", RES / "mapping_rear.toml")
    with pytest.raises(StageError, match=r"heave_spring_front: the rows do not determine"):
        compute_suspension_parameters(two, rear)


def test_element_recipes_cover_every_mr_column_once():
    from carparam.suspension import ELEMENTS, SEMANTIC_COLUMNS

    mr_columns = sorted(c for c in SEMANTIC_COLUMNS if c.startswith("mr_"))
    assert sorted(e.mr_column for e in ELEMENTS) == mr_columns
    assert len({e.name for e in ELEMENTS}) == len(ELEMENTS)


def test_recipe_rows_and_variables_at_an_unsteered_axle():
    # rear ARB only: full quadratic in (dz, z_avg) over rows with |dz| >= arb_min_dz_m (1 mm)
    from carparam.suspension import fit_axle

    z = np.linspace(-0.03, 0.03, 13)  # 5 mm steps
    zl, zr = (a.ravel() for a in np.meshgrid(z, z))
    dz, za = zl - zr, 0.5 * (zl + zr)
    coef = [0.09, -0.002, -0.5, 0.4, 0.2, 3.0]  # 1, dz, z_avg, dz^2, dz*z_avg, z_avg^2
    mr = coef[0] + coef[1] * dz + coef[2] * za + coef[3] * dz**2 + coef[4] * dz * za + coef[5] * za**2
    fits = fit_axle(pd.DataFrame({"z_left": zl, "z_right": zr, "mr_arb": mr}), "rear", steer=False)
    assert list(fits) == ["arb_rear"]
    fit = fits["arb_rear"]
    assert fit.variables == ("dz", "z_avg")
    assert fit.n_rows == 13 * 13 - 13  # every row off the diagonal zl == zr
    assert_allclose(fit.coefficients, coef, rtol=1e-9, atol=1e-12)
