"""Suspension: motion-ratio tables, polynomial MR fits, the sweep set and the CSV route.

Motion ratios follow the thesis (chapter 6, virtual work), with MR = wheel travel over element
travel: corner damper ``dz_w/ds``, torsion bar ``dz_w/dtheta_rocker`` [m/rad], heave elements
``2 dz_avg/ds``, anti-roll bar ``t dtheta_car/dtheta_arb`` [m/rad] with
``theta_car = (z_L - z_R)/(y_L - y_R)``. Element displacements are counted positive in compression.

A sweep table (one per axle) is a pandas DataFrame with the semantic columns of
:data:`SEMANTIC_COLUMNS` in SI units, from either source:

- a sweep FMU (the reference car's or a user's): the sweep set of :func:`sweep_cases` (from a
  :class:`SweepSpec`, i.e. the ranges in ``[options.suspension]``) run by :func:`run_sweep` through
  :func:`carparam.fmu.batch.run_batch` with an experiment mapping (``[inputs]`` and ``[signals]``:
  semantic names -> FMU variables), or any table mapped with a ``{semantic_name: column}`` dict
  (:func:`select_columns`);
- CSV files exported from the user's own batch runs (thesis: Dymola scripts), read by
  :func:`read_suspension_csv` with a mapping of column names and units (``docs/suspension-csv.md``).

Modules: :mod:`~carparam.suspension.fits` (polynomial basis and least-squares fit),
:mod:`~carparam.suspension.tables` (semantic columns, units, the CSV route),
:mod:`~carparam.suspension.sweeps` (the sweep set of an FMU), :mod:`~carparam.suspension.elements`
(the element recipes as :class:`ElementSpec` data and the fits of both axles),
:mod:`~carparam.suspension.plots` (figures) and :mod:`~carparam.stages.suspension` (the stage, not
re-exported here: ``from carparam.stages.suspension import STAGE``).
"""

from carparam.suspension.elements import (
    DEFAULTS,
    ELEMENT_BY_NAME,
    ELEMENTS,
    ElementSpec,
    SuspensionStageResult,
    compute_suspension_parameters,
    fit_axle,
)
from carparam.suspension.fits import PolynomialFit, fit_polynomial, polynomial_basis
from carparam.suspension.plots import plot_suspension_fits
from carparam.suspension.sweeps import (
    EXPERIMENTS,
    SWEEP_DEFAULTS,
    SWEEP_INPUTS,
    SweepCase,
    SweepSpec,
    run_sweep,
    sweep_cases,
    sweep_inputs,
    sweep_start_values,
    sweep_table,
)
from carparam.suspension.tables import (
    FMU_COLUMNS,
    KIND_SI,
    SEMANTIC_COLUMNS,
    parse_csv_mapping,
    read_csv_mapping,
    read_suspension_csv,
    select_columns,
)

__all__ = [
    "DEFAULTS",
    "SEMANTIC_COLUMNS",
    "FMU_COLUMNS",
    "PolynomialFit",
    "SuspensionStageResult",
    "ElementSpec",
    "ELEMENTS",
    "ELEMENT_BY_NAME",
    "polynomial_basis",
    "fit_polynomial",
    "select_columns",
    "read_suspension_csv",
    "parse_csv_mapping",
    "read_csv_mapping",
    "fit_axle",
    "compute_suspension_parameters",
    "plot_suspension_fits",
    "SWEEP_DEFAULTS",
    "EXPERIMENTS",
    "SWEEP_INPUTS",
    "SweepSpec",
    "SweepCase",
    "sweep_cases",
    "sweep_inputs",
    "sweep_start_values",
    "sweep_table",
    "run_sweep",
    "KIND_SI",
]
