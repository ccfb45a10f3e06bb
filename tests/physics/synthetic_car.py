"""A synthetic parameter set for the simplified model, with round numbers for hand calculations.

``synthetic_doc()`` returns a ``parameters.json`` document in the flow's layout (new key names);
``synthetic_network()`` an aero network with constant coefficients (a single linear layer with zero
weights: the outputs are the offsets).
"""

from __future__ import annotations

import copy

import numpy as np

from carparam.aero.network import AeroNetwork
from carparam.model import parse_model_parameters

MASS = 600.0
L, A = 3.0, 1.2  # wheelbase, CoG behind the front axle [m]
H = 0.3  # CoG height [m]
T_F, T_R = 1.6, 1.5  # tracks [m]
G = 9.80665
W_F = MASS * G * (L - A) / L / 2  # static load per front tyre [N]
W_R = MASS * G * A / L / 2
MU = 1.5
K_SPRING = {"front": 100e3, "rear": 120e3}  # N/m at the element, MR 1
K_HEAVE = {"front": 50e3, "rear": 60e3}  # N/m, MR 1
K_ARB = {"front": 3000.0, "rear": 2000.0}  # N.m/rad
MR_ARB = {"front": 0.1, "rear": 0.12}  # m/rad
K_TYRE = 250e3  # N/m
R_ROLL = 0.3
TORQUE = 1800.0  # flat traction curve [N.m]
BRAKE_T = {"front": 3000.0, "rear": 1500.0}  # N.m at 12 MPa


def _p(value, unit, **extra):
    return {"value": value, "unit": unit, **extra}


def _poly(value, unit, var="z"):
    return _p([value], unit, basis=["1"], variables={var: "m"}, range={var: [-0.03, 0.03]})


def synthetic_doc(*, mu: float = MU, d1: float = 0.0) -> dict:
    static = {
        "total_mass": _p(MASS, "kg"),
        "yaw_inertia": _p(800.0, "kg.m2"),
        "wheelbase": _p(L, "m"),
        "cog_x": _p(A, "m"),
        "cog_height": _p(H, "m"),
    }
    tyre, susp = {}, {}
    for axle, w, t in (("front", W_F, T_F), ("rear", W_R, T_R)):
        static.update(
            {
                f"track_{axle}": _p(t, "m"),
                f"wheel_load_{axle}": _p(w, "N"),
                f"ride_height_{axle}": _p(0.03 if axle == "front" else 0.05, "m"),
                f"rolling_radius_{axle}": _p(R_ROLL, "m"),
                f"loaded_radius_{axle}": _p(R_ROLL, "m"),
            }
        )
        for ch, b in (("fx", 12.0), ("fy", 15.0)):
            tyre.update(
                {
                    f"{ch}_B_{axle}": _p(b, "1/rad" if ch == "fy" else "1"),
                    f"{ch}_C_{axle}": _p(1.5, "1"),
                    f"{ch}_E_{axle}": _p(0.0, "1"),
                    f"{ch}_D0_{axle}": _p(-mu if ch == "fy" else mu, "1"),
                    f"{ch}_D1_{axle}": _p(d1 if ch == "fy" else -d1, "1"),
                }
            )
        tyre.update(
            {
                f"wheel_load_{axle}": _p(w, "N"),
                f"vertical_stiffness_{axle}": _p(K_TYRE, "N/m"),
                f"unloaded_radius_{axle}": _p(0.31, "m"),
                f"loaded_radius_{axle}": _p(R_ROLL, "m"),
            }
        )
        susp.update(
            {
                f"corner_damper_{axle}": _poly(1.0, "1"),
                f"torsion_bar_{axle}": _poly(0.09, "m/rad"),
                f"heave_spring_{axle}": _poly(1.0, "1", "z_avg"),
                f"arb_{axle}": {**_poly(MR_ARB[axle], "m/rad", "dz"), "variables": {"dz": "m", "z_avg": "m"}},
                f"spring_rate_{axle}": _p(K_SPRING[axle], "N/m"),
                f"heave_spring_rate_{axle}": _p(K_HEAVE[axle], "N/m"),
                f"arb_rate_{axle}": _p(K_ARB[axle], "N.m/rad"),
            }
        )
    wheel_speed = [float(x) for x in np.linspace(5.0, 300.0, 30)]
    return {
        "car": "synthetic",
        "stages": {
            "static": static,
            "tyre": tyre,
            "suspension": susp,
            "braking": {
                "max_brake_torque_front": _p(BRAKE_T["front"], "N.m"),
                "max_brake_torque_rear": _p(BRAKE_T["rear"], "N.m"),
                "max_brake_pressure": _p(12e6, "Pa"),
            },
            "engine": {"shift_wheel_speed": _p([100.0, 200.0], "rad/s")},
            "traction": {
                "wheel_speed": _p(wheel_speed, "rad/s"),
                "wheel_torque": _p([TORQUE] * len(wheel_speed), "N.m"),
            },
            "aero": {"network": _p("aero_nn.json", "")},
        },
    }


def synthetic_network(
    cx: float = 1.0, czf: float = 1.2, czr: float = 1.6, side: tuple[float, float, float] | None = None
) -> AeroNetwork:
    """Constant coefficients; ``side``: constant ``(Cyf, Cyr, Cmx)`` [m2, m2, m3] as three more outputs."""
    lo = np.array([0.0, 0.0, -0.2, -0.1, -0.3])
    hi = np.array([0.08, 0.12, 0.2, 0.1, 0.3])
    names, units, values = ["Cx", "Czf", "Czr"], ["m2", "m2", "m2"], [cx, czf, czr]
    if side is not None:
        names, units, values = names + ["Cyf", "Cyr", "Cmx"], units + ["m2", "m2", "m3"], values + list(side)
    n = len(names)
    return AeroNetwork(
        input_names=("front_ride_height", "rear_ride_height", "yaw_angle", "roll_angle", "steer_angle"),
        input_units=("m", "m", "rad", "rad", "rad"),
        output_names=tuple(names),
        output_units=tuple(units),
        input_offset=(lo + hi) / 2,
        input_scale=(hi - lo) / 2,
        output_offset=np.array(values),
        output_scale=np.ones(n),
        weights=(np.zeros((n, 5)),),
        biases=(np.zeros(n),),
        input_min=lo,
        input_max=hi,
        output_min=-np.ones(n) * 2,
        output_max=np.ones(n) * 2,
    )


def synthetic_parameters(doc: dict | None = None, **kw):
    return parse_model_parameters(
        copy.deepcopy(doc or synthetic_doc()), network=kw.pop("network", None) or synthetic_network(**kw)
    )
