"""The tyre stage: simple Magic Formula parameters per axle at the static wheel load and camber.

Inputs: the two ``.tir`` files, the static stage's ``wheel_load_front/rear`` and the vehicle's
``front/rear.static_camber`` (a vehicle input, read from the XML). For each axle and channel
(Fx over kappa, Fy over alpha) MF5.2 is swept at the wheel load and camber (left and right tyre,
mirrored), the odd part of the axle curve is fitted (:func:`carparam.tyre.fit.fit_axle_curve`) and
D is fitted at ``load_factors`` x the wheel load for the load sensitivity. Published names
(``docs/nomenclature.md``): ``<channel>_<what>_<axle>``, e.g. ``fx_B_front``, ``fy_D0_rear``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, StrictBool, StrictFloat, StrictInt, StrictStr, field_validator, model_validator
from pydantic_core import PydanticCustomError

from carparam.errors import FitDidNotConverge, StageError
from carparam.results import ParameterValue, StageResult
from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples, StageOptions
from carparam.tyre.combined import DRIVE_SLIP_CAPS, LATERAL_USAGES, drive_limit_table
from carparam.tyre.fit import DEFAULTS, TyreFitOptions, fit_axle_curve, fit_load_sensitivity
from carparam.tyre.tir import TyreProperties, check_operating_range, effective_rolling_radius_m, loaded_radius_m

__all__ = ["TyreFitDetail", "compute_tyre_parameters", "TyreOptions", "TyreStage", "STAGE"]


@dataclass(frozen=True, eq=False)
class TyreFitDetail:
    """The fit objects behind a tyre stage result (for figures and tests).

    Attributes
    ----------
    fits : dict
        ``(axle, channel)`` -> :class:`~carparam.tyre.fit.TyreCurveFit` at the wheel load.
    load_sensitivity : dict
        ``(axle, channel)`` -> :class:`~carparam.tyre.fit.LoadSensitivityResult`.
    options : TyreFitOptions
        Options used.
    """

    fits: dict
    load_sensitivity: dict
    options: TyreFitOptions

    @property
    def all_success(self) -> bool:
        """Every fit (nominal and load sweep) converged."""
        return all(f.fit.success for f in self.fits.values()) and all(
            s.all_success for s in self.load_sensitivity.values()
        )


_FACTOR_TEXT = {
    "B": ("stiffness factor B of the simple Magic Formula", {"fx": "1", "fy": "1/rad"}),
    "C": ("shape factor C of the simple Magic Formula", {"fx": "1", "fy": "1"}),
    "D": ("peak factor D = peak force / Fz (ISO-W sign)", {"fx": "1", "fy": "1"}),
    "E": ("curvature factor E of the simple Magic Formula", {"fx": "1", "fy": "1"}),
}
_CHANNEL_TEXT = {"fx": "longitudinal (Fx over kappa)", "fy": "lateral (Fy over alpha)"}


def _operating_warnings(axles, opt: TyreFitOptions) -> dict[str, tuple[str, ...]]:
    """Each axle's inputs checked (load > 0, finite camber) and its .tir range warnings.

    Loads (x load_factors), slips and camber against the .tir validity ranges: refused, or listed
    with out_of_range = "warn"; never clipped silently.
    """
    warnings: dict[str, tuple[str, ...]] = {}
    for pos, tyre, fz, camber in axles:
        if not (fz is not None and np.isfinite(fz) and fz > 0):
            raise StageError(f"tyre stage: {pos} wheel load = {fz} N; expected > 0 (from the static stage)")
        if not np.isfinite(camber):
            raise StageError(f"tyre stage: {pos} camber = {camber} rad; expected a finite angle")
        warnings[pos] = check_operating_range(
            tyre,
            loads_n=[fz, *(f * fz for f in opt.load_factors)],
            kappa_range=opt.kappa_range,
            alpha_range_rad=opt.alpha_range_rad,
            inclination_rad=[camber, -camber],
            policy=opt.out_of_range,
        )
    return warnings


def _fit_axles(axles, opt: TyreFitOptions) -> tuple[dict, dict]:
    """The simple Magic Formula fit and the load-sensitivity fit of each (axle, channel)."""
    fits: dict = {}
    sens: dict = {}
    for pos, tyre, fz, camber in axles:
        for ch in ("fx", "fy"):
            try:
                cf = fit_axle_curve(tyre, ch, fz, camber, position=pos, options=opt, raise_on_failure=True)
                ls = fit_load_sensitivity(tyre, ch, fz, camber, position=pos, options=opt, nominal=cf)
            except FitDidNotConverge as exc:
                raise StageError(f"tyre stage: {exc}") from exc
            fits[(pos, ch)] = cf
            sens[(pos, ch)] = ls
    return fits, sens


def _fit_parameters(pos: str, tyre: TyreProperties, fz: float, fits: dict, sens: dict, opt, source: str) -> dict:
    """An axle's B, C, D, E per channel, then the fit errors, then the load sensitivity (in that order)."""
    P = ParameterValue
    params: dict = {}
    for ch in ("fx", "fy"):
        cf = fits[(pos, ch)]
        where = f"{pos} {_CHANNEL_TEXT[ch]}, {tyre.name}, Fz = {fz:.0f} N"
        for k in "BCDE":
            factor_text, factor_units = _FACTOR_TEXT[k]
            params[f"{ch}_{k}_{pos}"] = P(getattr(cf.fit, k), factor_units[ch], f"{factor_text}; {where}", source)
    for ch in ("fx", "fy"):
        cf = fits[(pos, ch)]
        for name, value, unit, text in (
            ("rms_error", cf.fit.rms_error_pct_of_peak, "%", "RMS fit error against the odd MF5.2 curve, % of peak"),
            (
                "max_error",
                cf.fit.max_error_pct_of_peak,
                "%",
                "largest fit error against the odd MF5.2 curve, % of peak",
            ),
            (
                "offset",
                cf.sweep.offset_left_n,
                "N",
                "MF5.2 force of the left tyre at zero slip (shifts, camber thrust), dropped by the fit",
            ),
            ("even_part_max", cf.sweep.even_part_max_n, "N", "largest even part of the axle curve, dropped by the fit"),
        ):
            params[f"{ch}_{name}_{pos}"] = P(value, unit, f"{text}; {pos} {ch}", source)
    loads = ", ".join(f"{f:g}" for f in opt.load_factors)
    for ch in ("fx", "fy"):
        ls = sens[(pos, ch)]
        params[f"{ch}_D0_{pos}"] = P(
            ls.d0,
            "1",
            f"D at the wheel load from the line D = D0 + D1 (Fz - Fz_ref)/Fz_ref; fits at ({loads}) x Fz; {pos} {ch}",
            source,
        )
        params[f"{ch}_D1_{pos}"] = P(
            ls.d1, "1", f"load sensitivity D1 of D = D0 + D1 (Fz - Fz_ref)/Fz_ref; {pos} {ch}", source
        )
        params[f"{ch}_dD_dFz_{pos}"] = P(ls.dd_dfz_per_n, "1/N", f"dD/dFz = D1 / Fz_ref; {pos} {ch}", source)
        b_loads = ", ".join(f"{f / fz:.3g}" for f in ls.b1_fz_n)
        params[f"{ch}_B1_{pos}"] = P(
            ls.b1,
            _FACTOR_TEXT["B"][1][ch],
            "load sensitivity B1 of B(Fz) = B + B1 (Fz - Fz_ref)/Fz_ref, with this axle's C and E the "
            f"peak at the peak slip of MF5.2 at each load; fits at ({b_loads}) x Fz; {pos} {ch}",
            source,
        )
    return params


