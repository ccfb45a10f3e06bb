"""Pure-slip sweeps of MF5.2 and fits of the simple Magic Formula (CasADi + IPOPT).

Simple Magic Formula (the lap-time model's tyre, thesis ch. 5)::

    F(x) = Fz * D * sin(C * atan(B*x - E*(B*x - atan(B*x))))

with x = kappa [-] for Fx and x = alpha [rad] for Fy; D is a friction coefficient (peak force
over load), signed as the MF5.2 curve is (ISO-W: Fy < 0 for alpha > 0 when PKY1 < 0).

Method
------
1. **Axle curve.** For a static camber ``c`` (negative = top of the wheel towards the car
   centre) the ISO inclination is ``gamma_L = -c`` on the left tyre and ``gamma_R = +c`` on the
   right one. The .tir tyre is mounted on its own TYRESIDE; the tyre of the other side is its
   mirror image: ``Fx_m(kappa, alpha, gamma) = Fx(kappa, -alpha, -gamma)`` and
   ``Fy_m(kappa, alpha, gamma) = -Fy(kappa, -alpha, -gamma)``. The axle curve is the mean of
   the left and right tyre at the same slip (the force per tyre of the axle).
2. **Odd part.** The simple formula has no shifts, so it is fitted to the odd part
   ``(F(x) - F(-x)) / 2`` of the axle curve. The dropped even part (shifts, PEX4 drive/brake
   asymmetry, camber thrust that does not cancel) and the per-tyre force at zero slip are
   reported in :class:`TyreSweep`.
3. **Fit.** Least squares ``J = sum (F_MF52 - F_simple)^2`` with IPOPT through
   ``casadi.nlpsol``, bounds ``B > 0``, ``C > 0``, ``E <= 1``, ``D`` of the sign of the curve.
   Initial guess from the curve: peak -> D, the asymptote/peak ratio -> C, the slope at zero
   -> B*C*D, the peak position -> E.
4. **Load sensitivity.** Fits at ``load_factors * Fz`` and a straight line
   ``D = D0 + D1 * (Fz - Fz_ref) / Fz_ref``; ``dD/dFz = D1 / Fz_ref``.

Defaults of every grid and tolerance live in :data:`DEFAULTS`.

References
----------
H. B. Pacejka, *Tire and Vehicle Dynamics*, 3rd ed., 2012, ISBN 978-0-08-097016-5, sec. 4.3.
J. A. E. Andersson et al., CasADi, Math. Prog. Comp. 11 (2019), doi:10.1007/s12532-018-0139-4.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from carparam.errors import FitDidNotConverge
from carparam.tyre.mf52 import mf52_forces
from carparam.tyre.tir import RANGE_POLICIES, TyreProperties

__all__ = [
    "DEFAULTS",
    "TyreFitOptions",
    "TyreSweep",
    "SimpleMFFitResult",
    "TyreCurveFit",
    "LoadSensitivityResult",
    "simple_magic_formula",
    "initial_guess",
    "fit_simple_magic_formula",
    "fit_simple_magic_formula_or_raise",
    "sweep_longitudinal",
    "sweep_lateral",
    "inclination_per_side",
    "fit_axle_curve",
    "fit_load_sensitivity",
]

#: Every default of this module, in one place.
DEFAULTS: dict = {
    "kappa_range": (-0.30, 0.30),  # longitudinal slip sweep [-]
    "alpha_range_rad": (-0.26, 0.26),  # slip angle sweep [rad] (about +-15 deg)
    "n_points": 61,  # points of each sweep
    "load_factors": (0.6, 0.8, 1.0, 1.2, 1.4),  # loads of the load-sensitivity fits, x Fz
    # loads of the lateral B line, x Fz (those inside the .tir's FZMIN..FZMAX): in a corner the
    # loaded outer wheel reaches 2-3 x its static load and the inner one a third of it
    "lateral_b_load_factors": (0.3, 0.6, 1.0, 1.5, 2.0, 2.5, 3.0),
    "check_limits": True,  # MF5.2 as MF-Tyre with limit checks
    "vx_mps": None,  # wheel speed for MF5.2 low-speed terms (None: off)
    "max_iter": 500,  # IPOPT iterations
    "out_of_range": "error",  # loads/slips/camber outside the .tir ranges: "error" or "warn"
    "tol": 1e-12,  # IPOPT tolerance (scaled cost)
    "extra_start_c": (1.2, 1.5, 1.9),  # further starts of the fit (shape factor C)
    "mu_init": 1e-6,  # IPOPT initial barrier parameter (small: the cost is
    # scaled to O(1e-6..1); the default 0.1 drags E off its bound)
    "bounds": {  # (lower, upper) of the fit variables
        "B": (1e-6, 1e4),
        "C": (1e-6, 10.0),
        "D_abs": (0.0, 20.0),
        "E": (-100.0, 1.0),
    },
}


@dataclass(frozen=True)
class TyreFitOptions:
    """Options of the tyre stage (defaults from :data:`DEFAULTS`).

    Attributes
    ----------
    kappa_range : tuple of float
        (min, max) longitudinal slip of the Fx sweep [-].
    alpha_range_rad : tuple of float
        (min, max) slip angle of the Fy sweep [rad].
    n_points : int
        Points per sweep.
    load_factors : tuple of float
        Loads of the load-sensitivity fits as multiples of the wheel load [-].
    lateral_b_load_factors : tuple of float
        Loads of the lateral B line (``fy_B1``) as multiples of the wheel load [-], those inside the
        .tir's FZMIN..FZMAX (the loads used are in the result): a cornering car's loaded outer wheel
        runs far above the D line's loads, where the peak slip angle keeps growing.
    check_limits : bool
        Evaluate MF5.2 with MF-Tyre limit checks (saturated inputs, E <= 1).
    vx_mps : float or None
        Wheel speed for the MF5.2 low-speed terms [m/s]; None: no low-speed reduction.
    max_iter : int
        IPOPT maximum iterations.
    tol : float
        IPOPT tolerance on the scaled cost.
    out_of_range : {"error", "warn"}
        What a wheel load (times ``load_factors``), slip range or camber outside the .tir file's
        FZMIN/FZMAX, KPUMIN/KPUMAX, ALPMIN/ALPMAX, CAMMIN/CAMMAX does: refuse the stage, or go
        on and list it in ``TyreStageResult.warnings``
        (:func:`carparam.tyre.tir.check_operating_range`).
    """

    kappa_range: tuple[float, float] = DEFAULTS["kappa_range"]
    alpha_range_rad: tuple[float, float] = DEFAULTS["alpha_range_rad"]
    n_points: int = DEFAULTS["n_points"]
    load_factors: tuple[float, ...] = DEFAULTS["load_factors"]
    lateral_b_load_factors: tuple[float, ...] = DEFAULTS["lateral_b_load_factors"]
    check_limits: bool = DEFAULTS["check_limits"]
    vx_mps: float | None = DEFAULTS["vx_mps"]
    max_iter: int = DEFAULTS["max_iter"]
    tol: float = DEFAULTS["tol"]
    out_of_range: str = DEFAULTS["out_of_range"]

    def __post_init__(self):
        if self.out_of_range not in RANGE_POLICIES:
            raise ValueError(
                f"TyreFitOptions.out_of_range = {self.out_of_range!r}; expected one of {', '.join(RANGE_POLICIES)}"
            )
        for name in ("kappa_range", "alpha_range_rad"):
            lo, hi = getattr(self, name)
            if not hi > lo:
                raise ValueError(f"TyreFitOptions.{name} = {(lo, hi)}; expected (min, max) with max > min")
        if self.n_points < 5:
            raise ValueError(f"TyreFitOptions.n_points = {self.n_points}; expected >= 5")
        for name in ("load_factors", "lateral_b_load_factors"):
            factors = getattr(self, name)
            if len(factors) < 2 or min(factors) <= 0:
                raise ValueError(f"TyreFitOptions.{name} = {factors}; expected at least two factors > 0")


# ------------------------------------------------------------------------------ formula


def simple_magic_formula(x, fz_n, b, c, d, e):
    """Simple Magic Formula ``Fz*D*sin(C*atan(B*x - E*(B*x - atan(B*x))))`` [N].

    Parameters
    ----------
    x : array_like
        Slip: kappa [-] or alpha [rad].
    fz_n : float or array_like
        Vertical load [N].
    b, c, d, e : float
        Stiffness [1/unit of x], shape [-], peak [-] (force / Fz) and curvature [-] factors.
    """
    bx = b * np.asarray(x, dtype=float)
    return fz_n * d * np.sin(c * np.arctan(bx - e * (bx - np.arctan(bx))))


# ------------------------------------------------------------------------------ results


@dataclass(frozen=True, eq=False)
class SimpleMFFitResult:
    """Result of one simple Magic Formula fit.

    Attributes
    ----------
    B, C, D, E : float
        Fitted factors (D = peak force / Fz, signed).
    success : bool
        IPOPT reported success.
    cost : float
        Sum of squared errors J at the solution [N^2].
    iterations : int
        IPOPT iterations of the start that gave the result.
    rms_error_n, max_error_n : float
        RMS and largest absolute error against the fitted data [N].
    rms_error_pct_of_peak, max_error_pct_of_peak : float
        The same in percent of the data's peak |F| [%].
    solver_message : str
        IPOPT return status.
    slip : numpy.ndarray
        Slip values fitted [-] or [rad].
    force_n : numpy.ndarray
        Forces fitted [N].
    fitted_force_n : numpy.ndarray
        Simple formula at ``slip`` with the fitted factors [N].
    fz_n : float
        Load of the curve [N].
    initial : tuple of float
        Initial guess (B, C, D, E) of the start that gave the result.
    """

    B: float
    C: float
    D: float
    E: float
    success: bool
    cost: float
    iterations: int
    rms_error_n: float
    max_error_n: float
    rms_error_pct_of_peak: float
    max_error_pct_of_peak: float
    solver_message: str
    slip: np.ndarray
    force_n: np.ndarray
    fitted_force_n: np.ndarray
    fz_n: float
    initial: tuple[float, float, float, float]

    @property
    def peak_force_n(self) -> float:
        """Peak |F| of the fitted data [N]."""
        return float(np.max(np.abs(self.force_n)))

    def evaluate(self, x, fz_n=None):
        """Fitted simple formula at slip ``x`` (and load ``fz_n``, default the fit's) [N]."""
        return simple_magic_formula(x, self.fz_n if fz_n is None else fz_n, self.B, self.C, self.D, self.E)


@dataclass(frozen=True, eq=False)
class TyreSweep:
    """A pure-slip sweep of MF5.2 for one axle (left and right tyre).

    Attributes
    ----------
    channel : str
        ``"fx"`` (kappa sweep, alpha = 0) or ``"fy"`` (alpha sweep, kappa = 0).
    slip : numpy.ndarray
        Slip grid: kappa [-] or alpha [rad].
    fz_n : float
        Vertical load per tyre [N].
    camber_rad : float
        Static camber [rad] (negative: top towards the car centre).
    inclination_left_rad, inclination_right_rad : float
        ISO inclination of the left and right tyre [rad].
    force_left_n, force_right_n : numpy.ndarray
        MF5.2 force of each tyre at ``slip`` [N] (ISO-W, vehicle axes).
    force_axle_n : numpy.ndarray
        Mean of left and right [N].
    force_odd_n : numpy.ndarray
        Odd part of the axle curve, ``(F(x) - F(-x)) / 2`` [N]: what is fitted.
    force_even_n : numpy.ndarray
        Dropped even part, ``(F(x) + F(-x)) / 2`` [N].
    offset_left_n, offset_right_n, offset_axle_n : float
        Force at zero slip [N] per tyre and for the axle (shifts and camber thrust).
    """

    channel: str
    slip: np.ndarray
    fz_n: float
    camber_rad: float
    inclination_left_rad: float
    inclination_right_rad: float
    force_left_n: np.ndarray
    force_right_n: np.ndarray
    force_axle_n: np.ndarray
    force_odd_n: np.ndarray
    force_even_n: np.ndarray
    offset_left_n: float
    offset_right_n: float
    offset_axle_n: float

    @property
    def even_part_max_n(self) -> float:
        """Largest |even part| of the axle curve over the sweep [N]."""
        return float(np.max(np.abs(self.force_even_n)))


@dataclass(frozen=True, eq=False)
class TyreCurveFit:
    """Fit of one axle curve: sweep, fit and how far the fit is from the full curve.

    Attributes
    ----------
    position : str
        ``"front"`` or ``"rear"`` (or a free label).
    channel : str
        ``"fx"`` or ``"fy"``.
    sweep : TyreSweep
        The MF5.2 data.
    fit : SimpleMFFitResult
        Fit of ``sweep.force_odd_n``.
    rms_error_vs_axle_curve_n : float
        RMS difference between the fit and the full axle curve (odd + even) [N].
    """

    position: str
    channel: str
    sweep: TyreSweep
    fit: SimpleMFFitResult
    rms_error_vs_axle_curve_n: float


@dataclass(frozen=True, eq=False)
class LoadSensitivityResult:
    """Fits at several loads and the straight line through D.

    Attributes
    ----------
    channel : str
        ``"fx"`` or ``"fy"``.
    fz_ref_n : float
        Reference load (the wheel load) [N].
    fz_n : tuple of float
        Loads fitted [N].
    b, c, d, e : tuple of float
        Fitted factors at each load.
    d0 : float
        D at ``fz_ref_n`` from the line [-].
    d1 : float
        Slope of D against ``(Fz - Fz_ref) / Fz_ref`` [-].
    dd_dfz_per_n : float
        dD/dFz = d1 / fz_ref_n [1/N].
    b1 : float
        Slope of the peak-equivalent stiffness factor against ``(Fz - Fz_ref) / Fz_ref`` [as B]: the
        line ``B(Fz) = B_ref + b1 (Fz - Fz_ref) / Fz_ref`` through ``B_ref x_ref / x_peak(Fz)``, with
        ``x_peak`` the peak slip of each load's fit and ``B_ref``, ``x_ref`` those of the fit at
        ``fz_ref_n``: with the reference fit's C and E, ``B(Fz)`` puts the peak where MF5.2 has it
        at that load (the slip at the peak grows with load; a fixed B keeps it at the static load's).
    all_success : bool
        Every fit converged.
    fits : tuple of TyreCurveFit
        The fits, in load order.
    b1_fz_n : tuple of float
        Loads of the B line [N] (``lateral_b_load_factors`` inside the .tir's FZMIN..FZMAX for
        ``"fy"``; the D line's loads for ``"fx"``).
    """

    channel: str
    fz_ref_n: float
    fz_n: tuple[float, ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    d: tuple[float, ...]
    e: tuple[float, ...]
    d0: float
    d1: float
    dd_dfz_per_n: float
    all_success: bool
    fits: tuple = field(repr=False)
    b1: float = 0.0
    b1_fz_n: tuple[float, ...] = ()


def peak_abscissa(c: float, e: float) -> float:
    """``B s`` at the peak of ``sin(C atan(B s - E (B s - atan(B s))))`` [-] (C > 1; numerically)."""
    x = np.linspace(0.0, 60.0, 600001)
    return float(x[np.argmax(np.sin(c * np.arctan(x - e * (x - np.arctan(x)))))])


# ------------------------------------------------------------------------------ fitting


def _curve_features(slip, force_n):
    """(slope at zero [N/unit], peak force [N], peak position, end/peak ratio, peak inside)."""
    x = np.asarray(slip, dtype=float)
    y = np.asarray(force_n, dtype=float)
    positive = np.count_nonzero(x > 0) >= 3
    side = x > 0 if positive else x < 0
    xs, ys = np.abs(x[side]), y[side] * (1.0 if positive else -1.0)
    order = np.argsort(xs)
    xs, ys = xs[order], ys[order]
    i_pk = int(np.argmax(np.abs(ys)))
    y_pk = float(ys[i_pk])
    n_lin = max(2, min(5, len(xs) // 10))
    k = float(np.sum(xs[:n_lin] * ys[:n_lin]) / np.sum(xs[:n_lin] ** 2))
    ratio = float(np.clip(ys[-1] / y_pk, 0.0, 1.0)) if y_pk != 0.0 else 1.0
    return k, y_pk, float(xs[i_pk]), ratio, i_pk < len(xs) - 1


def _guess_for_c(k, y_pk, xm, peak_inside, fz_n, c0):
    d0 = y_pk / fz_n
    b0 = abs(k / (c0 * d0 * fz_n))
    if not np.isfinite(b0) or b0 <= 0.0:
        b0 = 10.0
    bxm = b0 * xm
    denom = bxm - math.atan(bxm)
    e0 = 0.0
    if peak_inside and denom > 1e-9 and c0 > 1.0:
        e0 = float(np.clip((bxm - math.tan(math.pi / (2.0 * c0))) / denom, -5.0, 0.9))
    return float(b0), float(c0), float(d0), e0


def initial_guess(slip, force_n, fz_n) -> tuple[float, float, float, float]:
    """Initial (B, C, D, E) from a curve (Pacejka 2012 sec. 4.3.1).

    Peak -> D; ratio of the force at the largest slip to the peak -> C
    (``C = 2 - (2/pi) asin(ya / D)``); slope near zero -> ``B = K / (C D Fz)``; peak position
    ``xm`` -> ``E = (B xm - tan(pi / (2 C))) / (B xm - atan(B xm))``.

    Parameters
    ----------
    slip : array_like
        Slip values [-] or [rad].
    force_n : array_like
        Forces [N].
    fz_n : float
        Load [N].
    """
    k, y_pk, xm, ratio, inside = _curve_features(slip, force_n)
    if y_pk == 0.0:
        return 10.0, 1.5, 1.0, 0.0
    c0 = float(np.clip(2.0 - 2.0 / math.pi * math.asin(ratio), 1.05, 1.95))
    return _guess_for_c(k, y_pk, xm, inside, fz_n, c0)


@functools.lru_cache(maxsize=32)
def _solver(n: int, max_iter: int, tol: float):
    import casadi as ca

    w = ca.MX.sym("w", 4)
    par = ca.MX.sym("p", 2 * n + 2)
    x, y, fz, scale = par[:n], par[n : 2 * n], par[2 * n], par[2 * n + 1]
    b, c, d, e = w[0], w[1], w[2], w[3]
    bx = b * x
    model = fz * d * ca.sin(c * ca.atan(bx - e * (bx - ca.atan(bx))))
    cost = ca.sumsqr(y - model) / scale
    opts = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.max_iter": int(max_iter),
        "ipopt.tol": float(tol),
        "ipopt.mu_init": DEFAULTS["mu_init"],
    }
    return ca.nlpsol("simple_mf_fit", "ipopt", {"x": w, "p": par, "f": cost}, opts)


def fit_simple_magic_formula(
    slip,
    force_n,
    fz_n,
    *,
    initial=None,
    max_iter: int = DEFAULTS["max_iter"],
    tol: float = DEFAULTS["tol"],
    raise_on_failure: bool = False,
) -> SimpleMFFitResult:
    """Fit B, C, D, E of the simple Magic Formula to a curve with IPOPT.

    Parameters
    ----------
    slip : array_like
        Slip values: kappa [-] or alpha [rad].
    force_n : array_like
        Forces to fit [N] (usually the odd part of an MF5.2 curve).
    fz_n : float
        Load of the curve [N] (> 0).
    initial : tuple of float, optional
        Initial (B, C, D, E), one start only. Default: :func:`initial_guess` plus one start per
        ``DEFAULTS["extra_start_c"]`` (B and E re-derived for that C); the best converged
        solution is kept (flat-topped curves, E near 1, have local minima).
    max_iter : int, optional
        IPOPT maximum iterations.
    tol : float, optional
        IPOPT tolerance on the cost scaled by ``n * peak^2``.
    raise_on_failure : bool, optional
        Raise :class:`FitDidNotConverge` instead of returning ``success=False``.

    Returns
    -------
    SimpleMFFitResult
        Factors, solver statistics, errors and the data fitted.

    Raises
    ------
    FitDidNotConverge
        Only with ``raise_on_failure=True``, carrying IPOPT's return status.
    ValueError
        Empty or mismatched data, ``fz_n <= 0``.
    """
    x, y, peak = _checked_curve(slip, force_n, fz_n)
    starts = [tuple(float(v) for v in initial)] if initial is not None else _start_points(x, y, fz_n)
    bnd = DEFAULTS["bounds"]
    sign = 1.0 if starts[0][2] >= 0 else -1.0
    d_lb, d_ub = (bnd["D_abs"][0], bnd["D_abs"][1]) if sign > 0 else (-bnd["D_abs"][1], -bnd["D_abs"][0])
    lbx = [bnd["B"][0], bnd["C"][0], d_lb, bnd["E"][0]]
    ubx = [bnd["B"][1], bnd["C"][1], d_ub, bnd["E"][1]]
    solver = _solver(x.size, int(max_iter), float(tol))
    par = np.concatenate([x, y, [float(fz_n), x.size * peak**2]])
    w0c, sol, stats = _best_solution(solver, starts, par, lbx, ubx)
    b, c, d, e = (float(v) for v in np.asarray(sol["x"]).ravel())
    result = _fit_result(x, y, fz_n, peak, (b, c, d, e), stats, w0c)
    if raise_on_failure and not result.success:
        raise FitDidNotConverge(
            f"simple Magic Formula fit at Fz = {fz_n:g} N did not converge: IPOPT "
            f"'{result.solver_message}' after {result.iterations} iterations "
            f"(RMS error {result.rms_error_pct_of_peak:.3g} % of peak)"
        )
    return result


def _checked_curve(slip, force_n, fz_n) -> tuple[np.ndarray, np.ndarray, float]:
    """The measured curve as flat arrays ``(slip, force [N], peak |force| [N])``, checked.

    Raises ValueError for lengths that differ or are below 4, ``fz_n`` not > 0, non-finite values
    or a force that is zero everywhere.
    """
    x = np.asarray(slip, dtype=float).ravel()
    y = np.asarray(force_n, dtype=float).ravel()
    if x.size != y.size or x.size < 4:
        raise ValueError(f"slip ({x.size}) and force_n ({y.size}) must have the same length >= 4")
    if not fz_n > 0:
        raise ValueError(f"fz_n = {fz_n} N; expected > 0")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("slip and force_n must be finite")
    peak = float(np.max(np.abs(y)))
    if peak == 0.0:
        raise ValueError("force_n is zero everywhere; nothing to fit")
    return x, y, peak


def _start_points(x: np.ndarray, y: np.ndarray, fz_n: float) -> list[tuple]:
    """Start points ``(B, C, D, E)`` of the fit: :func:`initial_guess`, then one per ``DEFAULTS["extra_start_c"]``."""
    starts = [initial_guess(x, y, fz_n)]
    k, y_pk, xm, _, inside = _curve_features(x, y)
    starts += [_guess_for_c(k, y_pk, xm, inside, fz_n, c0) for c0 in DEFAULTS["extra_start_c"]]
    return starts


def _best_solution(solver, starts: list, par: np.ndarray, lbx: list, ubx: list) -> tuple[list, dict, dict]:
    """Solve from every start (clipped to the bounds); the best run's ``(start, solution, solver stats)``.

    Best: a converged run before a failed one, then the lower cost; the first of equals.
    """
    best = None
    for w0 in starts:
        w0c = [float(np.clip(v, lo, hi)) for v, lo, hi in zip(w0, lbx, ubx)]
        sol = solver(x0=w0c, p=par, lbx=lbx, ubx=ubx)
        stats = dict(solver.stats())
        run = (not bool(stats.get("success", False)), float(sol["f"]), w0c, sol, stats)
        if best is None or run[:2] < best[:2]:
            best = run
    assert best is not None  # starts is never empty
    return best[2], best[3], best[4]


def _fit_result(x, y, fz_n, peak: float, bcde: tuple, stats: dict, w0c: list) -> SimpleMFFitResult:
    """The fit's result: coefficients ``bcde``, solver status from ``stats``, errors [N] and [% of ``peak``]."""
    b, c, d, e = bcde
    fitted = simple_magic_formula(x, fz_n, b, c, d, e)
    err = fitted - y
    rms = float(np.sqrt(np.mean(err**2)))
    mx = float(np.max(np.abs(err)))
    return SimpleMFFitResult(
        B=b,
        C=c,
        D=d,
        E=e,
        success=bool(stats.get("success", False)),
        cost=float(np.sum(err**2)),
        iterations=int(stats.get("iter_count", -1)),
        rms_error_n=rms,
        max_error_n=mx,
        rms_error_pct_of_peak=100.0 * rms / peak,
        max_error_pct_of_peak=100.0 * mx / peak,
        solver_message=str(stats.get("return_status", "unknown")),
        slip=x,
        force_n=y,
        fitted_force_n=fitted,
        fz_n=float(fz_n),
        initial=cast("tuple[float, float, float, float]", tuple(w0c)),  # b, c, d, e
    )


def fit_simple_magic_formula_or_raise(slip, force_n, fz_n, **kwargs) -> SimpleMFFitResult:
    """:func:`fit_simple_magic_formula` with ``raise_on_failure=True``."""
    kwargs["raise_on_failure"] = True
    return fit_simple_magic_formula(slip, force_n, fz_n, **kwargs)


# ------------------------------------------------------------------------------ sweeps


def inclination_per_side(camber_rad: float) -> tuple[float, float]:
    """ISO inclination (left, right) for a static camber on both sides of an axle [rad].

    Parameters
    ----------
    camber_rad : float
        Static camber [rad], negative when the top of the wheel leans towards the car centre.

    Returns
    -------
    tuple of float
        ``(-camber_rad, +camber_rad)``: ISO-W inclination is positive when the top of the
        wheel leans to the right, so the same static camber has opposite signs left and right.
    """
    return -float(camber_rad), float(camber_rad)


def _tyre_force(tyre, channel, fz, slip, gamma_vehicle, side, check_limits, vx):
    """Force of a tyre mounted on ``side`` in vehicle (ISO) axes, mirroring if needed."""
    mirrored = side != tyre.tyreside
    s = -1.0 if mirrored else 1.0
    if channel == "fx":
        fx, _ = mf52_forces(tyre, fz, slip, 0.0, s * gamma_vehicle, vx=vx, check_limits=check_limits)
        return fx
    _, fy = mf52_forces(tyre, fz, 0.0, s * slip, s * gamma_vehicle, vx=vx, check_limits=check_limits)
    return s * fy


def _sweep(tyre, channel, fz_n, camber_rad, slip_range, n_points, check_limits, vx):
    if not fz_n > 0:
        raise ValueError(f"fz_n = {fz_n} N; expected > 0")
    x = np.linspace(slip_range[0], slip_range[1], int(n_points))
    g_left, g_right = inclination_per_side(camber_rad)
    both = np.concatenate([x, -x, [0.0]])
    f_left = _tyre_force(tyre, channel, fz_n, both, g_left, "LEFT", check_limits, vx)
    f_right = _tyre_force(tyre, channel, fz_n, both, g_right, "RIGHT", check_limits, vx)
    f_axle = 0.5 * (f_left + f_right)
    n = x.size
    pos, neg = f_axle[:n], f_axle[n : 2 * n]
    return TyreSweep(
        channel=channel,
        slip=x,
        fz_n=float(fz_n),
        camber_rad=float(camber_rad),
        inclination_left_rad=g_left,
        inclination_right_rad=g_right,
        force_left_n=f_left[:n],
        force_right_n=f_right[:n],
        force_axle_n=pos,
        force_odd_n=0.5 * (pos - neg),
        force_even_n=0.5 * (pos + neg),
        offset_left_n=float(f_left[-1]),
        offset_right_n=float(f_right[-1]),
        offset_axle_n=float(f_axle[-1]),
    )


def sweep_longitudinal(
    tyre: TyreProperties,
    fz_n: float,
    camber_rad: float = 0.0,
    *,
    kappa_range=DEFAULTS["kappa_range"],
    n_points: int = DEFAULTS["n_points"],
    check_limits: bool = DEFAULTS["check_limits"],
    vx_mps=DEFAULTS["vx_mps"],
) -> TyreSweep:
    """Sweep kappa at alpha = 0 on both tyres of an axle.

    Parameters
    ----------
    tyre : TyreProperties
        The axle's tyre.
    fz_n : float
        Vertical load per tyre [N].
    camber_rad : float, optional
        Static camber [rad] (negative: top towards the car centre), same on both sides.
    kappa_range : tuple of float, optional
        (min, max) longitudinal slip [-].
    n_points : int, optional
        Points of the sweep.
    check_limits : bool, optional
        MF5.2 limit checks (see :mod:`carparam.tyre.mf52`).
    vx_mps : float, optional
        Speed for the MF5.2 low-speed terms [m/s]; None: off.

    Returns
    -------
    TyreSweep
        Per-tyre and axle curves, odd and even parts.
    """
    return _sweep(tyre, "fx", fz_n, camber_rad, kappa_range, n_points, check_limits, vx_mps)


def sweep_lateral(
    tyre: TyreProperties,
    fz_n: float,
    camber_rad: float = 0.0,
    *,
    alpha_range_rad=DEFAULTS["alpha_range_rad"],
    n_points: int = DEFAULTS["n_points"],
    check_limits: bool = DEFAULTS["check_limits"],
    vx_mps=DEFAULTS["vx_mps"],
) -> TyreSweep:
    """Sweep alpha at kappa = 0 on both tyres of an axle.

    Parameters are those of :func:`sweep_longitudinal`, with ``alpha_range_rad`` the
    (min, max) slip angle [rad].
    """
    return _sweep(tyre, "fy", fz_n, camber_rad, alpha_range_rad, n_points, check_limits, vx_mps)


def fit_axle_curve(
    tyre: TyreProperties,
    channel: str,
    fz_n: float,
    camber_rad: float = 0.0,
    *,
    position: str = "axle",
    options: TyreFitOptions | None = None,
    raise_on_failure: bool = False,
) -> TyreCurveFit:
    """Sweep one channel (``"fx"`` or ``"fy"``) of an axle and fit its odd part.

    Parameters
    ----------
    tyre : TyreProperties
        The axle's tyre.
    channel : str
        ``"fx"`` or ``"fy"``.
    fz_n : float
        Vertical load per tyre [N].
    camber_rad : float, optional
        Static camber [rad] (negative: top towards the car centre).
    position : str, optional
        Label stored in the result.
    options : TyreFitOptions, optional
        Sweep and solver options.
    raise_on_failure : bool, optional
        Raise :class:`FitDidNotConverge` if IPOPT fails.

    Returns
    -------
    TyreCurveFit
        Sweep, fit and error against the full axle curve.
    """
    opt = options or TyreFitOptions()
    if channel == "fx":
        sweep = sweep_longitudinal(
            tyre,
            fz_n,
            camber_rad,
            kappa_range=opt.kappa_range,
            n_points=opt.n_points,
            check_limits=opt.check_limits,
            vx_mps=opt.vx_mps,
        )
    elif channel == "fy":
        sweep = sweep_lateral(
            tyre,
            fz_n,
            camber_rad,
            alpha_range_rad=opt.alpha_range_rad,
            n_points=opt.n_points,
            check_limits=opt.check_limits,
            vx_mps=opt.vx_mps,
        )
    else:
        raise ValueError(f"channel = {channel!r}; expected 'fx' or 'fy'")
    try:
        fit = fit_simple_magic_formula(
            sweep.slip, sweep.force_odd_n, fz_n, max_iter=opt.max_iter, tol=opt.tol, raise_on_failure=raise_on_failure
        )
    except FitDidNotConverge as exc:
        raise FitDidNotConverge(f"{tyre.name} {position} {channel}: {exc}") from None
    full_rms = float(np.sqrt(np.mean((fit.fitted_force_n - sweep.force_axle_n) ** 2)))
    return TyreCurveFit(position=position, channel=channel, sweep=sweep, fit=fit, rms_error_vs_axle_curve_n=full_rms)


def fit_load_sensitivity(
    tyre: TyreProperties,
    channel: str,
    fz_ref_n: float,
    camber_rad: float = 0.0,
    *,
    position: str = "axle",
    options: TyreFitOptions | None = None,
    nominal: TyreCurveFit | None = None,
) -> LoadSensitivityResult:
    """Fit at ``load_factors * fz_ref_n`` and a line through D against load.

    ``D = D0 + D1 * (Fz - Fz_ref) / Fz_ref`` by least squares; ``dD/dFz = D1 / Fz_ref``.

    Parameters
    ----------
    tyre : TyreProperties
        The axle's tyre.
    channel : str
        ``"fx"`` or ``"fy"``.
    fz_ref_n : float
        Reference load per tyre [N].
    camber_rad : float, optional
        Static camber [rad].
    position : str, optional
        Label.
    options : TyreFitOptions, optional
        Options (``load_factors`` among them).
    nominal : TyreCurveFit, optional
        An existing fit at ``fz_ref_n``, reused for the factor 1.0.

    Returns
    -------
    LoadSensitivityResult
        Per-load factors and the line.
    """
    opt = options or TyreFitOptions()
    done: dict[float, TyreCurveFit] = {} if nominal is None else {1.0: nominal}

    def fit_at(factor: float) -> TyreCurveFit:
        if factor not in done:
            done[factor] = fit_axle_curve(tyre, channel, factor * fz_ref_n, camber_rad, position=position, options=opt)
        return done[factor]

    fits = [fit_at(factor) for factor in opt.load_factors]
    fz = np.array([f.sweep.fz_n for f in fits])
    d = np.array([f.fit.D for f in fits])
    dfz = (fz - fz_ref_n) / fz_ref_n
    d1, d0 = np.polyfit(dfz, d, 1)
    # peak-equivalent B: the reference fit's C and E with the peak at each load's peak slip
    ref = fits[int(np.argmin(np.abs(dfz)))].fit
    x_ref = peak_abscissa(ref.C, ref.E)
    b_fits = fits if channel != "fy" else [fit_at(f) for f in _lateral_b_factors(tyre, fz_ref_n, opt)]
    b_fz = np.array([f.sweep.fz_n for f in b_fits])
    s_peak = np.array([peak_abscissa(f.fit.C, f.fit.E) / f.fit.B for f in b_fits])
    b1 = float(np.polyfit((b_fz - fz_ref_n) / fz_ref_n, x_ref / s_peak, 1)[0])
    return LoadSensitivityResult(
        channel=channel,
        fz_ref_n=float(fz_ref_n),
        fz_n=tuple(float(v) for v in fz),
        b=tuple(f.fit.B for f in fits),
        c=tuple(f.fit.C for f in fits),
        d=tuple(float(v) for v in d),
        e=tuple(f.fit.E for f in fits),
        d0=float(d0),
        d1=float(d1),
        dd_dfz_per_n=float(d1 / fz_ref_n),
        all_success=all(f.fit.success for f in (*fits, *b_fits)),
        fits=tuple(fits),
        b1=b1,
        b1_fz_n=tuple(float(v) for v in b_fz),
    )


def _lateral_b_factors(tyre: TyreProperties, fz_ref_n: float, opt: TyreFitOptions) -> list[float]:
    """``lateral_b_load_factors`` whose loads lie inside the .tir's FZMIN..FZMAX (at least the D line's if fewer than two)."""
    lo, hi = tyre.params.get("FZMIN", 0.0), tyre.params.get("FZMAX", np.inf)
    inside = [f for f in opt.lateral_b_load_factors if lo <= f * fz_ref_n <= hi]
    return inside if len(inside) >= 2 else list(opt.load_factors)
