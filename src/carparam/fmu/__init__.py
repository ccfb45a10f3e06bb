"""Running FMUs (FMI 2.0 co-simulation) and mapping their variables to semantic names."""

from carparam.fmu.runner import (BatchCase, check_variables, model_variables, read_fmu_description,
                                 run_batch, simulate_fmu)
from carparam.fmu.mapping import ExperimentMapping, read_experiment_mapping

__all__ = ["BatchCase", "check_variables", "model_variables", "read_fmu_description", "run_batch",
           "simulate_fmu", "ExperimentMapping", "read_experiment_mapping"]