def _tir_parameters(pos: str, tyre: TyreProperties, fz: float, camber: float, warnings: tuple[str, ...]) -> dict:
    """An axle's .tir bookkeeping (defaulted coefficients, range warnings), load, camber and radii."""
    P = ParameterValue
    keys = tyre.defaulted_required
    params = {
        f"tir_defaulted_coefficients_{pos}": P(
            float(len(keys)),
            "1",
            f"required coefficients absent from {tyre.name} and taken from MFeval defaults "
            f"([options.tyre] allow_tir_defaults): "
            + (", ".join(f"{k} = {tyre.params[k]:g}" for k in keys) if keys else "none"),
            tyre.name,
        ),
        f"tir_range_warnings_{pos}": P(
            float(len(warnings)),
            "1",
            "loads/slips/camber outside the .tir validity ranges (out_of_range = warn): "
            + ("; ".join(warnings) if warnings else "none"),
            tyre.name,
        ),
        f"wheel_load_{pos}": P(
            float(fz), "N", f"static vertical load per {pos} tyre used for the fits", "static stage"
        ),
        f"camber_{pos}": P(
            float(camber), "rad", f"static {pos} camber (negative: top towards the car centre)", "vehicle XML"
        ),
    }
    if "UNLOADED_RADIUS" in tyre.params and "VERTICAL_STIFFNESS" in tyre.params:
        tir = f"{tyre.name}"
        params[f"unloaded_radius_{pos}"] = P(
            tyre.unloaded_radius_m, "m", f"free {pos} tyre radius ([DIMENSION] UNLOADED_RADIUS)", tir
        )
        params[f"vertical_stiffness_{pos}"] = P(
            tyre.vertical_stiffness_n_per_m,
            "N/m",
            f"{pos} tyre vertical stiffness ([VERTICAL] VERTICAL_STIFFNESS)",
            tir,
        )
        params[f"loaded_radius_{pos}"] = P(
            float(loaded_radius_m(tyre, fz)), "m", f"{pos} loaded radius R0 - Fz/Cz at the wheel load", tir
        )
        params[f"rolling_radius_{pos}"] = P(
            float(effective_rolling_radius_m(tyre, fz)),
            "m",
            f"{pos} effective rolling radius (MF5.2 BREFF/DREFF/FREFF) at the wheel load",
            tir,
        )
    return params


