"""Vehicle-dynamics FMU of the reference car: build inputs (XML, .tir, kinematics -> C tables).

The model (``refcar/fmus/vehicle``, documented in ``docs/vehicle-model.md``) is the full car the
simplified double-track model is checked against. At build time this module

* takes the mass properties, spring/damper/heave/ARB rates, brakes and powertrain of the vehicle
  XML (SI, through the car's vehicle mapping) as FMU start values;
* tabulates the suspension kinematics of ``refcar.kinematics`` (the same linkage solver the
  suspension sweep FMU runs), not the fitted motion-ratio polynomials: per corner, over wheel travel
  x rack travel, the damper (= coil-over) compression and its exact derivative ``1 / MR``, the
  camber and steer change and the lateral motion of the contact point; per axle, over left x right
  travel, the heave spring and heave damper compressions and the ARB twist with their partial
  derivatives (second-order central differences). Bilinear interpolation in the FMU; a travel
  outside the table stops the run with a message naming the axle and the travel;
* bakes both tyres' MF5.2 coefficients, the engine map (:func:`refcar.acceleration.engine_map_header`)
  and the 5-D aero map (:func:`refcar.aeromap.fmu_build_inputs`) into generated sources.

What the XML does not describe stays at the model's documented defaults (clutch capacity, launch
control, controller gains); the run options of a manoeuvre are FMU start values set by
``carparam.stages.reference_manoeuvres``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = [
    "MODEL_DIR",
    "TYRE_KEYS",
    "TABLE_DEFAULTS",
    "kinematics_tables",
    "sprung_mass_properties",
    "tables_header",
    "vehicle_build_inputs",
    "vehicle_hook",
    "register_experiments",
]

MODEL_DIR = Path(__file__).resolve().parent / "fmus" / "vehicle"
AERO_HEADER = Path(__file__).resolve().parent / "fmus" / "aero_map" / "aero_table.h"

#: .tir coefficients the FMU's MF5.2 reads (pure and combined slip, camber, rolling resistance).
TYRE_KEYS = (
    "FNOMIN",
    "LFZO",
    "LGAX",
    "LGAY",
    "PCX1",
    "PDX1",
    "PDX2",
    "PDX3",
    "PEX1",
    "PEX2",
    "PEX3",
    "PEX4",
    "PKX1",
    "PKX2",
    "PKX3",
    "PHX1",
    "PHX2",
    "PVX1",
    "PVX2",
    "LCX",
    "LMUX",
    "LEX",
    "LKX",
    "LHX",
    "LVX",
    "PCY1",
    "PDY1",
    "PDY2",
    "PDY3",
    "PEY1",
    "PEY2",
    "PEY3",
    "PEY4",
    "PKY1",
    "PKY2",
    "PKY3",
    "PHY1",
    "PHY2",
    "PHY3",
    "PVY1",
    "PVY2",
    "PVY3",
    "PVY4",
    "LCY",
    "LMUY",
    "LEY",
    "LKY",
    "LHY",
    "LVY",
    "RBX1",
    "RBX2",
    "RCX1",
    "REX1",
    "REX2",
    "RHX1",
    "LXAL",
    "RBY1",
    "RBY2",
    "RBY3",
    "RCY1",
    "REY1",
    "REY2",
    "RHY1",
    "RHY2",
    "RVY1",
    "RVY2",
    "RVY3",
    "RVY4",
    "RVY5",
    "RVY6",
    "LYKA",
    "LVYKA",
    "QSY1",
    "QSY3",
    "QSY4",
    "LONGVL",
)
_EXTRA = ("R0", "CZ", "HAS_REFF", "BREFF", "DREFF", "FREFF")

#: Kinematics table resolution (one place): wheel-travel step and rack-travel step [m]; the ranges
#: are the XML's ``<sweep>`` ranges unless given.
TABLE_DEFAULTS = {"travel_step_m": 0.0025, "rack_step_m": 0.0055}

_CORNER_QUANTITIES = ("S", "DSDD", "CAMBER", "STEER", "DYCDD")
_AXLE_QUANTITIES = ("HS", "HSL", "HSR", "HDL", "HDR", "AT", "ATL", "ATR")


def _grid(lo: float, hi: float, step: float) -> np.ndarray:
    n = max(2, int(round((hi - lo) / step)) + 1)
    return np.linspace(lo, hi, n)


def kinematics_tables(
    axles: dict,
    *,
    travel_range_m: tuple[float, float] | None = None,
    rack_range_m: tuple[float, float] | None = None,
    travel_step_m: float = TABLE_DEFAULTS["travel_step_m"],
    rack_step_m: float = TABLE_DEFAULTS["rack_step_m"],
    tyre_radius_m: tuple[float, float] = (0.29, 0.29),
) -> dict:
    """Tabulate the reference kinematics for the vehicle FMU.

    Parameters
    ----------
    axles : dict of str to refcar.kinematics.AxleKinematics
        ``front`` and ``rear`` (from :func:`refcar.kinematics.read_kinematics_xml`).
    travel_range_m : (float, float), optional
        Wheel-travel range of the tables [m]; default the common part of both axles' sweep ranges.
    rack_range_m : (float, float), optional
        Rack-travel range [m]; default the front sweep range.
    travel_step_m, rack_step_m : float
        Grid steps [m].
    tyre_radius_m : (float, float)
        Front and rear unloaded tyre radius [m] (contact point below the wheel centre).

    Returns
    -------
    dict
        ``d`` and ``rack`` grids [m], ``corner[q]`` arrays of shape (4, nd, nr) (FL, FR, RL, RR)
        and ``axle[q]`` arrays of shape (2, nd, nd) ([left travel, right travel]).
    """
    from refcar.kinematics import AxleModel

    f, r = axles["front"], axles["rear"]
    if travel_range_m is None:
        travel_range_m = (
            max(f.sweep.wheel_travel_min_m, r.sweep.wheel_travel_min_m),
            min(f.sweep.wheel_travel_max_m, r.sweep.wheel_travel_max_m),
        )
    if rack_range_m is None:
        rack_range_m = (f.sweep.rack_travel_min_m, f.sweep.rack_travel_max_m)
    d = _grid(*travel_range_m, travel_step_m)
    rack = _grid(*rack_range_m, rack_step_m) if rack_range_m[1] > rack_range_m[0] else np.array([0.0, 1e-6])
    corner = {q: np.zeros((4, d.size, rack.size)) for q in _CORNER_QUANTITIES}
    axle = {q: np.zeros((2, d.size, d.size)) for q in _AXLE_QUANTITIES}
    for a, name in enumerate(("front", "rear")):
        model = AxleModel(axles[name])
        radius = tyre_radius_m[a]
        for j, u in enumerate(rack):
            res = model.solve_path(d, d, u if name == "front" else 0.0)
            for s, side in enumerate(("left", "right")):
                k = 2 * a + s
                corner["S"][k, :, j] = res[f"damper_compression_{side}"]
                corner["DSDD"][k, :, j] = 1.0 / res[f"mr_damper_{side}"]
                corner["CAMBER"][k, :, j] = res[f"camber_{side}"]
                corner["STEER"][k, :, j] = res[f"steer_angle_{side}"]
                outward = np.abs(res[f"y_wheel_{side}"]) - radius * np.sin(res[f"camber_{side}"])
                corner["DYCDD"][k, :, j] = np.gradient(outward, d, edge_order=2)
        hs = np.zeros((d.size, d.size))
        hd = np.zeros_like(hs)
        at = np.zeros_like(hs)
        for i, dl in enumerate(d):
            res = model.solve_path(np.full(d.size, dl), d, 0.0)
            hs[i] = res["heave_spring_compression"]
            hd[i] = res["heave_damper_compression"]
            at[i] = res["arb_twist"]
        axle["HS"][a] = hs
        axle["HSL"][a], axle["HSR"][a] = np.gradient(hs, d, d, edge_order=2)
        axle["HDL"][a], axle["HDR"][a] = np.gradient(hd, d, d, edge_order=2)
        axle["AT"][a] = at
        axle["ATL"][a], axle["ATR"][a] = np.gradient(at, d, d, edge_order=2)
    return {"d": d, "rack": rack, "corner": corner, "axle": axle}


def _c_array(name: str, values) -> str:
    v = np.asarray(values, dtype=float).ravel()
    items = [repr(float(x)) for x in v]
    body = ",\n  ".join(", ".join(items[k : k + 8]) for k in range(0, len(items), 8))
    return f"static const double {name}[{v.size}] = {{\n  {body}}};"


def tables_header(tyres: dict, tables: dict) -> str:
    """C text of ``vehicle_tables.h``: tyre coefficient rows and the kinematics tables.

    Parameters
    ----------
    tyres : dict
        ``front``/``rear`` -> :class:`carparam.tyre.TyreProperties`.
    tables : dict
        From :func:`kinematics_tables`.
    """
    keys = TYRE_KEYS + _EXTRA
    rows = []
    for axle in ("front", "rear"):
        t = tyres[axle]
        p = t.params
        values = [float(t.require(k)) for k in TYRE_KEYS]
        has_reff = all(k in p and k not in t.defaulted for k in ("BREFF", "DREFF", "FREFF"))
        values += [
            t.unloaded_radius_m,
            t.vertical_stiffness_n_per_m,
            1.0 if has_reff else 0.0,
            float(p.get("BREFF", 0.0)),
            float(p.get("DREFF", 0.0)),
            float(p.get("FREFF", 0.0)),
        ]
        rows.append("  {" + ", ".join(repr(x) for x in values) + "}")
    d, rack = tables["d"], tables["rack"]
    out = [
        "/* generated by refcar.vehicle.tables_header: tyres and kinematics of the vehicle FMU, do not edit */",
        "#ifndef VEHICLE_TABLES_H",
        "#define VEHICLE_TABLES_H",
        "enum { " + ", ".join(f"T_{k}" for k in keys) + ", T_COUNT };",
        "static const double TYRE[2][T_COUNT] = {\n" + ",\n".join(rows) + "};",
        f"#define KIN_ND {d.size}",
        f"#define KIN_NR {rack.size}",
        _c_array("KIN_D", d),
        _c_array("KIN_RACK", rack),
    ]
    for q in _CORNER_QUANTITIES:
        arrs = tables["corner"][q]
        for k in range(4):
            out.append(_c_array(f"KIN_{q}_{k}", arrs[k]))
        out.append(f"static const double *const KIN_{q}[4] = {{" + ", ".join(f"KIN_{q}_{k}" for k in range(4)) + "};")
    for q in _AXLE_QUANTITIES:
        arrs = tables["axle"][q]
        for a in range(2):
            out.append(_c_array(f"KIN_{q}_{a}", arrs[a]))
        out.append(f"static const double *const KIN_{q}[2] = {{KIN_{q}_0, KIN_{q}_1}};")
    out.append("#endif")
    return "\n".join(out) + "\n"


def sprung_mass_properties(v) -> dict:
    """Sprung mass, CoG (XML axes) and inertias about the sprung CoG, as the static FMU forms them."""
    parts = [
        (v["chassis.mass"], v["chassis.cog_x"], v["chassis.cog_y"], v["chassis.cog_z"]),
        (v["driver.mass"], v["driver.cog_x"], v["driver.cog_y"], v["driver.cog_z"]),
        (v["ballast.mass"], v["ballast.cog_x"], v["ballast.cog_y"], v["ballast.cog_z"]),
    ]
    ms = sum(p[0] for p in parts)
    xs, ys, zs = (sum(p[0] * p[k] for p in parts) / ms for k in (1, 2, 3))
    ixx, iyy, izz = v["chassis.ixx"], v["chassis.iyy"], v["chassis.izz"]
    for mp, x, y, z in parts:
        dx, dy, dz = x - xs, y - ys, z - zs
        ixx += mp * (dy * dy + dz * dz)
        iyy += mp * (dx * dx + dz * dz)
        izz += mp * (dx * dx + dy * dy)
    return {"mass": ms, "x": xs, "y": ys, "z": zs, "ixx": ixx, "iyy": iyy, "izz": izz}


def vehicle_build_inputs(
    vehicle, tyres: dict, axles: dict, aero_map, *, table_options: dict | None = None
) -> tuple[dict, dict]:
    """Start values and generated sources of the vehicle FMU.

    Parameters
    ----------
    vehicle : carparam.io.vehicle.VehicleParameters
        The car's vehicle parameters (SI).
    tyres : dict
        ``front``/``rear`` -> :class:`carparam.tyre.TyreProperties`.
    axles : dict
        ``front``/``rear`` -> :class:`refcar.kinematics.AxleKinematics`.
    aero_map : carparam.aero.maps.AeroMap
        The 5-D aero map.
    table_options : dict, optional
        Keywords of :func:`kinematics_tables` (ranges and steps of the kinematics tables).

    Returns
    -------
    start_values, generated_sources : dict
    """
    from carparam.stages.engine import full_throttle_curve, wheel_torque_envelope
    from refcar.acceleration import common_sources, engine_map_header
    from refcar.aeromap import fmu_build_inputs as aero_inputs

    v = vehicle
    mp = sprung_mass_properties(v)
    xf, xr = v["front.wheel_centre_x"], v["rear.wheel_centre_x"]
    rpm = 60.0 / (2.0 * math.pi)
    speed_rpm = np.asarray(v["engine.speed"]) * rpm
    throttle = np.asarray(v["engine.throttle"])
    torque = np.asarray(v["engine.torque"])
    gears = [float(g) for g in np.ravel(v["drivetrain.gear_ratios"])]
    if not 1 <= len(gears) <= 8:
        raise ValueError(f"gear ratios: {len(gears)} gears; expected 1..8")
    curve = full_throttle_curve(speed_rpm, throttle, torque)
    env = wheel_torque_envelope(
        curve.engine_speed_rpm,
        curve.engine_torque_nm,
        np.asarray(gears),
        v["drivetrain.final_drive"],
        v["drivetrain.primary_ratio"],
        v["drivetrain.efficiency"],
    )
    up = list(np.atleast_1d(np.asarray(env.shift_engine_speed, dtype=float)))
    up = up + [up[-1] if up else float(speed_rpm[-1])] * (8 - len(up))
    shift = float(v["drivetrain.shift_time"])
    hs_ride_f_x = mp["x"] - v["chassis.ride_height_front_x"]
    hs_ride_r_x = mp["x"] - v["chassis.ride_height_rear_x"]
    start = {
        "sprung_mass": mp["mass"],
        "sprung_ixx": mp["ixx"],
        "sprung_iyy": mp["iyy"],
        "sprung_izz": mp["izz"],
        "cog_height": mp["z"],
        "unsprung_mass_front": v["front.unsprung_mass"],
        "unsprung_mass_rear": v["rear.unsprung_mass"],
        # design position as the static experiment's: tyres just touching (wheel centre at R0)
        "unsprung_cog_height_front": tyres["front"].unloaded_radius_m,
        "unsprung_cog_height_rear": tyres["rear"].unloaded_radius_m,
        "wheel_centre_height_front": tyres["front"].unloaded_radius_m,
        "wheel_centre_height_rear": tyres["rear"].unloaded_radius_m,
        "front_axle_x": mp["x"] - xf,
        "rear_axle_x": mp["x"] - xr,
        "half_track_front": abs(v["front.wheel_centre_y"]),
        "half_track_rear": abs(v["rear.wheel_centre_y"]),
        "ride_height_front_x": hs_ride_f_x,
        "ride_height_rear_x": hs_ride_r_x,
        "ride_height_front_design": v["chassis.ride_height_front_z"],
        "ride_height_rear_design": v["chassis.ride_height_rear_z"],
        "n_gears": float(len(gears)),
        "gear_ratio": gears + [gears[-1]] * (8 - len(gears)),
        "upshift_rpm": up[:8],
        "rev_limit_rpm": float(speed_rpm[-1]),
        "final_drive": v["drivetrain.final_drive"],
        "primary_ratio": v["drivetrain.primary_ratio"],
        "driveline_efficiency": v["drivetrain.efficiency"],
        "engine_inertia": max(v["engine.inertia"], 1e-3),
        "shift_open_time": shift / 3.0,
        "shift_gap_time": shift / 3.0,
        "shift_close_time": shift / 3.0 * 2.0,
    }
    # hybrid variant: the acceleration experiment's driven-axle motor (refcar.experiments), with the
    # car's deployment window and energy budget (hybrid.motor_speed_*, motor_energy_max)
    from refcar.acceleration import motor_start_values

    start.update(motor_start_values(v))
    for axle in ("front", "rear"):
        t = tyres[axle]
        start.update(
            {
                f"spring_rate_{axle}": v[f"{axle}.spring_rate"],
                f"damper_rate_{axle}": v[f"{axle}.damper_rate"],
                f"heave_spring_rate_{axle}": v[f"{axle}.heave_spring_rate"],
                f"heave_damper_rate_{axle}": v[f"{axle}.heave_damper_rate"],
                f"arb_rate_{axle}": v[f"{axle}.arb_rate"],
                f"tyre_stiffness_{axle}": t.vertical_stiffness_n_per_m,
                f"tyre_damping_{axle}": float(t.require("VERTICAL_DAMPING")),
                f"wheel_spin_inertia_{axle}": v[f"{axle}.wheel_spin_inertia"],
                f"brake_piston_area_{axle}": v[f"{axle}.brake_piston_area"],
                f"brake_radius_{axle}": v[f"{axle}.brake_effective_radius"],
                f"brake_pad_friction_{axle}": v[f"{axle}.brake_pad_friction"],
                f"static_camber_{axle}": v[f"{axle}.static_camber"],
            }
        )
    opts = dict(table_options or {})
    opts.setdefault("tyre_radius_m", (tyres["front"].unloaded_radius_m, tyres["rear"].unloaded_radius_m))
    tables = kinematics_tables(axles, **opts)
    _, aero_sources = aero_inputs(aero_map.axes, aero_map.tables)
    sources = {
        "vehicle_tables.h": tables_header(tyres, tables),
        "acceleration_tables.h": engine_map_header(speed_rpm, throttle, torque),
        "aero_table.h": AERO_HEADER.read_text(),
        **aero_sources,
        **common_sources(),
    }
    return start, sources


def _table_options(car) -> dict:
    """Kinematics-table options from ``[options.reference_manoeuvres]`` of car.toml (mm -> m)."""
    o = car.stage_options("reference_manoeuvres")
    out: dict[str, float | tuple[float, float]] = {}
    if "kinematics_travel_range_mm" in o:
        lo, hi = (float(x) * 1e-3 for x in o["kinematics_travel_range_mm"])
        out["travel_range_m"] = (lo, hi)
    if "kinematics_travel_step_mm" in o:
        out["travel_step_m"] = float(o["kinematics_travel_step_mm"]) * 1e-3
    if "kinematics_rack_step_mm" in o:
        out["rack_step_m"] = float(o["kinematics_rack_step_mm"]) * 1e-3
    return out


def vehicle_hook(car, vehicle, tyres) -> tuple[dict, dict]:
    """``refcar.build`` hook of the vehicle FMU (XML, .tir files, kinematics, aero map)."""
    from carparam.aero.maps import parse_aero_element
    from refcar.kinematics import vehicle_kinematics

    axles = vehicle_kinematics(vehicle)
    aero_map = parse_aero_element(vehicle.group("aero"), path=str(car.vehicle_xml))
    return vehicle_build_inputs(vehicle, tyres, axles, aero_map, table_options=_table_options(car))


def register_experiments(register) -> None:
    """Hook for ``refcar.build``: experiment ``vehicle_dynamics`` -> model ``vehicle``."""
    register("vehicle_dynamics", "vehicle", vehicle_hook)
