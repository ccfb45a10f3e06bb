"""Force-by-force comparison of the standing start near the top speed (docs/consistency.md,
"What is left at 0-250 km/h"): the reference FMU's logged forces against the model's state.

    PYTHONPATH=$PWD/src:$PWD .venv/bin/python tools/acceleration_forces.py \
        --car data/cars/f3-ref --workbook out/f3-ref --kmh 210 230 240 245 248

The reference run is the standing-start case of :mod:`carparam.stages.reference_manoeuvres` on the car's
vehicle-dynamics FMU (fmpy, every 0.01 s); at the first top-gear sample at or above each speed the
model (the stage's options: the manoeuvres' traction-control slip cap) is solved at its limit
acceleration at that speed. Prints a Markdown table [N, mm, rad/s] and the net-force surplus of the
model split into drag, rolling resistance and the traction curve's torque at the rim speed.

The reference's rolling resistance is the MF-Tyre moment ``R0 Fz QSY1`` (no speed terms on this
car's .tir) through the wheel-centre height, taken as the model's loaded-radius law
``R_l - (Fz - Fz_static) / k_t`` per wheel; ``--qsy1`` and ``--r0`` give the .tir's values.
"""

from __future__ import annotations

import argparse

import numpy as np

_OUT = (
    "speed",
    "ax",
    "gear",
    "engine_speed",
    "drive_torque",
    "aero_drag",
    "ride_height_front",
    "ride_height_rear",
    "fz_fl",
    "fz_fr",
    "fz_rl",
    "fz_rr",
    "omega_rl",
    "omega_rr",
)


def reference_run(car_dir: str) -> np.ndarray:
    """The standing start on the car's vehicle-dynamics FMU, signals of ``_OUT`` every 0.01 s."""
    from fmpy import simulate_fmu

    from carparam.io.car import load_car
    from carparam.stages.reference_manoeuvres import acceleration_case, manoeuvre_inputs

    mi = manoeuvre_inputs(load_car(car_dir))
    case = acceleration_case(mi.mapping, mi.options)
    return simulate_fmu(
        mi.fmu_path,
        start_values={**mi.parameters, **(case.start_values or {})},
        stop_time=case.stop_time,
        output=list(_OUT),
        step_size=mi.mapping.step_size or 0.01,
        output_interval=0.01,
    )


def main(argv=None) -> int:
    from carparam.model import DoubleTrackModel, ModelOptions, limit_acceleration, read_model_parameters

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--car", required=True, help="car folder (its vehicle-dynamics FMU)")
    ap.add_argument("--workbook", required=True, help="the flow's output folder of the car")
    ap.add_argument("--kmh", type=float, nargs="+", default=[210.0, 230.0, 240.0, 245.0, 248.0])
    ap.add_argument("--tc-slip", type=float, default=0.08, help="the reference's traction-control slip target")
    ap.add_argument(
        "--rolling-resistance", type=float, default=None, help="the model's flat force / Fz [-] (default: the .tir law)"
    )
    ap.add_argument("--ride-height-points", action="store_true", help="ModelOptions.ride_height_points on")
    ap.add_argument("--qsy1", type=float, default=0.012, help="the .tir's QSY1 [-]")
    ap.add_argument("--r0", type=float, default=0.2875, help="the .tir's UNLOADED_RADIUS [m]")
    a = ap.parse_args(argv)
    p = read_model_parameters(a.workbook)
    mdl = DoubleTrackModel(
        p,
        ModelOptions(
            drive_slip_limit=a.tc_slip,
            rolling_resistance=a.rolling_resistance,
            ride_height_points=True if a.ride_height_points else None,
        ),
    )
    r = reference_run(a.car)
    v, top = r["speed"], r["gear"].max()
    kt = (p.tyre_front.vertical_stiffness_n_per_m, p.tyre_rear.vertical_stiffness_n_per_m)
    print(
        "| km/h | ax ref / model [m/s2] | drag ref / model [N] | ride heights ref / model [mm] | "
        "rolling res. ref / model [N] | rim speed ref / model [rad/s] | curve torque at them [N.m] | "
        "model's surplus: total = drag + rolling + torque + rest [N] |\n|---|---|---|---|---|---|---|---|"
    )
    for kmh in a.kmh:
        k = int(np.nonzero((v >= kmh / 3.6) & (r["gear"] == top))[0][0])
        s = {n: float(r[n][k]) for n in _OUT}
        vk = np.array([s["speed"]])
        ax_m, _ = limit_acceleration(mdl, vk, 0.0)
        st = mdl.state(vk, ax_m, 0.0)
        fz_f = (s["fz_fl"], s["fz_fr"])
        fz_r = (s["fz_rl"], s["fz_rr"])
        rr_ref = sum(
            a.r0 * fz * a.qsy1 / (rl - (fz - w) / k_t)
            for fzs, rl, w, k_t in (
                (fz_f, p.loaded_radius_front_m, p.wheel_load_front_n, kt[0]),
                (fz_r, p.loaded_radius_rear_m, p.wheel_load_rear_n, kt[1]),
            )
            for fz in fzs
        )
        rr_mod = float(sum(mdl.rolling_resistance_n(np.atleast_1d(s["speed"]), st.fz[:, :1]))[0])
        w_ref = 0.5 * (s["omega_rl"] + s["omega_rr"])
        w_mod = s["speed"] * (1.0 + float(st.drive_slip_ratio[0])) / p.rolling_radius_rear_m
        t_ref, t_mod = (
            float(np.interp(w, p.traction_wheel_speed_rad_s, p.traction_wheel_torque_nm)) for w in (w_ref, w_mod)
        )
        r_l = float(mdl.driven_loaded_radius(st.fz[2, 0] + st.fz[3, 0]))
        total = (float(ax_m[0]) - s["ax"]) * p.mass_kg
        d_drag, d_rr, d_t = s["aero_drag"] - float(st.drag_n[0]), rr_ref - rr_mod, (t_mod - t_ref) / r_l
        print(
            f"| {kmh:g} | {s['ax']:.4f} / {float(ax_m[0]):.4f} | {s['aero_drag']:.1f} / {float(st.drag_n[0]):.1f} | "
            f"{s['ride_height_front'] * 1e3:.2f}, {s['ride_height_rear'] * 1e3:.2f} / "
            f"{float(st.ride_height_front[0]) * 1e3:.2f}, {float(st.ride_height_rear[0]) * 1e3:.2f} | "
            f"{rr_ref:.1f} / {rr_mod:.1f} | {w_ref:.3f} / {w_mod:.3f} | {t_ref:.2f} / {t_mod:.2f} | "
            f"{total:+.1f} = {d_drag:+.1f} {d_rr:+.1f} {d_t:+.1f} {total - d_drag - d_rr - d_t:+.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
