"""Defaults of the aero module, in one place (SI units: m, rad, s).

Every option dataclass of :mod:`carparam.aero` takes its defaults from :data:`DEFAULTS`.
"""

from __future__ import annotations

import math

_DEG = math.pi / 180.0
_MM = 1.0e-3

#: Input variables of the aero map, in the map's axis order (also the FMU input names,
#: the training table's input columns and the network's inputs).
INPUT_NAMES: tuple[str, ...] = ("front_ride_height", "rear_ride_height", "yaw_angle", "roll_angle", "steer_angle")
#: SI unit of each input.
INPUT_UNITS: dict[str, str] = {
    "front_ride_height": "m",
    "rear_ride_height": "m",
    "yaw_angle": "rad",
    "roll_angle": "rad",
    "steer_angle": "rad",
}
#: Outputs: force coefficients times reference area C*A [m2] (force = q * C*A, q = rho v^2 / 2);
#: Cmx is the rolling moment over q [m3] (moment = q * Cmx).
OUTPUT_NAMES: tuple[str, ...] = ("Cx", "Czf", "Czr", "Cyf", "Cyr", "Cmx")
OUTPUT_UNITS: dict[str, str] = {"Cx": "m2", "Czf": "m2", "Czr": "m2", "Cyf": "m2", "Cyr": "m2", "Cmx": "m3"}
#: Coefficients a logged lap must carry (validated against network and interpolation).
LAP_OUTPUT_NAMES: tuple[str, ...] = ("Cx", "Czf", "Czr")

DEFAULTS: dict = {
    # Training box of the reference car: (min, max) per input, SI units. Kept above the front
    # stall (map: stall below ~10 mm front ride height); the whole map otherwise.
    "training_box": {
        "front_ride_height": (12.0 * _MM, 48.0 * _MM),
        "rear_ride_height": (20.0 * _MM, 90.0 * _MM),
        "yaw_angle": (-6.0 * _DEG, 6.0 * _DEG),
        "roll_angle": (-3.0 * _DEG, 3.0 * _DEG),
        "steer_angle": (-10.0 * _DEG, 10.0 * _DEG),
    },
    # Training points: every map node inside the box plus space-filling interior points.
    "map_nodes": True,
    "n_interior_points": 16384,  # 2**14 (Sobol points come in balanced powers of two)
    "interior_sampling": "sobol",  # "sobol" (scrambled, seeded) or "lhs" (Latin hypercube)
    "sampling_seed": 0,  # seed of the interior points
    # Training-data generation: points per FMU run (one run = one chunk as a time series).
    "chunk_size": 2000,
    "n_jobs": 1,
    # Network and training.
    "hidden_layers": (100, 100),
    "activation": "tanh",
    "optimizer": "adam+lbfgs",  # "adam+lbfgs" (Adam, then an L-BFGS polish), "adam" or "lbfgs"
    "max_iterations": 100,  # Adam epochs (one-cycle learning-rate schedule over them)
    "lbfgs_iterations": 400,  # L-BFGS iterations of the polish (or of optimizer="lbfgs")
    "check_every": 25,  # L-BFGS iterations between validation checks
    "patience": 30,  # Adam epochs without improvement before the Adam phase stops
    "lbfgs_patience": 4,  # L-BFGS checks without improvement before the polish stops
    "min_improvement": 1.0e-3,  # relative decrease of the validation loss that counts
    "lbfgs_history": 50,
    "adam_learning_rate": 3.0e-3,  # peak of the one-cycle schedule
    "adam_batch_size": 256,
    "validation_fraction": 0.1,  # of the off-node points, held out for early stopping
    "first_layer_init": "map_nodes",  # "map_nodes": first-layer neurons on the map's node planes; "random"
    "knot_steepness": (1.5, 4.0, 10.0),  # slopes of those neurons, x 1 / (node spacing)
    "knot_share": 0.6,  # at most this share of the first layer starts on node planes
    "seed": 0,
    "n_threads": 1,
    "dtype": "float32",
    "time_limit_s": 1800.0,  # wall-clock guard of one training run: passing it is an error, not a stop
    # Validation.
    "n_offgrid_points": 20000,
    "validation_seed": 12345,
    # Sensitivity study: nodes per hidden layer (two layers each) and interior training points.
    "sensitivity_nodes": (25, 50, 100, 200),
    "sensitivity_sizes": (2048, 4096, 8192, 16384),
}