def _rolling_parameters(pos: str, tyre: TyreProperties, notes: list[str]) -> dict:
    """An axle's .tir rolling-resistance law (QSY1/3/4, LONGVL) where complete; what is not published goes to ``notes``."""
    P = ParameterValue
    params: dict = {}
    roll_keys = ("QSY1", "QSY3", "QSY4", "LONGVL")
    if all(k in tyre.params for k in roll_keys):
        tir = f"{tyre.name}"
        for k, what in (
            ("QSY1", "constant part"),
            ("QSY3", "speed part, x |Vx / LONGVL|"),
            ("QSY4", "speed part, x (Vx / LONGVL)^4"),
        ):
            params[f"rolling_resistance_{k.lower()}_{pos}"] = P(
                float(tyre.params[k]),
                "1",
                f"{pos} rolling-resistance moment My = R0 Fz (QSY1 + QSY3 |Vx/LONGVL| + QSY4 (Vx/LONGVL)^4), "
                f"{what} ([ROLLING_COEFFICIENTS] {k})",
                tir,
            )
        params[f"longitudinal_reference_speed_{pos}"] = P(
            float(tyre.params["LONGVL"]),
            "m/s",
            f"{pos} tyre's reference speed Vx of QSY3/QSY4 ([MODEL] LONGVL)",
            tir,
        )
        if float(tyre.params.get("QSY2", 0.0)) != 0.0:
            notes.append(
                f"{tyre.name}: QSY2 = {tyre.params['QSY2']:g} (rolling resistance with Fx) is not published: "
                "the simplified model's rolling resistance has no Fx term"
            )
    elif "QSY1" in tyre.params:
        missing = [k for k in roll_keys if k not in tyre.params]
        notes.append(
            f"{tyre.name}: rolling-resistance coefficients not published ({', '.join(missing)} missing); "
            "the simplified model then takes a flat rolling_resistance"
        )
    return params


def _drive_limit_parameters(tyre: TyreProperties, fz: float, camber: float) -> dict:
    """The driven (rear) axle's drive-force limit under a slip cap and side force (:mod:`carparam.tyre.combined`).

    Three lists: the slip caps (rows), the lateral usages (columns) and the table ``T`` row by row.
    """
    P = ParameterValue
    table = drive_limit_table(tyre, fz, camber)
    where = f"rear, {tyre.name}, MF5.2 combined slip at Fz = {fz:.0f} N"
    return {
        "drive_limit_slip_cap_rear": P(
            list(DRIVE_SLIP_CAPS),
            "1",
            f"traction-control slip caps kappa_cap of the drive-limit table's rows; {where}",
            tyre.name,
        ),
        "drive_limit_lateral_usage_rear": P(
            list(LATERAL_USAGES),
            "1",
            f"lateral usages Fy / Fy0_peak of the drive-limit table's columns; {where}",
            tyre.name,
        ),
        "drive_limit_share_rear": P(
            [float(x) for x in table.ravel()],
            "1",
            "largest Fx / Fx0_peak with 0 <= kappa <= kappa_cap while |Fy| >= usage x Fy0_peak, row by row "
            f"(one row per slip cap, one column per usage); {where}",
            tyre.name,
        ),
    }


