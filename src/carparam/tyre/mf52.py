"""MF-Tyre 5.2 / PAC2002 steady-state tyre forces Fx, Fy (vectorised numpy).

Equations as in ``../shared/reference/MF52_EQUATIONS.md`` (after Pacejka 2012 sec. 4.3.2 and
MFeval 4.3.1): no turn slip, no pressure terms, LMUV = 0, ISO-W signs exactly as the
coefficients of the .tir file are written (PKY1 < 0 gives Fy < 0 for alpha > 0; kappa > 0 is
driving). The camber inputs of the pure-slip equations are ``gamma_x = gamma * LGAX`` and
``gamma_y = gamma * LGAY`` (MF5.2). TYRESIDE is not applied: a vehicle model mirrors a tyre of
the other side itself (see :mod:`carparam.tyre.fit`).

Conventions
-----------
* Fz0' = LFZO * FNOMIN in dfz and in the cornering stiffness (prefactor PKY1 * Fz0' and the
  PKY2 * Fz0' term).
* The B factors use ``eps * sgn(D)`` with ``eps = 1e-6`` and ``sgn(0) = 1``; so do the
  ``sgn(kappa_x)`` of Ex and ``sgn(alpha_y)`` of Ey.
* Inputs broadcast against each other; no Python loop per point.

Limits mode (``check_limits=True``), as MF-Tyre / MFeval with its limit checks:

1. If ``vx`` is given and ``vx <= VXLOW`` (low speed): kappa is scaled by ``vx / VXLOW``; the
   shifts SHx, SVx, SHy, SVy and SVyk are scaled by the smooth ramp
   ``1 - 0.5 * (1 + cos(pi * vx / VXLOW))``; alpha is scaled by ``(vx + |vx tan alpha|) / VXLOW``
   where that sum is below VXLOW.
2. Inputs are saturated: alpha to [ALPMIN, ALPMAX], kappa to [KPUMIN, KPUMAX], gamma to
   [CAMMIN, CAMMAX], Fz to [0, FZMAX] (negative Fz gives 0 force; Fz < FZMIN is *not* raised,
   as in MFeval for forces).
3. The curvature factors Ex, Ey, Exa, Eyk are clipped to <= 1.

Raw mode (``check_limits=False``, the default): the equations as written, nothing saturated or
clipped, ``vx`` ignored.

References
----------
H. B. Pacejka, *Tire and Vehicle Dynamics*, 3rd ed., 2012, ISBN 978-0-08-097016-5,
eqs (4.E1)-(4.E67). MFeval 4.3.1 (M. Gonzalez, BSD-3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carparam.tyre.tir import TyreProperties

__all__ = [
    "EPSILON",
    "Mf52Evaluation",
    "mf52_forces",
    "mf52_evaluate",
    "mf52_fx0",
    "mf52_fy0",
    "mf52_gxa",
    "mf52_gyk",
    "mf52_svyk",
    "mf52_slip_stiffness",
    "mf52_friction",
]

#: Small factor of the B-factor guards (MFeval's epsilon, Pacejka eq. 4.E6a).
EPSILON = 1e-6


def _sgn(x):
    """Sign with sgn(0) = 1 (MFeval)."""
    return np.where(x >= 0.0, 1.0, -1.0)


def _mf(b, c, d, e, x):
    """D sin(C atan(Bx - E(Bx - atan Bx)))."""
    bx = b * x
    return d * np.sin(c * np.arctan(bx - e * (bx - np.arctan(bx))))


def _weight(b, c, e, x):
    """cos(C atan(Bx - E(Bx - atan Bx)))."""
    bx = b * x
    return np.cos(c * np.arctan(bx - e * (bx - np.arctan(bx))))


@dataclass(frozen=True, eq=False)
class _Inputs:
    fz: np.ndarray
    kappa: np.ndarray
    alpha: np.ndarray
    gamma: np.ndarray
    dfz: np.ndarray
    fz0p: float
    smooth: np.ndarray | float  # low-speed reduction of the shifts (1 = none)
    clip_e: bool


def _prepare(tyre: TyreProperties, fz, kappa, alpha, gamma, vx, check_limits) -> _Inputs:
    p = tyre.params
    fz, kappa, alpha, gamma = np.broadcast_arrays(
        np.asarray(fz, dtype=float),
        np.asarray(kappa, dtype=float),
        np.asarray(alpha, dtype=float),
        np.asarray(gamma, dtype=float),
    )
    smooth: np.ndarray | float = 1.0
    if check_limits:
        if vx is not None:
            vx = np.asarray(vx, dtype=float)
            if np.any(vx < 0.0):
                raise ValueError("vx < 0 m/s (running backwards) is not modelled; expected vx >= 0")
            vxlow = p["VXLOW"]
            low = vx <= vxlow
            ratio = vx / vxlow
            kappa = np.where(low, kappa * ratio, kappa)
            smooth = np.where(low, 1.0 - 0.5 * (1.0 + np.cos(np.pi * ratio)), 1.0)
            speed_sum = np.abs(vx) + np.abs(np.tan(alpha) * vx)
            alpha = np.where(speed_sum < vxlow, alpha * speed_sum / vxlow, alpha)
        alpha = np.clip(alpha, p["ALPMIN"], p["ALPMAX"])
        kappa = np.clip(kappa, p["KPUMIN"], p["KPUMAX"])
        gamma = np.clip(gamma, p["CAMMIN"], p["CAMMAX"])
        fz = np.clip(fz, 0.0, p["FZMAX"])
    fz0p = p["LFZO"] * p["FNOMIN"]
    dfz = (fz - fz0p) / fz0p
    return _Inputs(fz, kappa, alpha, gamma, dfz, fz0p, smooth, bool(check_limits))


# ------------------------------------------------------------------------------ pure slip


def _fx0(p, inp: _Inputs):
    fz, dfz = inp.fz, inp.dfz
    gx = inp.gamma * p["LGAX"]
    shx = (p["PHX1"] + p["PHX2"] * dfz) * p["LHX"] * inp.smooth
    kx = inp.kappa + shx
    cx = p["PCX1"] * p["LCX"]
    mux = (p["PDX1"] + p["PDX2"] * dfz) * (1.0 - p["PDX3"] * gx**2) * p["LMUX"]
    dx = mux * fz
    ex = (p["PEX1"] + p["PEX2"] * dfz + p["PEX3"] * dfz**2) * (1.0 - p["PEX4"] * _sgn(kx)) * p["LEX"]
    if inp.clip_e:
        ex = np.minimum(ex, 1.0)
    kxk = fz * (p["PKX1"] + p["PKX2"] * dfz) * np.exp(p["PKX3"] * dfz) * p["LKX"]
    bx = kxk / (cx * dx + EPSILON * _sgn(dx))
    svx = fz * (p["PVX1"] + p["PVX2"] * dfz) * p["LVX"] * p["LMUX"] * inp.smooth
    return _mf(bx, cx, dx, ex, kx) + svx, mux, kxk


def _fy0(p, inp: _Inputs):
    fz, dfz, fz0p = inp.fz, inp.dfz, inp.fz0p
    gy = inp.gamma * p["LGAY"]
    shy = ((p["PHY1"] + p["PHY2"] * dfz) * p["LHY"] + p["PHY3"] * gy) * inp.smooth
    ay = inp.alpha + shy
    cy = p["PCY1"] * p["LCY"]
    muy = (p["PDY1"] + p["PDY2"] * dfz) * (1.0 - p["PDY3"] * gy**2) * p["LMUY"]
    dy = muy * fz
    ey = (p["PEY1"] + p["PEY2"] * dfz) * (1.0 - (p["PEY3"] + p["PEY4"] * gy) * _sgn(ay)) * p["LEY"]
    if inp.clip_e:
        ey = np.minimum(ey, 1.0)
    kya = (
        p["PKY1"] * fz0p * np.sin(2.0 * np.arctan(fz / (p["PKY2"] * fz0p))) * (1.0 - p["PKY3"] * np.abs(gy)) * p["LKY"]
    )
    by = kya / (cy * dy + EPSILON * _sgn(dy))
    svy = fz * ((p["PVY1"] + p["PVY2"] * dfz) * p["LVY"] + (p["PVY3"] + p["PVY4"] * dfz) * gy) * p["LMUY"] * inp.smooth
    return _mf(by, cy, dy, ey, ay) + svy, muy, kya


# ------------------------------------------------------------------------------ combined slip


def _gxa(p, inp: _Inputs):
    bxa = p["RBX1"] * np.cos(np.arctan(p["RBX2"] * inp.kappa)) * p["LXAL"]
    cxa = p["RCX1"]
    exa = p["REX1"] + p["REX2"] * inp.dfz
    if inp.clip_e:
        exa = np.minimum(exa, 1.0)
    shxa = p["RHX1"]
    return _weight(bxa, cxa, exa, inp.alpha + shxa) / _weight(bxa, cxa, exa, shxa)


def _gyk(p, inp: _Inputs):
    byk = p["RBY1"] * np.cos(np.arctan(p["RBY2"] * (inp.alpha - p["RBY3"]))) * p["LYKA"]
    cyk = p["RCY1"]
    eyk = p["REY1"] + p["REY2"] * inp.dfz
    if inp.clip_e:
        eyk = np.minimum(eyk, 1.0)
    shyk = p["RHY1"] + p["RHY2"] * inp.dfz
    return _weight(byk, cyk, eyk, inp.kappa + shyk) / _weight(byk, cyk, eyk, shyk)


def _svyk(p, inp: _Inputs, muy):
    dvyk = (
        muy
        * inp.fz
        * (p["RVY1"] + p["RVY2"] * inp.dfz + p["RVY3"] * inp.gamma)
        * np.cos(np.arctan(p["RVY4"] * inp.alpha))
    )
    return dvyk * np.sin(p["RVY5"] * np.arctan(p["RVY6"] * inp.kappa)) * p["LVYKA"] * inp.smooth


# ------------------------------------------------------------------------------ public API

_PARAMS_DOC = """
    tyre : TyreProperties
        Tyre read by :func:`carparam.tyre.read_tir`.
    fz : float or array_like
        Vertical wheel load [N].
    kappa : float or array_like
        Longitudinal slip [-] (ISO: > 0 driving).
    alpha : float or array_like
        Slip angle [rad] (ISO-W).
    gamma : float or array_like
        Inclination angle [rad] (ISO-W, of this tyre).
    vx : float or array_like, optional
        Longitudinal speed of the wheel centre [m/s], >= 0; only used with
        ``check_limits=True`` for the low-speed reductions. None: no low-speed reduction.
    check_limits : bool, optional
        True: saturate inputs and clip E factors as MF-Tyre/MFeval (see module docstring).
        False (default): raw equations."""


@dataclass(frozen=True, eq=False)
class Mf52Evaluation:
    """Every intermediate of one MF5.2 evaluation (arrays broadcast to the inputs).

    Attributes
    ----------
    fx, fy : numpy.ndarray
        Combined-slip forces [N].
    fx0, fy0 : numpy.ndarray
        Pure-slip forces [N].
    gxa, gyk : numpy.ndarray
        Combined-slip weighting functions [-].
    svyk : numpy.ndarray
        Kappa-induced side force [N].
    mux, muy : numpy.ndarray
        Peak friction coefficients [-].
    kxk : numpy.ndarray
        Longitudinal slip stiffness dFx0/dkappa at kappa_x = 0 [N].
    kya : numpy.ndarray
        Cornering stiffness dFy0/dalpha at alpha_y = 0 [N/rad].
    """

    fx: np.ndarray
    fy: np.ndarray
    fx0: np.ndarray
    fy0: np.ndarray
    gxa: np.ndarray
    gyk: np.ndarray
    svyk: np.ndarray
    mux: np.ndarray
    muy: np.ndarray
    kxk: np.ndarray
    kya: np.ndarray


def mf52_evaluate(tyre: TyreProperties, fz, kappa, alpha, gamma, vx=None, check_limits: bool = False) -> Mf52Evaluation:
    """Evaluate MF5.2 and return every intermediate.

    Parameters
    ----------{params}

    Returns
    -------
    Mf52Evaluation
        Forces and intermediates.
    """
    p = tyre.params
    inp = _prepare(tyre, fz, kappa, alpha, gamma, vx, check_limits)
    fx0, mux, kxk = _fx0(p, inp)
    fy0, muy, kya = _fy0(p, inp)
    gxa = _gxa(p, inp)
    gyk = _gyk(p, inp)
    svyk = _svyk(p, inp, muy)
    return Mf52Evaluation(
        fx=gxa * fx0,
        fy=gyk * fy0 + svyk,
        fx0=fx0,
        fy0=fy0,
        gxa=gxa,
        gyk=gyk,
        svyk=svyk,
        mux=mux,
        muy=muy,
        kxk=kxk,
        kya=kya,
    )


def mf52_forces(
    tyre: TyreProperties, fz, kappa, alpha, gamma, vx=None, check_limits: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Combined-slip MF5.2 forces ``(fx, fy)`` [N].

    ``Fx = Gxa * Fx0``, ``Fy = Gyk * Fy0 + SVyk``.

    Parameters
    ----------{params}

    Returns
    -------
    fx, fy : numpy.ndarray
        Longitudinal and lateral force [N], ISO-W, shape of the broadcast inputs.
    """
    p = tyre.params
    inp = _prepare(tyre, fz, kappa, alpha, gamma, vx, check_limits)
    fx0, _, _ = _fx0(p, inp)
    fy0, muy, _ = _fy0(p, inp)
    fx = _gxa(p, inp) * fx0
    fy = _gyk(p, inp) * fy0 + _svyk(p, inp, muy)
    return fx, fy


