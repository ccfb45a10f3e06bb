"""Synthetic aero map and logged lap of the reference car (an F3-class single-seater).

No real public 5-D racing aero map exists, so the reference car's map is SYNTHETIC: closed-form
functions shaped like a single-seater's map (see ``docs/aero.md``), sampled on a moderate grid and
written, rounded to 5 significant digits, as the ``<aero>`` element of
``data/cars/f3-ref/vehicle.xml``. Coefficients are C*A [m2] (force = q * C*A with
q = rho v^2 / 2); Cmx is the rolling moment over q [m3].

Shape:

- total downforce ClA = Czf + Czr peaks (3.2 m2) at FRH 18 mm, RRH 62 mm and falls off
  quadratically across the ride-height plane, with a rake cross term;
- the front share (balance) moves with ride heights: about 40 % at the peak, more front with a
  lower front and a higher rear;
- a front stall below about 9 mm front ride height (front downforce drops about 40 %);
- downforce falls quadratically with yaw, roll and steer; Cx grows with downforce (induced drag)
  and quadratically with yaw, roll and steer: CdA about 1.08 m2 at the peak;
- Cyf, Cyr and Cmx are odd in yaw, roll and steer; Cx, Czf, Czr even in each.

The GT-class reference car ``gt-ref`` has its own shape (:data:`GT_SHAPE`: low downforce, more
drag, a flatter ride-height response, no front stall inside the grid) and logged lap
(:data:`GT_LAP`) on the same grid layout; ``--car gt-ref`` selects them (:data:`CARS`).

Command line::

    python -m refcar.aeromap            # write <aero> into data/cars/f3-ref/vehicle.xml
    python -m refcar.aeromap --print    # print the element
    python -m refcar.aeromap --lap      # write data/cars/f3-ref/logged_lap.csv
    python -m refcar.aeromap --car gt-ref [--lap]   # the same for data/cars/gt-ref
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import numpy as np

from carparam.aero.defaults import INPUT_NAMES, OUTPUT_NAMES, OUTPUT_UNITS
from carparam.aero.maps import AeroMap, interpolate_map, read_aero_map, validate_map

DEG = math.pi / 180.0
MM = 1.0e-3

#: Grid of the reference car's map, in XML units (mm, deg). 8 x 8 x 5 x 5 x 5 = 8,000 nodes.
GRID_XML: dict[str, tuple[str, list[float]]] = {
    "front_ride_height": ("mm", [6, 12, 18, 24, 30, 36, 42, 48]),
    "rear_ride_height": ("mm", [20, 30, 40, 50, 60, 70, 80, 90]),
    "yaw_angle": ("deg", [-6, -3, 0, 3, 6]),
    "roll_angle": ("deg", [-3, -1.5, 0, 1.5, 3]),
    "steer_angle": ("deg", [-10, -5, 0, 5, 10]),
}
_TO_SI = {"mm": MM, "deg": DEG}

#: Parameters of the synthetic shape (SI).
SHAPE = {
    "cla_peak_m2": 3.2,
    "frh_peak_m": 0.018,
    "rrh_peak_m": 0.062,
    "frh_scale_m": 0.030,
    "rrh_scale_m": 0.040,
    "frh_quad": 0.25,
    "rrh_quad": 0.22,
    "cross": 0.10,
    "balance_peak": 0.40,
    "balance_per_frh": -3.0,
    "balance_per_rrh": 1.2,  # [1/m]
    "stall_frh_m": 0.009,
    "stall_width_m": 0.0015,
    "stall_front": 0.40,
    "stall_rear": 0.12,
    "front_yaw": 8.0,
    "front_roll": 10.0,
    "front_steer": 1.5,  # downforce loss per rad^2
    "rear_yaw": 5.0,
    "rear_roll": 6.0,
    "rear_steer": 0.5,
    "cd0_m2": 0.70,
    "induced": 0.12,
    "cx_yaw": 1.5,
    "cx_roll": 0.3,
    "cx_steer": 0.8,
    "cyf_yaw": 1.1,
    "cyf_roll": 0.25,
    "cyf_steer": 0.5,
    "cyr_yaw": 1.9,
    "cyr_roll": -0.15,
    "cyr_steer": 0.1,
    "cy_cubic": -2.0,
    "cmx_height_m": 0.30,
    "cmx_roll_m": 0.35,
}


#: Shape of the GT-class reference car ``gt-ref`` (SI): ClA about 1.0 m2 (a GT car's low downforce,
#: 42 % front), CdA about 0.86 m2, a broad optimum at FRH 30 mm / RRH 65 mm with a weaker
#: ride-height and attitude response (a splitter and a flat floor, not a single-seater's wings and
#: underfloor) and a mild front stall below about 5 mm front ride height (outside the grid's use).
GT_SHAPE = SHAPE | {
    "cla_peak_m2": 1.0,
    "frh_peak_m": 0.030,
    "rrh_peak_m": 0.065,
    "frh_scale_m": 0.040,
    "rrh_scale_m": 0.050,
    "frh_quad": 0.12,
    "rrh_quad": 0.10,
    "cross": 0.05,
    "balance_peak": 0.42,
    "balance_per_frh": -2.0,
    "balance_per_rrh": 0.8,
    "stall_frh_m": 0.005,
    "stall_front": 0.20,
    "stall_rear": 0.05,
    "front_yaw": 5.0,
    "front_roll": 6.0,
    "front_steer": 1.0,
    "rear_yaw": 3.0,
    "rear_roll": 4.0,
    "rear_steer": 0.3,
    "cd0_m2": 0.78,
    "induced": 0.08,
    "cx_yaw": 1.8,
    "cx_roll": 0.4,
    "cx_steer": 0.6,
    "cyf_yaw": 1.6,
    "cyr_yaw": 2.4,
    "cmx_height_m": 0.45,
}


def grid_si() -> dict:
    """Axes of the reference map in SI units (m, rad)."""
    return {n: np.array(v, dtype=float) * _TO_SI[u] for n, (u, v) in GRID_XML.items()}


def synthetic_coefficients(frh_m, rrh_m, yaw_rad, roll_rad, steer_rad, shape: dict = SHAPE) -> dict:
    """Closed-form synthetic aero coefficients of the reference car (broadcasting arrays).

    Parameters
    ----------
    frh_m, rrh_m : array_like
        Front and rear ride height [m].
    yaw_rad, roll_rad, steer_rad : array_like
        Yaw, roll and front road-wheel steer angle [rad].
    shape : dict
        Shape parameters (default :data:`SHAPE`).

    Returns
    -------
    dict
        ``Cx, Czf, Czr, Cyf, Cyr`` [m2] and ``Cmx`` [m3].
    """
    s = shape
    frh, rrh = np.asarray(frh_m, float), np.asarray(rrh_m, float)
    yaw, roll, steer = np.asarray(yaw_rad, float), np.asarray(roll_rad, float), np.asarray(steer_rad, float)
    df = (frh - s["frh_peak_m"]) / s["frh_scale_m"]
    dr = (rrh - s["rrh_peak_m"]) / s["rrh_scale_m"]
    plane = 1.0 - s["frh_quad"] * df**2 - s["rrh_quad"] * dr**2 + s["cross"] * df * dr
    cla = s["cla_peak_m2"] * plane
    balance = (
        s["balance_peak"]
        + s["balance_per_frh"] * (frh - s["frh_peak_m"])
        + s["balance_per_rrh"] * (rrh - s["rrh_peak_m"])
    )
    stall = 1.0 / (1.0 + np.exp((frh - s["stall_frh_m"]) / s["stall_width_m"]))
    front_att = 1.0 - s["front_yaw"] * yaw**2 - s["front_roll"] * roll**2 - s["front_steer"] * steer**2
    rear_att = 1.0 - s["rear_yaw"] * yaw**2 - s["rear_roll"] * roll**2 - s["rear_steer"] * steer**2
    czf = cla * balance * (1.0 - s["stall_front"] * stall) * front_att
    czr = cla * (1.0 - balance) * (1.0 - s["stall_rear"] * stall) * rear_att
    cz = czf + czr
    cx = s["cd0_m2"] + s["induced"] * cz + s["cx_yaw"] * yaw**2 + s["cx_roll"] * roll**2 + s["cx_steer"] * steer**2
    gain = 0.85 + 0.15 * cz / s["cla_peak_m2"]  # side force grows a little with floor load
    cyf = gain * (s["cyf_yaw"] * yaw + s["cy_cubic"] * yaw**3 + s["cyf_roll"] * roll + s["cyf_steer"] * steer)
    cyr = gain * (s["cyr_yaw"] * yaw + s["cy_cubic"] * yaw**3 + s["cyr_roll"] * roll + s["cyr_steer"] * steer)
    cmx = -s["cmx_height_m"] * (cyf + cyr) + s["cmx_roll_m"] * roll * cz
    return {"Cx": cx, "Czf": czf, "Czr": czr, "Cyf": cyf, "Cyr": cyr, "Cmx": cmx}


def _round_sig(x: np.ndarray, digits: int = 5) -> np.ndarray:
    """Round to ``digits`` significant digits (what the XML stores)."""
    return np.array([float(f"{v:.{digits}g}") for v in np.ravel(x)]).reshape(np.shape(x))


def make_reference_map(*, digits: int = 5, shape: dict = SHAPE) -> AeroMap:
    """The reference car's synthetic map on :data:`GRID_XML`, rounded as stored in the XML.

    Parameters
    ----------
    digits : int
        Significant digits of table values.
    shape : dict
        Shape parameters (:data:`SHAPE`, the F3-class car; :data:`GT_SHAPE`, the GT-class car).

    Returns
    -------
    AeroMap
        Axes [m, rad] and tables [m2, Cmx m3] exactly as read back from the written XML.
    """
    axes = grid_si()
    mesh = np.meshgrid(*[axes[n] for n in INPUT_NAMES], indexing="ij")
    frh, rrh, yaw, roll, steer = mesh
    coeffs = synthetic_coefficients(frh, rrh, yaw, roll, steer, shape=shape)
    tables = {n: _round_sig(coeffs[n], digits) for n in OUTPUT_NAMES}
    for n in ("Cyf", "Cyr", "Cmx"):
        tables[n][np.abs(tables[n]) < 1e-12] = 0.0
    # exact SI values of the XML's mm/deg numbers (as the reader computes them)
    return AeroMap(axes=axes, tables=tables, source="synthetic")


def aero_element_text(
    aero_map: AeroMap | None = None, *, digits: int = 5, indent: str = "  ", car_class: str = "F3-class"
) -> str:
    """The ``<aero>`` element (axes in mm/deg, tables flattened row-major, 25 values a line).

    Parameters
    ----------
    aero_map : AeroMap, optional
        Default :func:`make_reference_map`. Its axes must be :data:`GRID_XML` (mm / deg written).
    digits : int
        Significant digits of table values.
    indent : str
        Indentation of the element in the vehicle file.
    car_class : str
        The car's class, named in the element's comment.
    """
    m = aero_map if aero_map is not None else make_reference_map(digits=digits)
    i1, i2 = indent + "  ", indent + "    "
    lines = [
        f'{indent}<aero source="synthetic" order="row-major; last axis (steer_angle) fastest">',
        f"{i1}<!-- SYNTHETIC aero map of the reference {car_class} car, generated by "
        f"'python -m refcar.aeromap' (closed-form shape, see docs/aero.md). Coefficients are C*A "
        f"[m2] (force = q C*A), Cmx in m3 (moment = q Cmx). Czf/Czr > 0 = downforce. -->",
    ]
    for name, (unit, values) in GRID_XML.items():
        lines.append(f'{i1}<axis name="{name}" unit="{unit}">{" ".join(f"{v:g}" for v in values)}</axis>')
    row = m.shape[3] * m.shape[4]
    for name in OUTPUT_NAMES:
        flat = np.ravel(m.tables[name])
        body = "\n".join(i2 + " ".join(f"{v:.{digits}g}" for v in flat[k : k + row]) for k in range(0, flat.size, row))
        lines.append(f'{i1}<table name="{name}" unit="{OUTPUT_UNITS[name]}">\n{body}\n{i1}</table>')
    lines.append(f"{indent}</aero>")
    return "\n".join(lines)


def write_aero_element(vehicle_xml, text: str | None = None) -> None:
    """Replace the ``<aero>`` element of the vehicle file (or insert it before ``</vehicle>``).

    Only the element's text changes: one exact string replacement in the file.
    """
    path = Path(vehicle_xml)
    text = text if text is not None else aero_element_text()
    src = path.read_text()
    found = list(re.finditer(r"[ \t]*<aero[\s>].*?</aero>", src, flags=re.S))
    if len(found) > 1:
        raise ValueError(f"{path}: {len(found)} <aero> elements; expected at most one")
    if found:
        new = src[: found[0].start()] + text + src[found[0].end() :]
    else:
        if src.count("</vehicle>") != 1:
            raise ValueError(
                f"{path}: no <aero> element and {src.count('</vehicle>')} '</vehicle>' tags; "
                "expected exactly one to insert before"
            )
        new = src.replace("</vehicle>", text + "\n</vehicle>")
    path.write_text(new)


def fmu_build_inputs(axes: dict, tables: dict) -> tuple[dict, dict]:
    """Start values and generated C sources of the aero-map FMU (``src/refcar/fmus/aero_map``).

    Parameters
    ----------
    axes : dict of str to array_like
        Map axes in SI units, in the order of ``INPUT_NAMES`` [m, m, rad, rad, rad].
    tables : dict of str to array_like
        Map tables of the grid's shape [m2; Cmx m3].

    Returns
    -------
    start_values : dict
        Start values for ``build_fmu`` (inputs start at the map centre).
    generated_sources : dict
        ``{"aero_table.c": C text}``: the axes and the node-major table, printed exactly
        (17 significant digits).
    """
    validate_map(axes, tables)
    ax = [np.asarray(axes[n], dtype=float) for n in INPUT_NAMES]
    values = np.stack([np.asarray(tables[n], dtype=float) for n in OUTPUT_NAMES], axis=-1).reshape(-1)

    def c_list(v):
        items = [repr(float(x)) for x in v]
        return ",\n".join(", ".join(items[k : k + 6]) for k in range(0, len(items), 6))

    parts = [
        "/* generated by refcar.aeromap.fmu_build_inputs: the aero map, do not edit */",
        '#include "aero_table.h"',
        "",
        f"const int AERO_AXIS_LEN[AERO_NUM_AXES] = {{{', '.join(str(a.size) for a in ax)}}};",
    ]
    for k, (n, a) in enumerate(zip(INPUT_NAMES, ax)):
        parts.append(f"static const double axis_{k}[{a.size}] = {{ /* {n} */\n{c_list(a)}}};")
    parts.append(
        "const double *const AERO_AXIS[AERO_NUM_AXES] = {" + ", ".join(f"axis_{k}" for k in range(len(ax))) + "};"
    )
    parts.append(
        f"const double AERO_TABLE[{values.size}] = {{ /* Cx Czf Czr Cyf Cyr Cmx per node */\n{c_list(values)}}};"
    )
    start_values = {n: float(0.5 * (a[0] + a[-1])) for n, a in zip(INPUT_NAMES, ax)}
    return start_values, {"aero_table.c": "\n".join(parts) + "\n"}


def aero_map_hook(car, vehicle, tyres) -> tuple[dict, dict]:
    """``refcar.build`` hook of the aero-map FMU: the map from the car's vehicle XML ``<aero>``.

    The element is found through the vehicle mapping's ``[groups] aero`` (the same element the
    aero stages read); start values and the generated table come from :func:`fmu_build_inputs`.

    Parameters
    ----------
    car : carparam.io.car.CarConfig
        The car (its ``vehicle_xml`` names the file in messages).
    vehicle : carparam.io.vehicle.VehicleParameters
        The car's vehicle parameters.
    tyres : dict
        Unused (the hook signature of ``refcar.build``).

    Returns
    -------
    start_values, generated_sources : dict
    """
    from carparam.aero.maps import parse_aero_element

    aero_map = parse_aero_element(vehicle.group("aero"), path=str(car.vehicle_xml))
    return fmu_build_inputs(aero_map.axes, aero_map.tables)


def register_experiments(register) -> None:
    """Hook for ``refcar.build``: experiment ``aero_map`` -> model ``aero_map``."""
    register("aero_map", "aero_map", aero_map_hook)


# ---------------------------------------------------------------- logged lap (synthetic)

#: Synthetic circuit: (length [m], curvature [1/m]; > 0 left-hand) segments of about 3.1 km.
CIRCUIT = [
    (600, 0.0),
    (90, 1 / 22),
    (250, 0.0),
    (220, 1 / 160),
    (150, 0.0),
    (120, -1 / 45),
    (80, 0.0),
    (130, 1 / 60),
    (400, 0.0),
    (70, -1 / 25),
    (200, 0.0),
    (260, 1 / 250),
    (180, -1 / 120),
    (120, 0.0),
    (110, 1 / 35),
    (160, 0.0),
    (90, -1 / 30),
    (250, 0.0),
]
LAP = {
    "a_lat_g": 2.3,
    "a_acc_g": 0.9,
    "a_brake_g": 2.0,
    "v_max_mps": 72.0,
    "sample_hz": 20.0,
    "wheelbase_m": 2.9,
    "understeer_rad_per_g": 0.004,
    "frh_static_mm": 32.0,
    "rrh_static_mm": 72.0,
    "frh_aero_mm": 12.0,
    "rrh_aero_mm": 14.0,
    "frh_pitch_mm_per_g": 2.0,
    "rrh_pitch_mm_per_g": -3.0,
    "bump_mm": 0.8,
    "roll_deg_per_g": 0.9,
    "yaw_deg_per_g": 1.0,
    "yaw_lowspeed_mps": 25.0,
    "noise_cx_m2": 0.006,
    "noise_cz_m2": 0.02,
    "seed": 7,
}


#: Logged lap of the GT-class car: lower cornering, traction and braking limits and top speed, higher
#: static ride heights that move less with speed (low downforce, stiffer springs per downforce),
#: more roll per g.
GT_LAP = LAP | {
    "a_lat_g": 1.5,
    "a_acc_g": 0.6,
    "a_brake_g": 1.4,
    "v_max_mps": 65.0,
    "wheelbase_m": 2.65,
    "frh_static_mm": 34.0,
    "rrh_static_mm": 62.0,
    "frh_aero_mm": 3.0,
    "rrh_aero_mm": 4.0,
    "frh_pitch_mm_per_g": 4.0,
    "rrh_pitch_mm_per_g": -5.0,
    "roll_deg_per_g": 1.4,
}

#: car id -> (shape, logged lap, class named in the files' comments) of each reference car's synthetic aero
CARS = {"f3-ref": (SHAPE, LAP, "F3-class"), "gt-ref": (GT_SHAPE, GT_LAP, "GT-class")}


def lap_inputs(lap: dict = LAP) -> dict:
    """Time traces of the five aero inputs over one synthetic lap (SI units).

    A point-mass speed profile (lateral, traction and braking limits) over :data:`CIRCUIT`;
    ride heights fall with speed squared (aero load) and pitch with longitudinal acceleration,
    roll and yaw follow lateral acceleration, steer the curvature plus an understeer term.
    """
    g = 9.81
    ds = 1.0
    kappa = np.concatenate([np.full(int(length / ds), k) for length, k in CIRCUIT])
    n = kappa.size
    v_corner = np.minimum(lap["v_max_mps"], np.sqrt(lap["a_lat_g"] * g / np.maximum(np.abs(kappa), 1e-9)))
    v = v_corner.copy()
    for _ in range(2):  # periodic lap: two passes settle the start/finish
        for i in range(1, n):  # traction limit, falling with speed (drag)
            a = lap["a_acc_g"] * g * max(0.2, 1.0 - (v[i - 1] / lap["v_max_mps"]) ** 2)
            v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * a * ds))
        v[0] = min(v[0], v[-1])
        for i in range(n - 2, -1, -1):  # braking limit
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * lap["a_brake_g"] * g * ds))
        v[-1] = min(v[-1], v[0])
    t_s = np.concatenate([[0.0], np.cumsum(2 * ds / (v[1:] + v[:-1]))])
    t = np.arange(0.0, t_s[-1], 1.0 / lap["sample_hz"])
    speed = np.interp(t, t_s, v)
    kap = np.interp(t, t_s, kappa)
    ax_g = np.gradient(speed, t) / g
    ay_g = speed**2 * kap / g
    rng = np.random.default_rng(lap["seed"])

    def bumps():
        w = rng.normal(size=t.size)
        k = np.exp(-0.5 * (np.arange(-10, 11) / 3.0) ** 2)
        w = np.convolve(w, k / np.sqrt(np.sum(k**2)), mode="same")
        return lap["bump_mm"] * w

    vr = (speed / lap["v_max_mps"]) ** 2
    frh_mm = lap["frh_static_mm"] - lap["frh_aero_mm"] * vr + lap["frh_pitch_mm_per_g"] * ax_g + bumps()
    rrh_mm = lap["rrh_static_mm"] - lap["rrh_aero_mm"] * vr + lap["rrh_pitch_mm_per_g"] * ax_g + bumps()
    roll_deg = -lap["roll_deg_per_g"] * ay_g  # left-hand corner (ay > 0): right side down
    yaw_deg = lap["yaw_deg_per_g"] * ay_g * (1.0 + lap["yaw_lowspeed_mps"] / np.maximum(speed, 10.0))
    steer_rad = lap["wheelbase_m"] * kap + lap["understeer_rad_per_g"] * ay_g
    return {
        "time": t,
        "speed": speed,
        "front_ride_height": np.clip(frh_mm, 12.5, 47.5) * MM,
        "rear_ride_height": np.clip(rrh_mm, 21.0, 89.0) * MM,
        "yaw_angle": np.clip(yaw_deg, -5.5, 5.5) * DEG,
        "roll_angle": np.clip(roll_deg, -2.8, 2.8) * DEG,
        "steer_angle": np.clip(steer_rad, -9.5 * DEG, 9.5 * DEG),
    }


def make_logged_lap(aero_map: AeroMap, lap: dict = LAP):
    """Synthetic logged lap: the inputs of :func:`lap_inputs` run through the map plus noise.

    Returns
    -------
    pandas.DataFrame
        ``time`` [s], the five inputs [m, rad] and logged ``Cx, Czf, Czr`` [m2].
    """
    import pandas as pd

    tr = lap_inputs(lap)
    pts = np.column_stack([tr[n] for n in INPUT_NAMES])
    ref = interpolate_map(aero_map.axes, aero_map.tables, pts, names=("Cx", "Czf", "Czr"))
    rng = np.random.default_rng(lap["seed"] + 1)
    noise = rng.normal(size=ref.shape) * np.array([lap["noise_cx_m2"], lap["noise_cz_m2"], lap["noise_cz_m2"]])
    df = pd.DataFrame({"time": np.round(tr["time"], 4)})
    for n in INPUT_NAMES:
        df[n] = tr[n]
    for j, n in enumerate(("Cx", "Czf", "Czr")):
        df[n] = ref[:, j] + noise[:, j]
    return df


def write_logged_lap(path, aero_map: AeroMap, *, lap: dict = LAP, car: str = "f3-ref") -> None:
    """Write the synthetic logged lap CSV (``#`` comment header with units) of the car ``car``."""
    df = make_logged_lap(aero_map, lap)
    option = "" if car == "f3-ref" else f" --car {car}"
    header = (
        f"# SYNTHETIC logged lap of the reference {CARS[car][2]} car (python -m refcar.aeromap{option} --lap):\n"
        "# point-mass lap over a synthetic 3.1 km circuit, inputs run through the aero map of\n"
        f"# data/cars/{car}/vehicle.xml plus Gaussian measurement noise (Cx 0.006 m2, Cz 0.02 m2).\n"
        "# units: time s; front_ride_height, rear_ride_height m; yaw_angle, roll_angle, steer_angle rad;"
        " Cx, Czf, Czr m2\n"
    )
    Path(path).write_text(header + df.to_csv(index=False, float_format="%.6g"))


def main(argv=None) -> int:
    root = Path(__file__).resolve().parents[2]
    p = argparse.ArgumentParser(prog="python -m refcar.aeromap", description=__doc__.split("\n")[0])
    p.add_argument("--car", choices=sorted(CARS), default="f3-ref", help="which reference car's shape and lap")
    p.add_argument("--vehicle", help="vehicle XML (default: data/cars/<car>/vehicle.xml)")
    p.add_argument("--print", action="store_true", help="print the <aero> element instead of writing it")
    p.add_argument("--lap", action="store_true", help="write the logged lap CSV (map read from --vehicle)")
    p.add_argument("--lap-out", help="logged lap CSV (default: data/cars/<car>/logged_lap.csv)")
    a = p.parse_args(argv)
    shape, lap, car_class = CARS[a.car]
    vehicle = a.vehicle or str(root / f"data/cars/{a.car}/vehicle.xml")
    lap_out = a.lap_out or str(root / f"data/cars/{a.car}/logged_lap.csv")
    text = aero_element_text(make_reference_map(shape=shape), car_class=car_class)
    if a.print:
        print(text)
    elif a.lap:
        write_logged_lap(lap_out, read_aero_map(vehicle), lap=lap, car=a.car)
        print(f"wrote {lap_out}")
    else:
        write_aero_element(vehicle, text)
        print(f"wrote <aero> into {vehicle}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
