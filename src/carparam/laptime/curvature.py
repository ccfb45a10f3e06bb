"""Curvature of a closed centre line from surveyed points: a sparse fit of heading against distance.

Method (an l1 "trend filter" on the heading, Kim, Koh, Boyd & Gorinevsky 2009, applied to curvature):

* data: the direction ``phi_i`` of each chord from point ``i`` to ``i + 1``. For a constant-curvature
  piece the chord direction is exactly the mean heading over the chord (the heading at its middle);
  for any smooth piece it is so to second order in the heading change. So the data are linear in the
  heading ``theta(s)``: ``phi_i = 1 / a_i int_{S_i}^{S_i + a_i} theta ds`` with ``a_i`` the arc length
  of the chord and ``S_i`` the distance of point ``i`` along the line.
* unknowns: ``theta`` at nodes a uniform distance ``g`` apart (half the median point spacing, at least
  1 m), periodic up to the winding ``2 pi k`` of the closed line; curvature ``kappa = d theta / ds``.
* objective: ``1/2 sum_i (a_i (phi_i - mean theta_i) / (sqrt(2) sigma))^2 + lambda sum_j |kappa_{j+1} -
  kappa_j|``. The residual ``a_i (phi_i - mean theta_i)`` is the lateral distance [m] by which the
  chord's end misses the fitted line; ``sigma`` [m] is the survey noise of each point (a chord's
  lateral error is that of two points, ``sqrt(2) sigma``). The penalty is the total variation of the
  curvature (the sum of its jumps [1/m]), so the fit is piecewise constant in curvature (arcs and
  straights; a clothoid becomes a fine staircase) and a change of curvature costs the same whether
  it is sharp or gradual: the jump at a straight-to-arc junction is kept sharp, neither smeared into
  the arc nor overshot (a penalty on the squared change, as a smoothing spline has, rounds the
  junction and reads the arc's middle wider, or, with less smoothing, rings).
* solved by iteratively reweighted least squares (``|r| ~ r^2 / max(|r|, eps)``, a
  majorise-minimise step that never increases the objective; each step one sparse solve), then
  **debiased**: the l1 penalty shrinks every jump by an amount that grows with ``lambda``, so the last
  solve keeps the pieces the l1 fit found (where its curvature change is below ``fused_1pm``)
  constant and leaves the jumps free (the "relaxed lasso", Meinshausen 2007).
* the arc length of each chord is corrected from its chord length with the fitted heading change
  ``beta``: ``a = c (beta / 2) / sin(beta / 2)`` (exact on an arc; 4 % at 10 m spacing on a 10 m
  radius), and the fit repeated once.

``sigma`` (``smoothing_m`` of the track readers) therefore has a physical meaning: the standard deviation
of the surveyed points about the true centre line [m]. 0 fits exact points (held at 1 mm: the
precision of a 4-decimal file).

References
----------
S.-J. Kim, K. Koh, S. Boyd, D. Gorinevsky, "l1 trend filtering", SIAM Review 51(2), 2009,
doi:10.1137/070690274. N. Meinshausen, "Relaxed lasso", Comput. Stat. Data Anal. 52(1), 2007,
doi:10.1016/j.csda.2006.12.019. E. J. Candes, M. B. Wakin, S. P. Boyd, "Enhancing sparsity by
reweighted l1 minimization", J. Fourier Anal. Appl. 14, 2008, doi:10.1007/s00041-008-9045-x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CURVATURE_DEFAULTS", "CentreLineFit", "centre_line_positions", "fit_centre_line"]

CURVATURE_DEFAULTS = {
    "noise_floor_m": 1e-3,  # smallest survey noise used [m] (a 4-decimal file's rounding)
    "penalty_m": 1000.0,  # lambda [m]: the objective's price of a curvature jump of 1 / 1 m
    "node_fraction": 0.5,  # fit-node spacing as a fraction of the median point spacing
    "min_node_m": 1.0,  # smallest fit-node spacing [m]
    "reweightings": 40,  # IRLS steps
    "eps_1pm": 1e-6,
    "start_1pm": 1e-3,  # IRLS start: an l2 fit as if every curvature jump were this size [1/m]  # IRLS floor of |curvature jump| [1/m]
    "fused_1pm": 1e-5,  # a curvature change below this after the l1 fit is held at 0 by the debiasing
    "samples_per_chord": 8,
    "relax": 0.1,  # the debiased solve's share of the l1 penalty on the jumps the fit kept  # quadrature points of each chord's mean heading
}


@dataclass(frozen=True)
class CentreLineFit:
    """A fitted closed centre line (SI).

    Attributes
    ----------
    length_m : float
        Arc length of the closed line [m].
    node_m : float
        Spacing of the fit's heading nodes [m].
    heading_rad : ndarray, shape (m,)
        Heading at the nodes ``j * node_m`` (unwrapped; ``+2 pi k`` after one lap) [rad].
    winding : int
        Turns of the heading over a lap (+1 anticlockwise).
    point_s_m : ndarray, shape (n,)
        Distance of each input point along the fitted line [m] (0 at the first point).
    rms_residual_m : float
        RMS lateral distance by which the chords' ends miss the fitted line [m].
    """

    length_m: float
    node_m: float
    heading_rad: np.ndarray
    winding: int
    point_s_m: np.ndarray
    rms_residual_m: float

    def curvature(self, s_m) -> np.ndarray:
        """Curvature at distances ``s_m`` [1/m] (left +; piecewise linear between node midpoints)."""
        th = np.append(self.heading_rad, self.heading_rad[0] + 2 * math.pi * self.winding)
        kap = np.diff(th) / self.node_m
        mid = (np.arange(len(kap)) + 0.5) * self.node_m
        return np.interp(np.mod(s_m, self.length_m), mid, kap, period=self.length_m)

    def heading(self, s_m) -> np.ndarray:
        """Heading at distances ``s_m`` in [0, length) [rad] (linear between nodes)."""
        th = np.append(self.heading_rad, self.heading_rad[0] + 2 * math.pi * self.winding)
        grid = np.arange(len(th)) * self.node_m
        return np.interp(s_m, grid, th)


def _chord_data(x, y):
    cx, cy = np.roll(x, -1) - x, np.roll(y, -1) - y
    chord = np.hypot(cx, cy)
    phi = np.unwrap(np.arctan2(cy, cx))
    closing = math.atan2(math.sin(phi[0] - phi[-1]), math.cos(phi[0] - phi[-1]))
    winding = int(round((phi[-1] - phi[0] + closing) / (2 * math.pi)))
    return chord, phi, winding


def _mean_heading_operator(point_s, arc, m, g, wrap, samples):
    """Sparse A (n x m) and offset b: mean heading over each chord = A theta + b (linear nodes)."""
    import scipy.sparse as sp

    n = len(arc)
    rows, cols, vals = [], [], []
    offset = np.zeros(n)
    for q in range(samples):
        u = (point_s + arc * (q + 0.5) / samples) / g
        j = np.floor(u).astype(int)
        fr = u - j
        for jj, ww in ((j, 1.0 - fr), (j + 1, fr)):
            rows.append(np.arange(n))
            cols.append(jj % m)
            vals.append(ww / samples)
            offset += ww / samples * (jj // m) * wrap
    a = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, m))
    return a, offset


def _solve_heading(bt_b, bt_c, f_op, f_off, penalty, d):
    """IRLS for min 1/2 |B theta - c|^2 + penalty |F theta + f|_1, then the debiased solve."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    weight = np.full(f_op.shape[0], penalty / d["start_1pm"])
    for _ in range(d["reweightings"]):
        theta = spsolve((bt_b + f_op.T @ sp.diags(weight) @ f_op).tocsc(), bt_c - f_op.T @ (weight * f_off))
        jump = np.abs(f_op @ theta + f_off)
        weight = penalty / np.maximum(jump, d["eps_1pm"])
    hold = np.where(jump < d["fused_1pm"], penalty / d["eps_1pm"], d["relax"] * weight)
    return spsolve((bt_b + f_op.T @ sp.diags(hold) @ f_op).tocsc(), bt_c - f_op.T @ (hold * f_off))