def mf52_fx0(tyre: TyreProperties, fz, kappa, gamma=0.0, *, vx=None, check_limits: bool = False) -> np.ndarray:
    """Pure longitudinal force Fx0(kappa) [N] (eqs 4.E9-4.E18)."""
    inp = _prepare(tyre, fz, kappa, 0.0, gamma, vx, check_limits)
    return _fx0(tyre.params, inp)[0]


def mf52_fy0(tyre: TyreProperties, fz, alpha, gamma=0.0, *, vx=None, check_limits: bool = False) -> np.ndarray:
    """Pure lateral force Fy0(alpha) [N] (eqs 4.E19-4.E29, MF5.2 camber terms)."""
    inp = _prepare(tyre, fz, 0.0, alpha, gamma, vx, check_limits)
    return _fy0(tyre.params, inp)[0]


def mf52_gxa(tyre: TyreProperties, fz, kappa, alpha, *, check_limits: bool = False) -> np.ndarray:
    """Combined-slip weighting Gxa(kappa, alpha) of Fx [-] (eqs 4.E51-4.E57)."""
    inp = _prepare(tyre, fz, kappa, alpha, 0.0, None, check_limits)
    return _gxa(tyre.params, inp)


def mf52_gyk(tyre: TyreProperties, fz, kappa, alpha, *, check_limits: bool = False) -> np.ndarray:
    """Combined-slip weighting Gyk(kappa, alpha) of Fy [-] (eqs 4.E59-4.E65)."""
    inp = _prepare(tyre, fz, kappa, alpha, 0.0, None, check_limits)
    return _gyk(tyre.params, inp)


