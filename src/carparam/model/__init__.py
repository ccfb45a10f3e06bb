"""The simplified quasi-steady double-track lap-time model, filled only from the workbook.

``read_model_parameters(out_dir)`` -> :class:`ModelParameters` (every key from
:data:`~carparam.model.keys.MODEL_KEYS`); :class:`DoubleTrackModel` (loads, ride heights, aero, tyre
usage); solvers :func:`solve_acceleration`, :func:`solve_braking`, :func:`solve_max_lateral`,
:func:`build_envelope`. Method and assumptions: ``docs/laptime.md``.
"""

from carparam.model.keys import MODEL_KEYS, ModelKey
from carparam.model.parameters import (
    AxleSuspension,
    AxleTyre,
    LaunchPhase,
    ModelParameters,
    parse_model_parameters,
    read_model_parameters,
)
from carparam.model.solvers import (
    AccelerationRun,
    BrakingRun,
    GGVEnvelope,
    LateralLimit,
    build_envelope,
    limit_acceleration,
    solve_acceleration,
    solve_braking,
    solve_max_lateral,
    top_speed,
)
from carparam.model.vehicle import DoubleTrackModel, G, ModelOptions, VehicleState

__all__ = [
    "MODEL_KEYS",
    "ModelKey",
    "AxleSuspension",
    "AxleTyre",
    "LaunchPhase",
    "ModelParameters",
    "parse_model_parameters",
    "read_model_parameters",
    "AccelerationRun",
    "BrakingRun",
    "GGVEnvelope",
    "LateralLimit",
    "build_envelope",
    "limit_acceleration",
    "solve_acceleration",
    "solve_braking",
    "solve_max_lateral",
    "top_speed",
    "G",
    "DoubleTrackModel",
    "ModelOptions",
    "VehicleState",
]
