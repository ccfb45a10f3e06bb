"""Running FMUs (FMI 2.0 / 3.0, co-simulation / model exchange) and mapping their variables to semantic names."""

from carparam.fmu.mapping import ExperimentMapping, read_experiment_mapping
from carparam.fmu.pool import FmuPool, use_pool
from carparam.fmu.runner import (
    BatchCase,
    check_variables,
    default_timeout_s,
    fmu_kind,
    model_variables,
    read_fmu_description,
    run_batch,
    simulate_fmu,
)

__all__ = [
    "BatchCase",
    "check_variables",
    "default_timeout_s",
    "fmu_kind",
    "model_variables",
    "read_fmu_description",
    "run_batch",
    "simulate_fmu",
    "ExperimentMapping",
    "read_experiment_mapping",
    "FmuPool",
    "use_pool",
]