def mf52_svyk(tyre: TyreProperties, fz, kappa, alpha, gamma=0.0, *, check_limits: bool = False) -> np.ndarray:
    """Kappa-induced side force SVyk [N] (eqs 4.E66-4.E67)."""
    inp = _prepare(tyre, fz, kappa, alpha, gamma, None, check_limits)
    _, muy, _ = _fy0(tyre.params, inp)
    return _svyk(tyre.params, inp, muy)


def mf52_slip_stiffness(tyre: TyreProperties, fz, gamma=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Longitudinal slip stiffness Kxk [N] and cornering stiffness Kya [N/rad] (raw)."""
    inp = _prepare(tyre, fz, 0.0, 0.0, gamma, None, False)
    return _fx0(tyre.params, inp)[2], _fy0(tyre.params, inp)[2]


def mf52_friction(tyre: TyreProperties, fz, gamma=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Peak friction coefficients mu_x, mu_y [-] at load ``fz`` [N] (raw)."""
    inp = _prepare(tyre, fz, 0.0, 0.0, gamma, None, False)
    return _fx0(tyre.params, inp)[1], _fy0(tyre.params, inp)[1]


for _f in (mf52_evaluate, mf52_forces):
    if _f.__doc__ is not None:  # None under python -OO
        _f.__doc__ = _f.__doc__.format(params=_PARAMS_DOC)
del _f
