"""Closed circuits from a list of straights and constant-radius arcs (the shipped circuit's layout).

A layout is a sequence of ``("straight", length_m)`` and ``("arc", radius_m, angle_deg)`` (angle > 0
a left turn); the arcs must turn the heading by +-360 deg in all. Two straights of non-parallel
heading are named ``"closing"``: their lengths are solved (a 2 x 2 linear system: position is linear in
straight lengths once the headings are fixed) so that the line ends exactly where it started.
"""

from __future__ import annotations

import math

import numpy as np

from carparam.errors import StageError

__all__ = ["CARPARAM_PARK", "HAIRPINS", "STRAIGHTS", "SWEEPERS", "layout_centre_line", "layout_segments"]

#: "carparam park": the project's own circuit (about 5 km, anticlockwise). Start/finish on the
#: main straight; the two "closing" straights get their lengths from the closure.
CARPARAM_PARK = (
    ("straight", "closing"),  # main straight (east)
    ("arc", 60.0, 90.0),  # T1: 90 deg left
    ("straight", 250.0),
    ("arc", 120.0, 45.0),  # T2-T3: fast S-bend
    ("arc", 120.0, -45.0),
    ("straight", "closing"),  # back straight (north)
    ("arc", 30.0, 120.0),  # T4: tight left hairpin
    ("straight", 700.0),
    ("arc", 80.0, -60.0),  # T5: medium right
    ("arc", 250.0, 60.0),  # T6: fast left sweeper
    ("straight", 500.0),
    ("arc", 40.0, 30.0),  # T7-T8: chicane
    ("arc", 40.0, -30.0),
    ("straight", 200.0),
    ("arc", 45.0, 90.0),  # T9: 90 deg left
    ("straight", 600.0),
    ("arc", 150.0, 60.0),  # T10: long final corner onto the main straight
)


def _walk(segments, lengths, step):
    x, y, h = [0.0], [0.0], 0.0
    k = 0
    for seg in segments:
        if seg[0] == "straight":
            length = lengths[k] if seg[1] == "closing" else seg[1]
            k += seg[1] == "closing"
            n = max(1, int(math.ceil(length / step)))
            for _i in range(1, n + 1):
                x.append(x[-1] + length / n * math.cos(h))
                y.append(y[-1] + length / n * math.sin(h))
        else:
            r, ang = seg[1], math.radians(seg[2])
            n = max(1, int(math.ceil(r * abs(ang) / step)))
            for _i in range(1, n + 1):
                dh = ang / n
                chord = 2 * r * math.sin(abs(dh) / 2)
                x.append(x[-1] + chord * math.cos(h + dh / 2))
                y.append(y[-1] + chord * math.sin(h + dh / 2))
                h += dh
    return np.array(x), np.array(y), h


def _variant(changes):
    return tuple(changes.get(i, seg) for i, seg in enumerate(CARPARAM_PARK))


#: carparam park with a 600 m and a 1100 m straight, a 15 m and a 10 m hairpin (racing-line benchmark)
#: a loop of known radii for the curvature and racing-line tests: 15 m hairpin, 30 m both ways, 50 m
HAIRPINS = (
    ("straight", "closing"),
    ("arc", 30.0, 90.0),
    ("straight", "closing"),
    ("arc", 15.0, 180.0),
    ("straight", 150.0),
    ("arc", 30.0, -90.0),
    ("arc", 50.0, 180.0),
)

STRAIGHTS = _variant(
    {2: ("straight", 600.0), 6: ("arc", 15.0, 120.0), 7: ("straight", 1100.0), 14: ("arc", 10.0, 90.0)}
)
#: carparam park with a 60 m S-bend, 300 m and 200 m sweepers and a 25 m +-40 deg chicane
SWEEPERS = _variant(
    {
        3: ("arc", 60.0, 45.0),
        4: ("arc", 60.0, -45.0),
        9: ("arc", 300.0, 60.0),
        11: ("arc", 25.0, 40.0),
        12: ("arc", 25.0, -40.0),
        16: ("arc", 200.0, 60.0),
    }
)


def layout_segments(segments=CARPARAM_PARK) -> list:
    """The layout with the two closing straights' lengths solved [m]."""
    turn = sum(s[2] for s in segments if s[0] == "arc")
    if abs(abs(turn) - 360.0) > 1e-9:
        raise StageError(f"layout arcs turn {turn} deg; expected +-360 deg")
    closing = [i for i, s in enumerate(segments) if s[0] == "straight" and s[1] == "closing"]
    if len(closing) != 2:
        raise StageError(f"{len(closing)} closing straights; expected 2")
    # the end point is affine in the two lengths: e = e0 + A l (exact arcs: chord steps are exact)
    e0 = np.array(_walk(segments, [0.0, 0.0], 1e9)[:2])[:, -1]
    e1 = np.array(_walk(segments, [1.0, 0.0], 1e9)[:2])[:, -1] - e0
    e2 = np.array(_walk(segments, [0.0, 1.0], 1e9)[:2])[:, -1] - e0
    lengths = np.linalg.solve(np.column_stack([e1, e2]), -e0)
    if np.any(lengths <= 0):
        raise StageError(f"closing straights {lengths.round(1)} m; expected positive lengths (change the layout)")
    out = list(segments)
    for i, length in zip(closing, lengths):
        out[i] = ("straight", float(length))
    return out


def layout_centre_line(segments=CARPARAM_PARK, *, step_m: float = 5.0):
    """Centre-line points (x, y) [m] of a closed layout, about ``step_m`` apart, first point not repeated."""
    segs = layout_segments(segments)
    x, y, _ = _walk(segs, [], step_m)
    if math.hypot(x[-1] - x[0], y[-1] - y[0]) > 1e-6:
        raise StageError("layout does not close")
    return x[:-1], y[:-1]


def centre_line_csv(segments=CARPARAM_PARK, *, step_m: float = 5.0, half_width_m: float = 6.0) -> str:
    """The layout as a TUMFTM-format centre-line CSV text (``# x_m,y_m,w_tr_right_m,w_tr_left_m``)."""
    x, y = layout_centre_line(segments, step_m=step_m)
    lines = ["# x_m,y_m,w_tr_right_m,w_tr_left_m"]
    lines += [f"{a:.4f},{b:.4f},{half_width_m:.3f},{half_width_m:.3f}" for a, b in zip(x, y)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # python -m carparam.laptime.layout data/tracks/carparam_park.csv
    import sys

    from carparam.io.atomic import atomic_write_text

    atomic_write_text(sys.argv[1], centre_line_csv())