def compute_tyre_parameters(
    front: TyreProperties,
    rear: TyreProperties,
    *,
    wheel_load_front_n: float,
    wheel_load_rear_n: float,
    camber_front_rad: float,
    camber_rear_rad: float,
    options: TyreFitOptions | None = None,
    source: str = "MF5.2 sweep + CasADi/IPOPT fit",
) -> StageResult:
    """Simple Magic Formula parameters of front and rear axle.

    Parameters
    ----------
    front, rear : TyreProperties
        Front and rear tyre files.
    wheel_load_front_n, wheel_load_rear_n : float
        Static vertical load per tyre [N] (from the static stage).
    camber_front_rad, camber_rear_rad : float
        Static camber [rad], negative: top of the wheel towards the car centre.
    options : TyreFitOptions, optional
        Sweep and solver options; default :data:`carparam.tyre.fit.DEFAULTS`.
    source : str
        Provenance note of every parameter.

    Returns
    -------
    StageResult
        ``tyre``: for ``axle`` in front/rear and ``ch`` in fx/fy: ``{ch}_B_{axle}``, ``_C``, ``_D``,
        ``_E``; ``{ch}_rms_error_{axle}``, ``{ch}_max_error_{axle}`` [%], ``{ch}_offset_{axle}``,
        ``{ch}_even_part_max_{axle}`` [N], ``{ch}_D0_{axle}``, ``{ch}_D1_{axle}``,
        ``{ch}_dD_dFz_{axle}`` [1/N], ``{ch}_B1_{axle}`` [as B]; and ``wheel_load_{axle}`` [N], ``camber_{axle}`` [rad],
        ``unloaded_radius_{axle}``, ``loaded_radius_{axle}``, ``rolling_radius_{axle}`` [m],
        ``vertical_stiffness_{axle}`` [N/m]; the driven (rear) axle's drive limit under a slip cap,
        ``drive_limit_slip_cap_rear``, ``drive_limit_lateral_usage_rear``, ``drive_limit_share_rear``
        [1] (:func:`carparam.tyre.combined.drive_limit_table`). ``detail`` is a :class:`TyreFitDetail`.

    Raises
    ------
    StageError
        A wheel load <= 0, a non-finite camber or a fit that did not converge.
    """
    opt = options or TyreFitOptions()
    axles = (("front", front, wheel_load_front_n, camber_front_rad), ("rear", rear, wheel_load_rear_n, camber_rear_rad))
    axle_warnings = _operating_warnings(axles, opt)
    fits, sens = _fit_axles(axles, opt)
    params: dict = {}
    roll_notes: list[str] = []  # rolling-resistance coefficients the .tir cannot give
    for pos, tyre, fz, camber in axles:
        params |= _fit_parameters(pos, tyre, fz, fits, sens, opt, source)
        params |= _tir_parameters(pos, tyre, fz, camber, axle_warnings[pos])
        params |= _rolling_parameters(pos, tyre, roll_notes)
    params |= _drive_limit_parameters(rear, wheel_load_rear_n, camber_rear_rad)
    detail = TyreFitDetail(fits=fits, load_sensitivity=sens, options=opt)
    warnings = tuple(w for pos in ("front", "rear") for w in axle_warnings[pos]) + tuple(roll_notes)
    defaults_used = tuple(
        f"tyre {pos}: {params[f'tir_defaulted_coefficients_{pos}'].description}"
        for pos, tyre, _, _ in axles
        if tyre.defaulted_required
    )
    return StageResult(
        "tyre",
        params,
        metrics={"all_success": detail.all_success},
        notes=warnings,
        defaults_used=defaults_used,
        detail=detail,
    )


