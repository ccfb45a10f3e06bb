"""Aero module: aero maps, training data through the map FMU, the neural network, validation.

Stages (pure functions, no prefect):

- :func:`generate_training_data` (FMU -> training table: map nodes in the box + Sobol points),
- :func:`train_network` (table -> :class:`TrainingResult` with an :class:`AeroNetwork`),
- :func:`validate_network` (network + map arrays + logged lap -> :class:`ValidationResult`),
- :func:`run_sensitivity_study` (neurons and training-set size vs error and training time).

``import carparam.aero`` does not import torch (only :func:`train_network` does, when called).
"""

from carparam.aero.defaults import DEFAULTS, INPUT_NAMES, INPUT_UNITS, LAP_OUTPUT_NAMES, OUTPUT_NAMES, OUTPUT_UNITS
from carparam.aero.maps import (
    AeroMap,
    interpolate_map,
    make_interpolator,
    parse_aero_element,
    read_aero_map,
    validate_map,
)
from carparam.aero.network import AeroNetwork
from carparam.aero.plots import plot_lap_comparison, plot_offgrid_errors, plot_sensitivity, plot_training_curve
from carparam.aero.sensitivity import SensitivityResult, run_sensitivity_study
from carparam.aero.training import TrainingOptions, TrainingResult, train_network, write_training_outputs
from carparam.aero.training_data import (
    MAP_NODE_COLUMN,
    REFERENCE_MAPPING,
    TrainingDataOptions,
    build_input_table,
    build_training_points,
    check_ranges_inside,
    evaluate_map_fmu,
    generate_training_data,
    interior_points,
    map_nodes_inside,
    ranges_from_options,
)
from carparam.aero.validation import (
    ValidationOptions,
    ValidationResult,
    check_logged_lap,
    error_stats,
    read_logged_lap,
    validate_network,
)

__all__ = [
    "DEFAULTS",
    "INPUT_NAMES",
    "INPUT_UNITS",
    "OUTPUT_NAMES",
    "OUTPUT_UNITS",
    "LAP_OUTPUT_NAMES",
    "AeroMap",
    "read_aero_map",
    "parse_aero_element",
    "validate_map",
    "interpolate_map",
    "make_interpolator",
    "AeroNetwork",
    "REFERENCE_MAPPING",
    "MAP_NODE_COLUMN",
    "TrainingDataOptions",
    "build_training_points",
    "interior_points",
    "map_nodes_inside",
    "build_input_table",
    "check_ranges_inside",
    "evaluate_map_fmu",
    "generate_training_data",
    "ranges_from_options",
    "TrainingOptions",
    "TrainingResult",
    "train_network",
    "write_training_outputs",
    "ValidationOptions",
    "ValidationResult",
    "validate_network",
    "read_logged_lap",
    "check_logged_lap",
    "error_stats",
    "SensitivityResult",
    "run_sensitivity_study",
    "plot_training_curve",
    "plot_lap_comparison",
    "plot_offgrid_errors",
    "plot_sensitivity",
]