def fit_centre_line(x_m, y_m, *, noise_m: float, penalty_m: float | None = None) -> CentreLineFit:
    """Fit heading and curvature to a closed centre line's points (see the module docstring).

    Parameters
    ----------
    x_m, y_m : array_like, shape (n,)
        Distinct points of a closed line, first point not repeated [m].
    noise_m : float
        Standard deviation of the points about the true line [m] (``smoothing_m`` of the readers).
    penalty_m : float, optional
        Price of a curvature jump [m] (default ``CURVATURE_DEFAULTS["penalty_m"]``).

    Returns
    -------
    CentreLineFit
    """
    import scipy.sparse as sp

    d = CURVATURE_DEFAULTS
    penalty = d["penalty_m"] if penalty_m is None else float(penalty_m)
    x, y = np.asarray(x_m, float), np.asarray(y_m, float)
    sigma = max(float(noise_m), d["noise_floor_m"])
    chord, phi, winding = _chord_data(x, y)
    wrap = 2 * math.pi * winding
    arc = chord.copy()
    node = max(d["min_node_m"], d["node_fraction"] * float(np.median(chord)))
    for _ in range(2):
        point_s = np.concatenate([[0.0], np.cumsum(arc)])
        length = float(point_s[-1])
        m = max(8, int(round(length / node)))
        g = length / m
        a_op, b_off = _mean_heading_operator(point_s[:-1], arc, m, g, wrap, d["samples_per_chord"])
        w = arc / (math.sqrt(2.0) * sigma)
        b_op = sp.diags(w) @ a_op
        c = w * (phi - b_off)
        diff = sp.eye(m, k=1, format="csr") + sp.eye(m, k=-(m - 1), format="csr") - sp.identity(m, format="csr")
        step = np.zeros(m)
        step[-1] = wrap
        f_op = (diff @ diff / g).tocsr()  # curvature jumps between node intervals [1/m]
        f_off = diff @ step / g
        theta = _solve_heading((b_op.T @ b_op).tocsc(), b_op.T @ c, f_op, f_off, penalty, d)
        fit = CentreLineFit(length, g, theta, winding, point_s[:-1], 0.0)
        beta = np.abs(fit.heading(point_s[1:]) - fit.heading(point_s[:-1]))
        along = np.cos(phi - (a_op @ theta + b_off))  # the chord's share along the fitted line
        arc = chord * along * np.where(beta > 1e-9, (beta / 2) / np.sin(np.maximum(beta, 1e-9) / 2), 1.0)
    resid = arc * (phi - (a_op @ theta + b_off))
    return CentreLineFit(length, g, theta, winding, point_s[:-1], float(np.sqrt(np.mean(resid**2))))


