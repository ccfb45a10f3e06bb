"""Tyre stage of carparam: .tir reader, MF5.2 model, simple Magic Formula fits.

Pure physics, no orchestration. See ``docs/tyre.md``.
"""

from carparam.tyre.fit import (
    DEFAULTS,
    LoadSensitivityResult,
    SimpleMFFitResult,
    TyreCurveFit,
    TyreFitOptions,
    TyreSweep,
    fit_axle_curve,
    fit_load_sensitivity,
    fit_simple_magic_formula,
    fit_simple_magic_formula_or_raise,
    inclination_per_side,
    simple_magic_formula,
    sweep_lateral,
    sweep_longitudinal,
)
from carparam.tyre.mf52 import (
    Mf52Evaluation,
    mf52_evaluate,
    mf52_forces,
    mf52_friction,
    mf52_fx0,
    mf52_fy0,
    mf52_gxa,
    mf52_gyk,
    mf52_slip_stiffness,
    mf52_svyk,
)
from carparam.tyre.tir import (
    TyreProperties,
    effective_rolling_radius_m,
    loaded_radius_m,
    parse_tir,
    read_tir,
)

__all__ = [
    "TyreProperties",
    "read_tir",
    "parse_tir",
    "effective_rolling_radius_m",
    "loaded_radius_m",
    "Mf52Evaluation",
    "mf52_evaluate",
    "mf52_forces",
    "mf52_friction",
    "mf52_fx0",
    "mf52_fy0",
    "mf52_gxa",
    "mf52_gyk",
    "mf52_slip_stiffness",
    "mf52_svyk",
    "DEFAULTS",
    "TyreFitOptions",
    "TyreSweep",
    "SimpleMFFitResult",
    "TyreCurveFit",
    "LoadSensitivityResult",
    "simple_magic_formula",
    "fit_simple_magic_formula",
    "fit_simple_magic_formula_or_raise",
    "sweep_longitudinal",
    "sweep_lateral",
    "inclination_per_side",
    "fit_axle_curve",
    "fit_load_sensitivity",
]
