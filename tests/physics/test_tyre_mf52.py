"""Tests of the MF5.2 model (carparam.tyre.mf52): identities, hand calculations, limits."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from carparam.tyre import (
    mf52_evaluate,
    mf52_forces,
    mf52_fx0,
    mf52_fy0,
    mf52_gxa,
    mf52_gyk,
    read_tir,
)

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / ".." / "shared" / "tyre-samples"
REFERENCE = REPO / "data" / "cars" / "f3-ref" / "tyres"
MF52_FILES = [
    "MagicFormula52_Parameters.tir",
    "HMMWV_Pac02Tire.tir",
    "UAZBUS_Pac02Tire.tir",
    "mf_185_80R14.tir",
    "pacejka_tir52.tir",
]

SHIFT_KEYS = ("PHX1", "PHX2", "PVX1", "PVX2", "PHY1", "PHY2", "PHY3", "PVY1", "PVY2", "PVY3", "PVY4")
ASYMMETRY_KEYS = ("PEX4", "PEY3", "PEY4")  # drive/brake and left/right curvature asymmetry


def load(name: str):
    if name in ("front.tir", "rear.tir"):
        return read_tir(REFERENCE / name)
    path = SAMPLES / name
    if not path.is_file():
        pytest.skip(f"shared tyre sample {name} not found in ../shared/tyre-samples (shared material absent)")
    return read_tir(path)


def with_params(tyre, **values):
    return dataclasses.replace(tyre, params={**tyre.params, **values})


def without_shifts(tyre):
    return with_params(tyre, **{k: 0.0 for k in SHIFT_KEYS + ASYMMETRY_KEYS})


ALL_FILES = MF52_FILES + ["front.tir", "rear.tir"]


# ---------------------------------------------------------------------------- identities


@pytest.mark.parametrize("name", ALL_FILES)
def test_peak_of_fx0_is_mux_fz(name):
    tyre = without_shifts(load(name))
    p = tyre.params
    fz = p["FNOMIN"]
    fz0p = p["LFZO"] * p["FNOMIN"]
    dfz = (fz - fz0p) / fz0p
    mux = (p["PDX1"] + p["PDX2"] * dfz) * p["LMUX"]  # gamma = 0
    ex = (p["PEX1"] + p["PEX2"] * dfz + p["PEX3"] * dfz**2) * p["LEX"]
    if p["PCX1"] * p["LCX"] <= 1.0 or ex >= 1.0:
        pytest.skip(f"{name}: C <= 1 or E >= 1, the sine never reaches its peak")
    kappa = np.linspace(0.0, 1.0, 200001)
    fx0 = mf52_fx0(tyre, fz, kappa)
    assert fx0.max() == pytest.approx(mux * fz, rel=2e-5)


@pytest.mark.parametrize("name", ALL_FILES)
def test_slopes_at_zero_slip_are_kxk_and_kya(name):
    tyre = without_shifts(load(name))
    p = tyre.params
    for fz in (0.7 * p["FNOMIN"], p["FNOMIN"]):
        fz0p = p["LFZO"] * p["FNOMIN"]
        dfz = (fz - fz0p) / fz0p
        kxk = fz * (p["PKX1"] + p["PKX2"] * dfz) * math.exp(p["PKX3"] * dfz) * p["LKX"]
        kya = p["PKY1"] * fz0p * math.sin(2.0 * math.atan(fz / (p["PKY2"] * fz0p))) * p["LKY"]
        h = 1e-7
        slope_x = (mf52_fx0(tyre, fz, h) - mf52_fx0(tyre, fz, -h)) / (2 * h)
        slope_y = (mf52_fy0(tyre, fz, h) - mf52_fy0(tyre, fz, -h)) / (2 * h)
        assert slope_x == pytest.approx(kxk, rel=1e-5)
        assert slope_y == pytest.approx(kya, rel=1e-5)


@pytest.mark.parametrize("name", ALL_FILES)
def test_fy_odd_in_alpha_without_camber_and_shifts(name):
    tyre = without_shifts(load(name))
    fz = tyre.fnomin_n
    alpha = np.linspace(0.0, 0.3, 31)
    _, fy_pos = mf52_forces(tyre, fz, 0.0, alpha, 0.0)
    _, fy_neg = mf52_forces(tyre, fz, 0.0, -alpha, 0.0)
    np.testing.assert_allclose(fy_pos, -fy_neg, rtol=1e-12, atol=1e-9)
    # and the shifts, as in the file, do break the symmetry (so the test can fail)
    _, raw_pos = mf52_forces(load(name), fz, 0.0, alpha, 0.02)
    _, raw_neg = mf52_forces(load(name), fz, 0.0, -alpha, 0.02)
    assert np.max(np.abs(raw_pos + raw_neg)) > 1.0


@pytest.mark.parametrize("name", ALL_FILES)
def test_weights_are_one_without_the_other_slip(name):
    tyre = load(name)
    fz = np.array([0.5, 1.0, 1.5]) * tyre.fnomin_n
    kappa = np.linspace(-0.3, 0.3, 13)[:, None]
    alpha = np.linspace(-0.2, 0.2, 9)[:, None]
    np.testing.assert_allclose(mf52_gxa(tyre, fz, kappa, 0.0), 1.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(mf52_gyk(tyre, fz, 0.0, alpha), 1.0, rtol=0, atol=1e-14)
    # combined slip reduces the force where the file has a non-zero RBX1
    if tyre.params["RBX1"] != 0.0:
        assert np.all(mf52_gxa(tyre, tyre.fnomin_n, 0.1, 0.15) < 0.999)


def test_broadcasting_matches_pointwise():
    tyre = load("front.tir")
    fz = np.array([1000.0, 1800.0, 2500.0])[:, None]
    kappa = np.array([-0.1, 0.0, 0.05, 0.2])
    fx, fy = mf52_forces(tyre, fz, kappa, 0.05, -0.03)
    assert fx.shape == fy.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            fx1, fy1 = mf52_forces(tyre, float(fz[i, 0]), float(kappa[j]), 0.05, -0.03)
            assert fx[i, j] == pytest.approx(float(fx1), rel=1e-14)
            assert fy[i, j] == pytest.approx(float(fy1), rel=1e-14)


# ---------------------------------------------------------------------------- hand calculation


def test_hand_computed_point_mf52_sample():
    """One combined-slip point of MagicFormula52_Parameters.tir, computed by hand."""
    tyre = load("MagicFormula52_Parameters.tir")
    fz, kappa, alpha, gamma = 6000.0, 0.04, 0.03, 0.02
    # coefficients as written in the file (LFZO and all scaling factors are 1 there)
    fz0 = 9416.6
    dfz = (6000.0 - 9416.6) / 9416.6
    # ---- pure longitudinal
    shx = 8.731e-5 + (-0.0011733) * dfz
    kx = kappa + shx
    cx = 1.3605
    mux = (0.885 + (-0.05653) * dfz) * (1.0 - (-8.768) * gamma**2)
    dx = mux * fz
    ex = (-0.13155 + (-0.475) * dfz + (-1.3126) * dfz**2) * (1.0 - (-1.685) * 1.0)  # sgn(kx) = +1
    kxk = fz * (16.675 + (-0.04552) * dfz) * math.exp(0.4205 * dfz)
    bx = kxk / (cx * dx + 1e-6)
    svx = fz * (0.01913 + 0.02654 * dfz)
    fx0 = dx * math.sin(cx * math.atan(bx * kx - ex * (bx * kx - math.atan(bx * kx)))) + svx
    # ---- pure lateral
    shy = 0.004476 + 0.0025996 * dfz + 0.006973 * gamma
    ay = alpha + shy
    cy = 1.889
    muy = (0.8271 + (-0.2306) * dfz) * (1.0 - (-7.088) * gamma**2)
    dy = muy * fz
    ey = (0.4585 + (-0.21823) * dfz) * (1.0 - (-0.3872 + 3.96 * gamma) * 1.0)  # sgn(ay) = +1
    kya = -29.1 * fz0 * math.sin(2.0 * math.atan(fz / (7.576 * fz0))) * (1.0 - 0.944 * abs(gamma))
    by = kya / (cy * dy + 1e-6)
    svy = fz * ((0.005978 + 0.008146 * dfz) + (-0.4066 + (-0.4417) * dfz) * gamma)
    fy0 = dy * math.sin(cy * math.atan(by * ay - ey * (by * ay - math.atan(by * ay)))) + svy
    # ---- combined: Gxa
    bxa = 9.509 * math.cos(math.atan(-9.51 * kappa))
    cxa = 1.0061
    exa = -1.9815 + (-4.552) * dfz
    shxa = 0.010039

    def w(b, c, e, x):
        return math.cos(c * math.atan(b * x - e * (b * x - math.atan(b * x))))

    gxa = w(bxa, cxa, exa, alpha + shxa) / w(bxa, cxa, exa, shxa)
    # ---- combined: Gyk and SVyk
    byk = 5.042 * math.cos(math.atan(4.858 * (alpha - 0.06116)))
    cyk = 1.0642
    eyk = -0.9207 + (-0.4334) * dfz
    shyk = -9.546e-4 + 3.506e-5 * dfz
    gyk = w(byk, cyk, eyk, kappa + shyk) / w(byk, cyk, eyk, shyk)
    dvyk = muy * fz * (-0.02541 + 0.02259 * dfz + (-0.9322) * gamma) * math.cos(math.atan(21.16 * alpha))
    svyk = dvyk * math.sin(1.9 * math.atan(-15.552 * kappa))
    fx_hand = gxa * fx0
    fy_hand = gyk * fy0 + svyk

    ev = mf52_evaluate(tyre, fz, kappa, alpha, gamma)
    assert float(ev.fx0) == pytest.approx(fx0, rel=1e-12)
    assert float(ev.fy0) == pytest.approx(fy0, rel=1e-12)
    assert float(ev.gxa) == pytest.approx(gxa, rel=1e-12)
    assert float(ev.gyk) == pytest.approx(gyk, rel=1e-12)
    assert float(ev.svyk) == pytest.approx(svyk, rel=1e-12)
    fx, fy = mf52_forces(tyre, fz, kappa, alpha, gamma)
    assert float(fx) == pytest.approx(fx_hand, rel=1e-12)
    assert float(fy) == pytest.approx(fy_hand, rel=1e-12)
    # sanity of the magnitudes: a driven, cornering truck-size tyre
    assert 2000.0 < fx_hand < 6000.0 and -4000.0 < fy_hand < -500.0


def test_hand_computed_lfzo_scaling():
    """LFZO enters dfz and both places of Kya (HMMWV file, LFZO = 0.5809)."""
    tyre = load("HMMWV_Pac02Tire.tir")
    p = tyre.params
    fz = 20000.0
    fz0p = 0.580904846 * 35000.0  # Fz0' = LFZO * FNOMIN
    kya_hand = p["PKY1"] * fz0p * math.sin(2.0 * math.atan(fz / (p["PKY2"] * fz0p)))
    h = 1e-7
    t0 = without_shifts(tyre)
    slope = (mf52_fy0(t0, fz, h) - mf52_fy0(t0, fz, -h)) / (2 * h)
    assert slope == pytest.approx(kya_hand, rel=1e-5)
    # forgetting LFZO would give a visibly different stiffness
    kya_wrong = p["PKY1"] * 35000.0 * math.sin(2.0 * math.atan(fz / (p["PKY2"] * 35000.0)))
    assert abs(kya_wrong / kya_hand - 1.0) > 0.05


# ---------------------------------------------------------------------------- limits mode


def test_limits_saturate_fz_and_slips():
    tyre = load("pacejka_tir52.tir")  # ALPMAX 0.2, KPUMAX 0.5, FZMAX 10000, CAMMAX 0.1
    fx_a, fy_a = mf52_forces(tyre, 15000.0, 0.8, 0.35, 0.3, check_limits=True)
    fx_b, fy_b = mf52_forces(tyre, 10000.0, 0.5, 0.2, 0.1, check_limits=True)
    assert float(fx_a) == float(fx_b) and float(fy_a) == float(fy_b)
    fx_raw, fy_raw = mf52_forces(tyre, 15000.0, 0.8, 0.35, 0.3, check_limits=False)
    assert float(fx_raw) != float(fx_b) and float(fy_raw) != float(fy_b)
    # Fz below FZMIN is not raised for forces; negative Fz gives zero force
    fx_low, _ = mf52_forces(tyre, 500.0, 0.1, 0.0, 0.0, check_limits=True)
    assert float(fx_low) == pytest.approx(float(mf52_forces(tyre, 500.0, 0.1, 0.0, 0.0)[0]))
    fx_neg, fy_neg = mf52_forces(tyre, -200.0, 0.1, 0.1, 0.0, check_limits=True)
    assert float(fx_neg) == 0.0 and float(fy_neg) == 0.0


def test_limits_clip_e_factors():
    tyre = load("UAZBUS_Pac02Tire.tir")  # REX1 = 1.644 > 1
    p = tyre.params
    fz = 3000.0
    dfz = (fz - p["LFZO"] * p["FNOMIN"]) / (p["LFZO"] * p["FNOMIN"])
    exa = p["REX1"] + p["REX2"] * dfz
    assert exa > 1.0
    clipped = with_params(tyre, REX1=1.0, REX2=0.0)  # Exa = 1 exactly
    g_lim = mf52_gxa(tyre, fz, 0.05, 0.1, check_limits=True)
    g_raw = mf52_gxa(tyre, fz, 0.05, 0.1, check_limits=False)
    assert float(g_lim) == pytest.approx(float(mf52_gxa(clipped, fz, 0.05, 0.1)), rel=1e-14)
    assert abs(float(g_raw) - float(g_lim)) > 1e-3


def test_low_speed_reductions():
    tyre = load("front.tir")  # VXLOW = 1 m/s
    fz = 1800.0
    # standing still: kappa, alpha and every shift scaled to zero
    fx, fy = mf52_forces(tyre, fz, 0.1, 0.1, 0.05, vx=0.0, check_limits=True)
    assert float(fx) == 0.0 and float(fy) == 0.0
    # above VXLOW the speed changes nothing
    np.testing.assert_array_equal(
        mf52_forces(tyre, fz, 0.1, 0.1, 0.05, vx=20.0, check_limits=True),
        mf52_forces(tyre, fz, 0.1, 0.1, 0.05, check_limits=True),
    )
    # half VXLOW: kappa halves (alpha = 0; shifts scaled by the cosine ramp = 0.5)
    p = tyre.params
    t0 = with_params(tyre, PHX1=0.0, PHX2=0.0, PVX1=0.0, PVX2=0.0)
    assert float(mf52_fx0(t0, fz, 0.1, vx=0.5, check_limits=True)) == pytest.approx(
        float(mf52_fx0(t0, fz, 0.05)), rel=1e-12
    )
    assert p["VXLOW"] == 1.0
    with pytest.raises(ValueError, match="vx < 0"):
        mf52_forces(tyre, fz, 0.1, 0.0, 0.0, vx=-1.0, check_limits=True)


def test_epsilon_guard_at_zero_and_negative_load():
    tyre = without_shifts(load("front.tir"))
    fx, fy = mf52_forces(tyre, np.array([0.0, -100.0]), 0.05, 0.05, 0.0)
    assert np.all(np.isfinite(fx)) and np.all(np.isfinite(fy))
    assert fx[0] == 0.0 and fy[0] == 0.0
    # tiny negative load: eps * sgn(D) keeps B's sign, so the slope keeps the sign of Kxk (< 0);
    # a plain "+ eps" would flip it
    fz = -1e-7  # |C D| = 3e-7 < eps
    h = 1e-4
    slope = (mf52_fx0(tyre, fz, h) - mf52_fx0(tyre, fz, -h)) / (2 * h)
    assert slope < 0.0
