"""The driven tyre's drive limit under a slip cap and side force (MF5.2 combined slip), written out by
hand from the equations doc, and the model's use of it."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq
from synthetic_car import synthetic_doc, synthetic_parameters

from carparam.errors import StageError
from carparam.model import DoubleTrackModel, ModelOptions
from carparam.tyre import mf52_forces, read_tir
from carparam.tyre.combined import drive_limit_table

REAR_TIR = Path(__file__).resolve().parents[2] / "data" / "cars" / "gt-ref" / "tyres" / "rear.tir"
ZEROED = (
    # shifts and asymmetries: the pure curves pass through the origin, odd in the slip
    ("PHX1", "PHX2", "PVX1", "PVX2", "PHY1", "PHY2", "PHY3", "PVY1", "PVY2", "PVY3", "PVY4")
    + ("PEX4", "PEY3", "PEY4")
    # Gyk = 1, SVyk = 0: the side force is the pure one at any slip ratio
    + ("RBY1", "RVY1", "RVY2", "RVY3")
    # Gxa = cos(RCX1 atan(RBX1 alpha)) / 1: independent of kappa and load
    + ("RBX2", "REX1", "REX2", "RHX1")
)


def _plain_tyre():
    tyre = read_tir(REAR_TIR)
    return dataclasses.replace(tyre, params={**tyre.params, **{k: 0.0 for k in ZEROED}})


def _mf_shape(b, c, e, x):
    bx = b * x
    return math.sin(c * math.atan(bx - e * (bx - math.atan(bx))))


def test_drive_limit_is_the_capped_pure_force_times_gxa_at_the_slip_angle_of_the_side_force():
    """At Fz = FNOMIN (dfz = 0), camber 0: Fx0 / Fx0_peak = sin(Cx atan(Bx k - Ex (Bx k - atan Bx k)))
    with Bx = PKX1 / (PCX1 PDX1), Ex = PEX1; the side force's share u = shape_y(alpha_u) with By =
    PKY1 sin(2 atan(1 / PKY2)) / (PCY1 PDY1), Ey = PEY1; the drive force grows with kappa up to the
    cap and Gxa falls with alpha, so the limit is Fx0(cap) Gxa(alpha_u) (scale factors of this file 1)."""
    tyre = _plain_tyre()
    p = tyre.params
    assert all(p[k] == 1.0 for k in ("LFZO", "LCX", "LMUX", "LKX", "LCY", "LMUY", "LKY", "LXAL", "LEX", "LEY"))
    fz = p["FNOMIN"]
    bx = p["PKX1"] / (p["PCX1"] * p["PDX1"])
    by = p["PKY1"] * math.sin(2.0 * math.atan(1.0 / p["PKY2"])) / (p["PCY1"] * p["PDY1"])
    assert p["PCX1"] > 1.0 and p["PCY1"] > 1.0  # the pure curves peak at sin = 1
    caps, usages = (0.04, 0.08, 0.12), (0.0, 0.5, 0.8, 0.95)
    table = drive_limit_table(tyre, fz, 0.0, kappa_caps=caps, usages=usages, n_kappa=81, n_alpha=6001)
    alpha_peak = brentq(
        lambda a: math.cos(p["PCY1"] * math.atan(by * a - p["PEY1"] * (by * a - math.atan(by * a)))), 1e-4, 0.3
    )
    for i, cap in enumerate(caps):
        fx0 = _mf_shape(bx, p["PCX1"], p["PEX1"], cap)
        for j, u in enumerate(usages):
            alpha_u = (
                brentq(lambda a, u=u: abs(_mf_shape(by, p["PCY1"], p["PEY1"], a)) - u, 0.0, alpha_peak) if u else 0.0
            )
            gxa = math.cos(p["RCX1"] * math.atan(p["RBX1"] * alpha_u))
            # the alpha grid's step 5e-5 rad moves Gxa by at most RCX1 RBX1 5e-5 of it
            assert_allclose(table[i, j], fx0 * gxa, rtol=p["RCX1"] * p["RBX1"] * 5e-5 + 1e-6)
    # the .tir itself (Gyk < 1): at the cap the largest side force is below the pure peak, and beyond
    # it the drive is held at that point's, less than the ellipse leaves
    tir = read_tir(REAR_TIR)
    alpha = np.linspace(0.0, 0.3, 3001)
    fy_cap = np.abs(mf52_forces(tir, fz, 0.08, alpha, 0.0)[1] - mf52_forces(tir, fz, 0.08, -alpha, 0.0)[1]) / 2
    u_max = float(np.max(fy_cap) / np.max(np.abs(mf52_forces(tir, fz, 0.0, alpha, 0.0)[1])))
    assert u_max < 0.9
    full = drive_limit_table(tir, fz, 0.0, kappa_caps=(0.08,), usages=(0.0, 0.9))
    assert full[0, 1] / full[0, 0] < math.sqrt(1.0 - 0.9**2)


def _doc_with_table(share):
    doc = synthetic_doc(mu=1.5)
    doc["stages"]["tyre"]["drive_limit_slip_cap_rear"] = {"value": [0.04, 0.08, 0.12], "unit": "1"}
    doc["stages"]["tyre"]["drive_limit_lateral_usage_rear"] = {"value": [0.0, 0.5, 1.0], "unit": "1"}
    doc["stages"]["tyre"]["drive_limit_share_rear"] = {"value": share, "unit": "1"}
    return doc


SHARE = [0.6, 0.4, 0.0, 0.8, 0.4, 0.0, 0.9, 0.3, 0.0]


def test_the_model_caps_the_drive_by_the_table_in_place_of_the_ellipse():
    """Cap 0.06 between rows 0.04 and 0.08: T(0.06, 0) = 0.7, T(0.06, 0.25) = (0.6 + 0.4) / 2 / 2 +
    (0.8 + 0.4) / 2 / 2 = 0.55; the share is the simple curve's at the cap times 0.55 / 0.7."""
    m = DoubleTrackModel(synthetic_parameters(_doc_with_table(SHARE)), ModelOptions(drive_slip_limit=0.06))
    fz = m.params.tyre_rear.reference_load_n
    frac = float(m.drive_grip_fraction_at(fz))
    assert_allclose(m.capped_drive_share(fz, 0.25, 30.0), frac * 0.55 / 0.7, rtol=1e-12)
    assert_allclose(m.capped_drive_share(fz, 0.0, 30.0), frac, rtol=1e-12)
    ellipse = m.with_options(combined_drive_limit=False)
    assert ellipse.capped_drive_share(fz, 0.25, 30.0) is None
    assert m.with_options(drive_slip_limit=None).capped_drive_share(fz, 0.25, 30.0) is None
    # a cap beyond the peak slip: the ellipse
    beyond = m.with_options(drive_slip_limit=0.9)
    assert_allclose(beyond.capped_drive_share(fz, 0.6, 30.0), 0.8, rtol=1e-12)
    # in the state: a driven corner at the slip cap is held to less drive than with the ellipse
    v, ay = 25.0, 8.0
    ax = np.linspace(0.0, 6.0, 121)
    u_table = m.state(v, ax, ay).grip_usage
    u_ellipse = ellipse.state(v, ax, ay).grip_usage
    assert np.all(u_table >= u_ellipse - 1e-12) and np.any(u_table > u_ellipse + 1e-3)


def test_a_partial_or_malformed_drive_limit_table_is_an_error():
    doc = _doc_with_table(SHARE)
    del doc["stages"]["tyre"]["drive_limit_share_rear"]
    with pytest.raises(StageError, match="drive_limit_slip_cap_rear.*but not drive_limit_share_rear"):
        synthetic_parameters(doc)
    with pytest.raises(StageError, match="9 shares|8 shares"):
        synthetic_parameters(_doc_with_table(SHARE[:8]))
    assert any("drive_limit_share_rear" in a for a in synthetic_parameters(synthetic_doc(mu=1.5)).assumptions)
