"""The driven tyre's drive-force limit under a traction control's slip cap, from MF5.2 combined slip.

A traction control holds the driven wheels' slip ratio at a cap ``kappa_cap`` whenever the driver asks
for more drive than the tyre gives there: at the traction limit the wheel runs at the cap. Under a
slip angle MF5.2 weights the longitudinal force by ``Gxa(kappa, alpha)`` (``Fx = Gxa Fx0``) and the
side force by ``Gyk`` (``Fy = Gyk Fy0 + SVyk``), so at the cap the drive force shrinks as the tyre
carries side force, and the side force the tyre can carry at all is less than its pure peak.

:func:`drive_limit_table` tabulates, at one wheel load and camber, the drive force of a tyre held at
the cap while it carries at least a share ``u`` of its pure lateral peak:

``T(kappa_cap, u) = max { Fx(kappa_cap, alpha) : |Fy(kappa_cap, alpha)| >= u Fy0_peak, alpha <= alpha_m } / Fx0_peak``

(``alpha_m`` the slip angle of the largest side force at the cap, ``u_m`` that force's share). Above
``u_m`` no wheel at the cap carries the side force; the drive is then the most the tyre gives below
the cap with that side force, ``max { Fx(kappa, alpha) : 0 <= kappa <= kappa_cap, |Fy| >= u Fy0_peak }``,
held at or below ``T(kappa_cap, u_m)`` so that ``T`` falls with ``u``. ``Fx``, ``Fy`` are the combined
MF5.2 forces of the axle's tyre (side force: the odd part in alpha, as the simple fit takes the axle
curve's; drive force: the mean of alpha and -alpha), ``Fx0_peak`` and ``Fy0_peak`` the pure peaks at
that load. ``T(kappa_cap, 0)`` is the pure curve's ``Fx0(kappa_cap) / Fx0_peak``.
"""

from __future__ import annotations

import numpy as np

from carparam.tyre.mf52 import mf52_forces
from carparam.tyre.tir import TyreProperties

__all__ = ["DRIVE_SLIP_CAPS", "LATERAL_USAGES", "drive_limit_table"]

#: slip-ratio caps of the table's rows [-]
DRIVE_SLIP_CAPS = tuple(round(0.02 * i, 2) for i in range(1, 16))
#: lateral usages ``Fy / Fy0_peak`` of the table's columns [-]
LATERAL_USAGES = tuple(round(0.05 * i, 2) for i in range(21))


def _axle_forces(tyre: TyreProperties, fz_n: float, kappa, alpha, camber_rad: float):
    """Drive force and side-force size [N] of the axle's tyre: the mean of the tyre and its mirror.

    The tyre at ``alpha`` and at ``-alpha`` (one camber): the side force's odd part in alpha, as the
    simple fit takes the axle curve's (the camber thrust and shifts cancel), the drive force's mean.
    """
    fx_l, fy_l = mf52_forces(tyre, fz_n, kappa, alpha, camber_rad)
    fx_r, fy_r = mf52_forces(tyre, fz_n, kappa, -alpha, camber_rad)
    return 0.5 * (fx_l + fx_r), np.abs(0.5 * (fy_l - fy_r))


def drive_limit_table(
    tyre: TyreProperties,
    fz_n: float,
    camber_rad: float = 0.0,
    *,
    kappa_caps=DRIVE_SLIP_CAPS,
    usages=LATERAL_USAGES,
    alpha_max_rad: float = 0.3,
    n_kappa: int = 41,
    n_alpha: int = 301,
) -> np.ndarray:
    """``T(kappa_cap, u)`` of the module docstring, shape ``(len(kappa_caps), len(usages))`` [-].

    Parameters
    ----------
    tyre : TyreProperties
        The driven axle's tyre (MF5.2 with its combined-slip coefficients).
    fz_n : float
        Wheel load [N].
    camber_rad : float
        Static camber [rad].
    kappa_caps, usages : sequence of float
        Slip-ratio caps (increasing, > 0) [-] and lateral usages (increasing, 0..1) [-].
    alpha_max_rad : float
        Largest slip angle searched [rad] (beyond the lateral peak of any race tyre).
    n_kappa, n_alpha : int
        Grid points in ``[0, kappa_cap]`` (above ``u_m``) and ``[0, alpha_max_rad]``.

    Returns
    -------
    numpy.ndarray
        The drive force over the pure peak; 0 where no slip within the cap carries ``u``.
    """
    caps = np.asarray(kappa_caps, dtype=float)
    u = np.asarray(usages, dtype=float)
    if caps.ndim != 1 or np.any(caps <= 0.0) or np.any(np.diff(caps) <= 0.0):
        raise ValueError(f"kappa_caps {caps.tolist()}; expected increasing slip ratios > 0")
    if u.ndim != 1 or np.any(u < 0.0) or np.any(u > 1.0) or np.any(np.diff(u) <= 0.0):
        raise ValueError(f"usages {u.tolist()}; expected increasing shares in 0..1")
    k_pure = np.linspace(0.0, 1.0, 2001)
    fx0_peak = float(np.max(_axle_forces(tyre, fz_n, k_pure, 0.0, camber_rad)[0]))
    a_pure = np.linspace(0.0, alpha_max_rad, 3001)
    fy0_peak = float(np.max(_axle_forces(tyre, fz_n, 0.0, a_pure, camber_rad)[1]))
    if not (fx0_peak > 0.0 and fy0_peak > 0.0):
        raise ValueError(
            f"{tyre.name}: pure peaks Fx0 {fx0_peak:g} N, Fy0 {fy0_peak:g} N at Fz {fz_n:g} N; expected > 0"
        )
    alpha = np.linspace(0.0, alpha_max_rad, n_alpha)
    out = np.zeros((caps.size, u.size))
    for i, cap in enumerate(caps):
        fx_c, fy_c = (
            f / peak for f, peak in zip(_axle_forces(tyre, fz_n, cap, alpha, camber_rad), (fx0_peak, fy0_peak))
        )
        m = int(np.argmax(fy_c))
        fx_c, fy_c = fx_c[: m + 1], fy_c[: m + 1]
        fx_b, fy_b = _axle_forces(tyre, fz_n, np.linspace(0.0, cap, n_kappa)[:, None], alpha[None, :], camber_rad)
        fx_b, fy_b = fx_b.ravel() / fx0_peak, fy_b.ravel() / fy0_peak
        for j, uj in enumerate(u):
            at_cap = fy_c >= uj - 1e-12
            if np.any(at_cap):
                out[i, j] = max(float(np.max(fx_c[at_cap])), 0.0)
                continue
            below = fy_b >= uj - 1e-12
            frontier = float(np.max(fx_b[below])) if np.any(below) else 0.0
            out[i, j] = min(max(frontier, 0.0), max(float(fx_c[m]), 0.0))
    return out
