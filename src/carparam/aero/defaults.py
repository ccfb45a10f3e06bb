"""Defaults of the aero module, in one place (SI units: m, rad, s).

Every option dataclass of :mod:`carparam.aero` takes its defaults from :data:`DEFAULTS`.
"""

from __future__ import annotations

import math

_DEG = math.pi / 180.0
_MM = 1.0e-3

#: Input variables of the aero map, in the map's axis order (also the FMU input names,
#: the training table's input columns and the network's inputs).
INPUT_NAMES: tuple[str, ...] = (
    "front_ride_height", "rear_ride_height", "yaw_angle", "roll_angle", "steer_angle")
#: SI unit of each input.
INPUT_UNITS: dict[str, str] = {
    "front_ride_height": "m", "rear_ride_height": "m",
    "yaw_angle": "rad", "roll_angle": "rad", "steer_angle": "rad"}
#: Outputs: force coefficients times reference area C*A [m2] (force = q * C*A, q = rho v^2 / 2);
#: Cmx is the rolling moment over q [m3] (moment = q * Cmx).
OUTPUT_NAMES: tuple[str, ...] = ("Cx", "Czf", "Czr", "Cyf", "Cyr", "Cmx")
OUTPUT_UNITS: dict[str, str] = {
    "Cx": "m2", "Czf": "m2", "Czr": "m2", "Cyf": "m2", "Cyr": "m2", "Cmx": "m3"}
#: Coefficients a logged lap must carry (validated against network and interpolation).
LAP_OUTPUT_NAMES: tuple[str, ...] = ("Cx", "Czf", "Czr")

DEFAULTS: dict = {
    # Training-data ranges of the reference car: (start, stop, step) per input, SI units.
    # Kept above the front stall (map: stall below ~10 mm front ride height).
    # 10 x 11 x 7 x 5 x 5 = 19,250 points.
    "training_ranges": {
        "front_ride_height": (12.0 * _MM, 48.0 * _MM, 4.0 * _MM),
        "rear_ride_height": (20.0 * _MM, 90.0 * _MM, 7.0 * _MM),
        "yaw_angle": (-6.0 * _DEG, 6.0 * _DEG, 2.0 * _DEG),
        "roll_angle": (-3.0 * _DEG, 3.0 * _DEG, 1.5 * _DEG),
        "steer_angle": (-10.0 * _DEG, 10.0 * _DEG, 5.0 * _DEG),
    },
    # Training-data generation: points per FMU run (one run = one chunk as a time series).
    "chunk_size": 2000,
    "n_jobs": 1,
    # Network and training.
    "hidden_layers": (100, 100),
    "activation": "tanh",
    "optimizer": "adam",           # "adam" (mini-batches) or "lbfgs" (full batch)
    "max_iterations": 400,         # Adam epochs (or L-BFGS iterations)
    "check_every": 25,             # iterations between validation checks (L-BFGS only)
    "patience": 30,                # checks without improvement before early stop
    "min_improvement": 1.0e-4,     # relative improvement of the validation loss that counts
    "lbfgs_history": 50,
    "adam_learning_rate": 3.0e-3,
    "adam_batch_size": 256,
    "validation_fraction": 0.15,
    "seed": 0,
    "n_threads": 1,
    "time_limit_s": 60.0,          # wall-clock cap of one training run
    # Validation.
    "n_offgrid_points": 2000,
    "validation_seed": 12345,
    # Sensitivity study: nodes per hidden layer (two layers each).
    "sensitivity_nodes": (25, 50, 75, 100, 150),
}