class TyreOptions(StageOptions):
    """``[options.tyre]``: fields of :class:`carparam.tyre.fit.TyreFitOptions` (SI)."""

    kappa_range: tuple[float, float] = DEFAULTS["kappa_range"]
    alpha_range_rad: tuple[float, float] = DEFAULTS["alpha_range_rad"]
    # strict: a quoted number in car.toml (n_points = "61") is refused, not silently converted
    n_points: StrictInt = Field(DEFAULTS["n_points"], ge=5)
    load_factors: tuple[float, ...] = DEFAULTS["load_factors"]
    lateral_b_load_factors: tuple[float, ...] = DEFAULTS["lateral_b_load_factors"]
    check_limits: StrictBool = DEFAULTS["check_limits"]
    vx_mps: StrictFloat | None = Field(DEFAULTS["vx_mps"], gt=0.0)
    max_iter: StrictInt = Field(DEFAULTS["max_iter"], ge=1)
    tol: StrictFloat = Field(DEFAULTS["tol"], gt=0.0)
    out_of_range: Literal["error", "warn"] = DEFAULTS["out_of_range"]
    # a .tir lacking coefficients its FITTYP needs is refused unless this lets their defaults in:
    # true (every key of MF52_DEFAULTS) or the key names; the keys defaulted are listed in the
    # workbook's tyre sheet (tir_defaulted_coefficients_<axle>) and the run summary
    allow_tir_defaults: StrictBool | tuple[StrictStr, ...] = Field(
        False, description="MF5.2 coefficients a .tir may lack, filled from MFeval defaults (true: any)"
    )

    @field_validator("allow_tir_defaults", mode="before")
    @classmethod
    def _allow_shape(cls, value):
        if isinstance(value, bool) or (isinstance(value, (list, tuple)) and all(isinstance(k, str) for k in value)):
            return value
        raise PydanticCustomError("allow_shape", "expected true, false or a list of coefficient names (strings)")

    @model_validator(mode="after")
    def _check(self):
        self.fit_options()  # the dataclass's own checks (ranges ordered, load factors)
        if not isinstance(self.allow_tir_defaults, bool):
            import difflib

            from carparam.tyre.tir import MF52_DEFAULTS

            bad = []
            for k in self.allow_tir_defaults:
                if k.upper() not in MF52_DEFAULTS:
                    close = difflib.get_close_matches(k.upper(), list(MF52_DEFAULTS), n=3)
                    bad.append(f"{k!r}" + (f" (closest: {', '.join(close)})" if close else ""))
            if bad:
                raise ValueError(
                    f"[options.tyre] allow_tir_defaults: {', '.join(bad)} not a coefficient with a default; "
                    "expected names of MF52_DEFAULTS (carparam.tyre.tir) or true"
                )
        return self

    def fit_options(self) -> TyreFitOptions:
        """As :class:`TyreFitOptions`."""
        return TyreFitOptions(**self.model_dump(exclude={"allow_tir_defaults"}))


class TyreStage(Stage[TyreOptions]):
    """Fit the simple Magic Formula per axle at the static wheel loads and the vehicle's camber."""

    name = "tyre"
    option_examples = OptionExamples(("n_points", "many"), ("n_points", 3, "greater than or equal to 5"))
    description = ".tir (MF5.2) at the static wheel loads and camber -> simple Magic Formula B, C, D, E"
    files = ("tyre_front", "tyre_rear")
    upstream = ("static",)
    vehicle_values = ("front.static_camber", "rear.static_camber")
    Options = TyreOptions

    def run(self, inputs: StageInputs, options: TyreOptions) -> StageResult:
        from carparam.tyre.tir import read_tir

        static = inputs.upstream["static"].result
        car = inputs.car
        allow = options.allow_tir_defaults
        return compute_tyre_parameters(
            read_tir(car.tyre_front.path, allow_defaults=allow),
            read_tir(car.tyre_rear.path, allow_defaults=allow),
            wheel_load_front_n=static.value("wheel_load_front"),
            wheel_load_rear_n=static.value("wheel_load_rear"),
            camber_front_rad=car.vehicle["front.static_camber"],
            camber_rear_rad=car.vehicle["rear.static_camber"],
            options=options.fit_options(),
        )

    def figures(self, result: StageResult, folder) -> list:
        from carparam.tyre.plot import plot_tyre_fits

        return plot_tyre_fits(result.detail, Path(folder))


STAGE = TyreStage()
