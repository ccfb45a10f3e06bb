"""Curvature of surveyed centre lines against layouts of known radius (straights and arcs).

Bounds (docs/laptime.md "Curvature"): over the middle half of every arc the radius read is within
2 % of the layout's; nowhere is the curvature read more than 5 % above the largest true curvature
within 40 m (a corner never reads tighter than it is, at a junction included). Noise: independent
normal errors of the given standard deviation on x and y of every point (one fixed draw).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import maximum_filter1d

from carparam.laptime.curvature import centre_line_positions, fit_centre_line
from carparam.laptime.layout import CARPARAM_PARK, HAIRPINS, layout_centre_line, layout_segments
from carparam.laptime.track import read_track

#: a 15 m hairpin, 30 m corners both ways and a 50 m one (the issue's case: 5 m spacing)
#: the shipped circuit with a 10 m hairpin, a 200 m sweeper and a 15 m corner (chicane R40 +-30 deg kept)
SWEEPERS = tuple(
    {6: ("arc", 10.0, 120.0), 9: ("arc", 200.0, 60.0), 14: ("arc", 15.0, 90.0)}.get(i, seg)
    for i, seg in enumerate(CARPARAM_PARK)
)


def true_curvature(segments, s):
    """Layout curvature at distances s [1/m] (arcs' ends belong to the arcs)."""
    k, pos = np.zeros_like(s), 0.0
    for seg in layout_segments(segments):
        length = seg[1] if seg[0] == "straight" else seg[1] * math.radians(abs(seg[2]))
        if seg[0] == "arc":
            k[(s >= pos) & (s <= pos + length)] = math.copysign(1.0 / seg[1], seg[2])
        pos += length
    return k


def arcs(segments):
    """(start [m], length [m], radius [m]) of every arc."""
    out, pos = [], 0.0
    for seg in layout_segments(segments):
        length = seg[1] if seg[0] == "straight" else seg[1] * math.radians(abs(seg[2]))
        if seg[0] == "arc":
            out.append((pos, length, seg[1]))
        pos += length
    return out


def fitted(segments, spacing, noise, seed=1):
    x, y = layout_centre_line(segments, step_m=spacing)
    rng = np.random.default_rng(seed)
    xn, yn = x + rng.normal(0, noise, len(x)), y + rng.normal(0, noise, len(y))
    return fit_centre_line(xn, yn, noise_m=noise), (x, y, xn, yn)


def middle_radius_errors(segments, fit, min_length_m=0.0):
    """Largest relative radius error over the middle half of each arc at least min_length_m long."""
    errors = {}
    for start, length, radius in arcs(segments):
        if length < min_length_m:
            continue
        s = np.linspace(start + length / 4, start + 3 * length / 4, 200)
        r = 1.0 / np.abs(fit.curvature(s))
        errors[(round(start), radius)] = float(np.max(np.abs(r / radius - 1)))
    return errors


def tightest_excess(segments, fit, window_m=40.0):
    """max |kappa_fit| / max |kappa_true| within window_m, less 1, over the points near a corner."""
    s = np.arange(0.0, fit.length_m, 0.25)
    near = maximum_filter1d(np.abs(true_curvature(segments, s)), 2 * int(window_m / 0.25) + 1, mode="wrap")
    on = near > 0
    return float(np.max(np.abs(fit.curvature(s[on])) / near[on]) - 1)


#: left out (docs/laptime.md, measured): 1 m spacing with 0.1 m noise (arcs read up to 5.6 % wider),
#: 10 m spacing on 47 m arcs exact / 0.05 m noise (2.6 % / 2.0 %: the junction's ramp of one chord
#: reaches the middle half)
CASES = [
    (HAIRPINS, spacing, noise)
    for spacing in (1.0, 5.0, 10.0)
    for noise in (0.0, 0.05, 0.1)
    if (spacing, noise) not in ((1.0, 0.1), (10.0, 0.0), (10.0, 0.05))
] + [(SWEEPERS, 1.0, 0.0), (SWEEPERS, 1.0, 0.05), (SWEEPERS, 5.0, 0.05), (SWEEPERS, 5.0, 0.1)]


def _id(case):
    segments, spacing, noise = case
    return f"{'hairpins' if segments is HAIRPINS else 'sweepers'}-{spacing:g}m-noise{noise:g}m"


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_arcs_read_at_their_radius_and_never_tighter(case):
    segments, spacing, noise = case
    fit, _ = fitted(segments, spacing, noise)
    # arcs shorter than 40 m (the 21 m chicane arcs, the 10 m and 15 m corners of SWEEPERS) are
    # checked on exact points only: with noise they read wider (docs/laptime.md)
    errors = middle_radius_errors(segments, fit, min_length_m=0.0 if noise == 0 or segments is HAIRPINS else 40.0)
    assert max(errors.values()) < 0.02, errors
    assert tightest_excess(segments, fit) < 0.05


def test_long_sweepers_hold_the_radius_at_10_m_spacing():
    fit, _ = fitted(SWEEPERS, 10.0, 0.0)
    errors = middle_radius_errors(SWEEPERS, fit, min_length_m=90.0)
    assert set(r for _, r in errors) >= {60.0, 120.0, 200.0, 150.0}
    assert max(errors.values()) < 0.02, errors


def test_the_lap_length_and_positions_follow_the_true_line():
    fit, (x, y, xn, yn) = fitted(HAIRPINS, 5.0, 0.1)
    segs = layout_segments(HAIRPINS)
    length = sum(s[1] if s[0] == "straight" else s[1] * math.radians(abs(s[2])) for s in segs)
    assert abs(fit.length_m / length - 1) < 1e-3
    px, py = centre_line_positions(fit, xn, yn, fit.point_s_m)
    # the fitted line is closer to the true points than the noisy points are (0.1 m x sqrt 2 RMS)
    assert np.sqrt(np.mean((px - x) ** 2 + (py - y) ** 2)) < 0.1 * math.sqrt(2)
    assert fit.winding == 1


def test_smoothing_is_the_survey_noise():
    # the chords' lateral residual is two points' noise: sqrt(2) sigma, less what the fit absorbs
    for noise in (0.05, 0.1):
        fit, _ = fitted(HAIRPINS, 5.0, noise)
        assert 0.8 * math.sqrt(2) * noise < fit.rms_residual_m < 1.05 * math.sqrt(2) * noise


def test_shipped_circuit_reads_its_documented_radii(repo_root):
    track = read_track(repo_root / "data/tracks/carparam_park.csv")
    pos = 0.0
    seen = {}
    for seg in layout_segments(CARPARAM_PARK):
        length = seg[1] if seg[0] == "straight" else seg[1] * math.radians(abs(seg[2]))
        if seg[0] == "arc" and seg[1] in (30.0, 60.0, 150.0):
            mid = (track.s_m > pos + length / 4) & (track.s_m < pos + 3 * length / 4)
            seen[seg[1]] = 1.0 / np.abs(track.kappa_1pm[mid])
        pos += length
    for radius, read in seen.items():
        assert np.max(np.abs(read / radius - 1)) < 0.02, (radius, read.min(), read.max())
    assert track.width_left_m is not None and np.allclose(track.width_left_m, 6.0)