def centre_line_positions(fit: CentreLineFit, x_m, y_m, s_m):
    """Positions of the fitted line at ``s_m`` [m]: its heading integrated, placed on the points.

    The integrated line is shifted to the points' mean offset and its closing gap (noise) spread
    linearly along the lap.
    """
    th = np.append(fit.heading_rad, fit.heading_rad[0] + 2 * math.pi * fit.winding)
    g = fit.node_m
    dth = np.diff(th)
    small = np.abs(dth) < 1e-9
    safe = np.where(small, 1.0, dth)
    ex = np.where(small, g * np.cos(th[:-1]), g * (np.sin(th[1:]) - np.sin(th[:-1])) / safe)
    ey = np.where(small, g * np.sin(th[:-1]), -g * (np.cos(th[1:]) - np.cos(th[:-1])) / safe)
    grid = np.arange(len(th)) * g
    px = np.concatenate([[0.0], np.cumsum(ex)])
    py = np.concatenate([[0.0], np.cumsum(ey)])

    def at(s):
        s = np.mod(np.asarray(s, float), fit.length_m)
        j = np.minimum((s / g).astype(int), len(dth) - 1)
        u = s - grid[j]
        kap = dth[j] / g
        th_s = th[j] + kap * u
        flat = np.abs(kap * u) < 1e-9
        kk = np.where(flat, 1.0, kap)
        dx = np.where(flat, u * np.cos(th[j]), (np.sin(th_s) - np.sin(th[j])) / kk)
        dy = np.where(flat, u * np.sin(th[j]), -(np.cos(th_s) - np.cos(th[j])) / kk)
        frac = s / fit.length_m
        return px[j] + dx - frac * closing[0], py[j] + dy - frac * closing[1]

    closing = (px[-1], py[-1])
    qx, qy = at(fit.point_s_m)
    ox = float(np.mean(np.asarray(x_m) - qx))
    oy = float(np.mean(np.asarray(y_m) - qy))
    sx, sy = at(s_m)
    return sx + ox, sy + oy
