"""Tests of the sweeps, simple Magic Formula fits and the tyre stage function."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from carparam.errors import FitDidNotConverge, StageError
from carparam.stages.tyre import compute_tyre_parameters
from carparam.tyre import (
    TyreFitOptions,
    fit_axle_curve,
    fit_load_sensitivity,
    fit_simple_magic_formula,
    fit_simple_magic_formula_or_raise,
    inclination_per_side,
    mf52_forces,
    read_tir,
    simple_magic_formula,
    sweep_lateral,
    sweep_longitudinal,
)
from carparam.tyre.plot import plot_tyre_fits

REPO = Path(__file__).resolve().parents[2]
REFERENCE = REPO / "data" / "cars" / "f3-ref" / "tyres"


@pytest.fixture(scope="module")
def front():
    return read_tir(REFERENCE / "front.tir")


@pytest.fixture(scope="module")
def rear():
    return read_tir(REFERENCE / "rear.tir")


@pytest.fixture(scope="module")
def stage(front, rear):
    return compute_tyre_parameters(
        front,
        rear,
        wheel_load_front_n=1500.0,
        wheel_load_rear_n=1900.0,
        camber_front_rad=math.radians(-3.0),
        camber_rear_rad=math.radians(-1.5),
    )


# ---------------------------------------------------------------------------- formula and fit


def test_simple_formula_closed_form():
    # B x = 1, E = 0: F = Fz D sin(C atan 1) = Fz D sin(C pi/4); C = 2 -> Fz D
    assert simple_magic_formula(0.1, 1000.0, 10.0, 2.0, 1.5, 0.0) == pytest.approx(1500.0)
    # E = 1: argument atan(atan(Bx)); Bx = tan(1) -> atan(1) -> sin(C) with C = 1
    assert simple_magic_formula(math.tan(1.0) / 10.0, 1.0, 10.0, 1.0, 1.0, 1.0) == pytest.approx(
        math.sin(math.atan(1.0))
    )


@pytest.mark.parametrize(
    "b, c, d, e, xmax",
    [
        (12.0, 1.6, 1.7, 0.3, 0.3),  # Fx-like
        (15.0, 1.4, -1.75, -0.5, 0.26),  # Fy-like, ISO sign
        (8.0, 1.9, 1.2, 0.95, 0.5),  # E close to its bound (flat top)
        (10.0, 1.65, 1.0, 0.97, 0.4),  # flatter still
    ],
)
def test_fit_recovers_known_factors(b, c, d, e, xmax):
    x = np.linspace(-xmax, xmax, 61)
    fz = 2000.0
    y = simple_magic_formula(x, fz, b, c, d, e)
    res = fit_simple_magic_formula(x, y, fz)
    assert res.success, res.solver_message
    for got, want in zip((res.B, res.C, res.D, res.E), (b, c, d, e)):
        assert got == pytest.approx(want, rel=1e-6, abs=1e-6)
    assert res.rms_error_pct_of_peak < 1e-6
    assert res.iterations > 0 and res.cost >= 0.0
    assert np.array_equal(res.slip, x) and np.array_equal(res.force_n, y)


def test_fit_respects_bounds():
    x = np.linspace(-0.3, 0.3, 41)
    y = simple_magic_formula(x, 1000.0, 10.0, 1.5, 1.6, 0.0) + 30.0 * np.sin(40 * x)  # not MF shaped
    res = fit_simple_magic_formula(x, y, 1000.0)
    assert res.C > 0.0 and res.E <= 1.0 + 1e-9 and res.B > 0.0


def test_fit_not_converged():
    x = np.linspace(-0.3, 0.3, 61)
    y = simple_magic_formula(x, 2000.0, 12.0, 1.6, 1.7, 0.3)
    res = fit_simple_magic_formula(x, y, 2000.0, initial=(3.0, 1.1, 1.0, -2.0), max_iter=1)
    assert res.success is False
    assert "Maximum_Iterations_Exceeded" in res.solver_message
    with pytest.raises(FitDidNotConverge, match="did not converge: IPOPT 'Maximum_Iterations_Exceeded'"):
        fit_simple_magic_formula_or_raise(x, y, 2000.0, initial=(3.0, 1.1, 1.0, -2.0), max_iter=1)
    with pytest.raises(FitDidNotConverge, match="Maximum_Iterations_Exceeded"):
        fit_simple_magic_formula(x, y, 2000.0, initial=(3.0, 1.1, 1.0, -2.0), max_iter=1, raise_on_failure=True)


def test_fit_bad_data():
    with pytest.raises(ValueError, match="fz_n = 0"):
        fit_simple_magic_formula([0.0, 0.1, 0.2, 0.3], [0.0, 1.0, 2.0, 3.0], 0.0)
    with pytest.raises(ValueError, match="zero everywhere"):
        fit_simple_magic_formula(np.linspace(-1, 1, 9), np.zeros(9), 1000.0)


# ---------------------------------------------------------------------------- sweeps


def test_inclination_per_side():
    assert inclination_per_side(-0.05) == (0.05, -0.05)


def test_lateral_sweep_mirrors_right_tyre(front):
    camber = math.radians(-3.0)
    sw = sweep_lateral(front, 1500.0, camber, alpha_range_rad=(-0.2, 0.2), n_points=21, check_limits=False)
    # left tyre (file side): ISO inclination +3 deg
    _, fy_left = mf52_forces(front, 1500.0, 0.0, sw.slip, math.radians(3.0))
    np.testing.assert_allclose(sw.force_left_n, fy_left, rtol=1e-14)
    # right tyre: mirrored file tyre, Fy_R(alpha) = -Fy(-alpha, -gamma_R) with gamma_R = -3 deg
    _, fy_file = mf52_forces(front, 1500.0, 0.0, -sw.slip, math.radians(3.0))
    np.testing.assert_allclose(sw.force_right_n, -fy_file, rtol=1e-14)
    # camber thrusts point inwards and cancel across the axle: the axle curve is odd
    assert sw.offset_left_n < -50.0 and sw.offset_right_n == pytest.approx(-sw.offset_left_n)
    assert sw.even_part_max_n < 1e-9
    np.testing.assert_allclose(sw.force_axle_n, sw.force_odd_n, atol=1e-9)


def test_longitudinal_sweep_reports_dropped_even_part(front):
    sw = sweep_longitudinal(front, 1500.0, math.radians(-2.0), kappa_range=(-0.3, 0.3), n_points=31, check_limits=False)
    fx0, _ = mf52_forces(front, 1500.0, 0.0, 0.0, math.radians(2.0))
    assert sw.offset_axle_n == pytest.approx(float(fx0)) and abs(sw.offset_axle_n) > 1.0
    np.testing.assert_allclose(sw.force_odd_n + sw.force_even_n, sw.force_axle_n, rtol=1e-13)
    np.testing.assert_allclose(sw.force_odd_n, -sw.force_odd_n[::-1], atol=1e-9)
    assert sw.even_part_max_n >= abs(sw.offset_axle_n)


# ---------------------------------------------------------------------------- load sensitivity


def test_load_sensitivity_recovers_mf52_mu(front):
    """Shift-free, symmetric MF5.2 at gamma = 0 is exactly the simple formula: D = mu(Fz)."""
    p = dict(front.params)
    for k in (
        "PHX1",
        "PHX2",
        "PVX1",
        "PVX2",
        "PHY1",
        "PHY2",
        "PHY3",
        "PVY1",
        "PVY2",
        "PVY3",
        "PVY4",
        "PEX4",
        "PEY3",
        "PEY4",
    ):
        p[k] = 0.0
    tyre = dataclasses.replace(front, params=p)
    opt = TyreFitOptions(check_limits=False)
    fz_ref = 1500.0
    fz0 = p["FNOMIN"] * p["LFZO"]
    for ch, pd1, pd2, sign in (("fx", "PDX1", "PDX2", 1.0), ("fy", "PDY1", "PDY2", -1.0)):
        ls = fit_load_sensitivity(tyre, ch, fz_ref, 0.0, options=opt)
        assert ls.all_success
        mu = [sign * (p[pd1] + p[pd2] * (fz - fz0) / fz0) for fz in ls.fz_n]
        np.testing.assert_allclose(ls.d, mu, rtol=1e-6)
        # D = D0 + D1 (Fz - Fz_ref)/Fz_ref with D0 = mu(Fz_ref), D1 = PD*2 Fz_ref / Fz0'
        assert ls.d0 == pytest.approx(sign * (p[pd1] + p[pd2] * (fz_ref - fz0) / fz0), rel=1e-6)
        assert ls.d1 == pytest.approx(sign * p[pd2] * fz_ref / fz0, rel=1e-5)
        assert ls.dd_dfz_per_n == pytest.approx(ls.d1 / fz_ref)
        assert ls.fz_n == pytest.approx(tuple(f * fz_ref for f in (0.6, 0.8, 1.0, 1.2, 1.4)))


# ---------------------------------------------------------------------------- stage


def test_stage_fits_reference_tyres(stage):
    assert stage.detail.all_success and stage.metrics["all_success"]
    for pos in ("front", "rear"):
        for ch in ("fx", "fy"):
            fit = stage.detail.fits[(pos, ch)].fit
            assert fit.rms_error_pct_of_peak < 1.0, (pos, ch)
            assert fit.C > 0 and fit.E <= 1
            # F3 slick: |D| about 1.6-1.8 at these loads, |D| falling with load
            assert 1.6 < abs(fit.D) < 1.85
            assert stage.detail.load_sensitivity[(pos, ch)].d1 * np.sign(fit.D) < 0
    assert stage.parameters["fy_D_front"].value < 0  # ISO-W sign kept
    assert stage.parameters["fx_D_front"].value > 0


def test_stage_parameter_names_and_order(stage):
    names = list(stage.parameters)
    expected = [f"{ch}_{k}_{pos}" for pos in ("front", "rear") for ch in ("fx", "fy") for k in "BCDE"]
    assert [n for n in names if n.split("_")[1] in tuple("BCDE") and n.count("_") == 2] == expected
    for pos in ("front", "rear"):
        for ch in ("fx", "fy"):
            for what in ("rms_error", "max_error", "offset", "even_part_max", "D0", "D1", "dD_dFz"):
                assert f"{ch}_{what}_{pos}" in stage.parameters
    p = stage.parameters["fy_B_front"]
    assert p.unit == "1/rad" and "front" in p.description and isinstance(p.value, float)
    assert (stage.parameters["wheel_load_front"].value, stage.parameters["wheel_load_front"].unit) == (1500.0, "N")
    assert 0.27 < stage.parameters["rolling_radius_rear"].value < 0.2875
    # the .tir's own values as written in rear.tir: VERTICAL_STIFFNESS = 280000, UNLOADED_RADIUS = 0.2875
    assert (stage.parameters["vertical_stiffness_rear"].value, stage.parameters["vertical_stiffness_rear"].unit) == (
        280000.0,
        "N/m",
    )
    assert (stage.parameters["unloaded_radius_rear"].value, stage.parameters["unloaded_radius_rear"].unit) == (
        0.2875,
        "m",
    )


def test_stage_publishes_the_tir_rolling_resistance_moment(stage, front, rear, tmp_path):
    # as written in the reference .tir files: QSY1 = 0.012, QSY3 = QSY4 = 0, LONGVL = 16.7 m/s
    for pos in ("front", "rear"):
        got = {k: stage.parameters[f"rolling_resistance_{k}_{pos}"] for k in ("qsy1", "qsy3", "qsy4")}
        assert [(g.value, g.unit) for g in got.values()] == [(0.012, "1"), (0.0, "1"), (0.0, "1")]
        vref = stage.parameters[f"longitudinal_reference_speed_{pos}"]
        assert (vref.value, vref.unit) == (16.7, "m/s")
    # a .tir without QSY4: nothing published for that axle, and the stage says why
    text = (REFERENCE / "rear.tir").read_text()
    cut = tmp_path / "rear_no_qsy4.tir"
    cut.write_text("\n".join(line for line in text.splitlines() if not line.startswith("QSY4")) + "\n")
    res = compute_tyre_parameters(
        front,
        read_tir(cut),
        wheel_load_front_n=1500.0,
        wheel_load_rear_n=1900.0,
        camber_front_rad=math.radians(-3.0),
        camber_rear_rad=math.radians(-1.5),
    )
    assert "rolling_resistance_qsy1_rear" not in res.parameters and "rolling_resistance_qsy1_front" in res.parameters
    assert any("QSY4 missing" in n for n in res.notes)


def test_stage_bad_wheel_load(front, rear):
    with pytest.raises(StageError, match=r"rear wheel load = 0.0 N; expected > 0"):
        compute_tyre_parameters(
            front, rear, wheel_load_front_n=1500.0, wheel_load_rear_n=0.0, camber_front_rad=0.0, camber_rear_rad=0.0
        )


def test_stage_non_convergence_raises(front, rear):
    with pytest.raises(StageError, match="did not converge"):
        compute_tyre_parameters(
            front,
            rear,
            wheel_load_front_n=1500.0,
            wheel_load_rear_n=1900.0,
            camber_front_rad=0.0,
            camber_rear_rad=0.0,
            options=TyreFitOptions(max_iter=1),
        )


def test_options_validation():
    with pytest.raises(ValueError, match="kappa_range"):
        TyreFitOptions(kappa_range=(0.3, -0.3))
    with pytest.raises(ValueError, match="load_factors"):
        TyreFitOptions(load_factors=(1.0,))


def test_axle_fit_error_against_full_curve(front):
    cf = fit_axle_curve(front, "fx", 1500.0, math.radians(-3.0))
    # the fit follows the odd part; against the full curve the dropped even part shows
    assert cf.rms_error_vs_axle_curve_n > cf.fit.rms_error_n
    assert cf.rms_error_vs_axle_curve_n <= cf.sweep.even_part_max_n + cf.fit.max_error_n


def test_plots_written(stage, tmp_path):
    paths = plot_tyre_fits(stage.detail, tmp_path / "fig")
    assert [p.name for p in paths] == ["tyre_front_fx.png", "tyre_front_fy.png", "tyre_rear_fx.png", "tyre_rear_fy.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_b_load_sensitivity_puts_the_peak_where_mf52_has_it(front):
    """fy_B1: with the reference fit's C and E, B(Fz) = B + B1 dfz peaks at MF5.2's own peak slip.

    The line runs through fits at ``lateral_b_load_factors`` (0.3-3 x Fz, the loads of a cornering
    car's wheels), not only the D line's 0.6-1.4 x Fz.
    """
    from carparam.tyre.fit import peak_abscissa
    from carparam.tyre.mf52 import mf52_forces

    fz_ref, camber = 1425.0, -0.05236
    ls = fit_load_sensitivity(front, "fy", fz_ref, camber)
    narrow = fit_load_sensitivity(
        front, "fy", fz_ref, camber, options=TyreFitOptions(lateral_b_load_factors=(0.6, 1.4))
    )
    ref = ls.fits[2].fit  # the factor-1.0 fit
    assert ls.b1 < 0  # the peak slip grows with load
    assert ls.b1_fz_n == pytest.approx([f * fz_ref for f in (0.3, 0.6, 1.0, 1.5, 2.0, 2.5, 3.0)])
    assert ls.d1 == narrow.d1  # the D line keeps its own loads
    alpha = np.radians(np.linspace(0.0, 25.0, 50001))

    def peak_mf52(fz):  # MF5.2's peak slip angle of the axle curve (left tyre at -camber, right mirrored)
        fy = mf52_forces(front, fz, 0.0, alpha, -camber)[1] - mf52_forces(front, fz, 0.0, -alpha, -camber)[1]
        return alpha[np.argmax(np.abs(fy))]

    def line(res, factor):
        return peak_abscissa(ref.C, ref.E) / (ref.B + res.b1 * (factor - 1.0))

    # the line is not exactly straight (B x_ref / x_peak against load): within 2.5 % over 0.6-2 x Fz ...
    for factor in (0.6, 1.4, 2.0):
        assert line(ls, factor) == pytest.approx(peak_mf52(factor * fz_ref), rel=0.035 if factor == 2.0 else 0.025)
    # ... and 7.5 % at 3 x Fz (a loaded outer front wheel at speed), where the line through the D
    # line's loads alone is off by 14 % and a fixed B by more than 30 %
    at3 = peak_mf52(3.0 * fz_ref)
    assert abs(line(ls, 3.0) / at3 - 1) < 0.075 < 0.12 < abs(line(narrow, 3.0) / at3 - 1)
    assert peak_abscissa(ref.C, ref.E) / ref.B < 0.7 * at3
