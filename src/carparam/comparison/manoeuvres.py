"""Consistency of the simplified model with the full vehicle on the reference manoeuvres.

:func:`compare_with_reference` runs :class:`~carparam.model.DoubleTrackModel` on the conditions of each
reference manoeuvre (the reference-manoeuvre stage's parameters, :data:`REFERENCE_KEYS`) and publishes,
for each metric, the reference value, the model value and the relative error
``(model - reference) / reference``. The metrics are defined by the car (:class:`MetricSpeeds`):

* ``accel_time_0_<v>_kmh`` [s] for each acceleration speed: by default 100 and 200 km/h and the
  highest multiple of 10 km/h up to 95 % of the reference's top speed (:func:`metric_speeds`); from
  standstill (the reference run's first sample) to the speed, full throttle; where the reference
  publishes its traction control's slip cap (``acceleration_tc_slip_target``), the model's driven
  tyres are held to it too (``ModelOptions.drive_slip_limit``); where the workbook has the
  acceleration experiment's measured launch (``acceleration.launch_time`` / ``launch_speed`` /
  ``launch_distance``), the model's standing start begins at its end (``solve_acceleration``);
* ``accel_time_trace`` [s]: the largest ``|t_model(v) - t_reference(v)| / t_reference(v)`` over the
  time-to-speed traces from 20 km/h to 95 % of the reference's top speed (a metric no single shift
  can move in or out); its reference and model values are the two times at that speed;
* ``braking_distance_<from>_<to>_kmh`` [m]: by default from the highest acceleration speed to
  50 km/h at the reference's line pressure, the model braking from the reference's start speed;
* ``ay_max_<v>_kmh`` [m/s2] for every reference cornering speed: steady state, the speed held
  whatever the traction curve (as the speed-controlled reference does);
* ``max_rel_error_<group>``: largest |relative error| of each group, against :data:`TARGETS`.

A metric the car's runs cannot measure (a default speed above the reference's top speed, a
cornering speed the reference held no steady limit at) is published as skipped: its three values
``None`` with the reason (``skipped`` in the entry, ``metrics["skipped"]``), never an error. A speed
*named in the options* that the reference never reaches is bad input: one
:class:`~carparam.errors.InputFileError` naming the option.

:func:`plot_consistency` draws the overlays (speed vs time, distance vs speed under braking, ay_max
vs speed) from the curves kept in the result's ``detail["curves"]`` (in memory, not persisted).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from carparam.comparison.lap import LAP_TIME_TARGET
from carparam.errors import InputFileError, StageError
from carparam.model import DoubleTrackModel, solve_acceleration, solve_braking, solve_max_lateral, top_speed
from carparam.results import ParameterValue, StageResult

__all__ = [
    "REFERENCE_KEYS",
    "TARGETS",
    "METRIC_DEFAULTS",
    "MetricSpeeds",
    "metric_speeds",
    "compare_with_reference",
    "plot_consistency",
    "verdict_markdown",
]

#: reference-manoeuvre parameters the comparison reads: key -> (unit, list or scalar)
REFERENCE_KEYS = {
    "acceleration_time": ("s", "list"),
    "acceleration_speed": ("m/s", "list"),
    "acceleration_distance": ("m", "list"),
    "braking_time": ("s", "list"),
    "braking_speed": ("m/s", "list"),
    "braking_distance": ("m", "list"),
    "braking_start_speed": ("m/s", "scalar"),
    "braking_end_speed": ("m/s", "scalar"),
    "braking_pressure": ("Pa", "scalar"),
    "cornering_speed": ("m/s", "list"),
    "cornering_ay_max": ("m/s2", "list"),
}

#: optional reference keys: the manoeuvre conditions the model then runs under, the cornering
#: speeds the reference reached no steady limit at (and why)
OPTIONAL_REFERENCE_KEYS = {
    "acceleration_tc_slip_target": ("1", "scalar"),
    "cornering_skipped_speed": ("m/s", "list"),
    "cornering_skipped_reason": ("", "list"),
}

#: largest |relative error| per group
TARGETS = {"acceleration": 0.01, "acceleration_trace": 0.01, "braking": 0.02, "cornering": 0.02}

#: how the default metric speeds follow from the car [km/h, 1]
METRIC_DEFAULTS: dict[str, Any] = {
    "acceleration_speeds_kmh": (100.0, 200.0),  # plus the highest step below top_speed_share x top speed
    "speed_step_kmh": 10.0,
    "top_speed_share": 0.95,
    "braking_end_speed_kmh": 50.0,
    "trace_start_speed_kmh": 20.0,
    "trace_step_kmh": 0.5,  # speeds the trace metric compares the two time-to-speed traces at
}
TRACE_METRIC = "accel_time_trace"


def verdict_markdown(published: dict | None, targets: dict = TARGETS) -> str:
    """The consistency verdict in one Markdown line, from the stage's published table (``parameters.json``).

    ``**consistency: 1 of 3 targets missed**: acceleration 0.42 % (target 1 %), braking 1.05 % (target
    2 %), **cornering 3.10 % (target 2 %, missed)**``; without the stage: that it did not run.
    """
    if not published:
        return "**consistency: not checked** (the stage did not run)"
    parts, missed = [], 0
    for group, target in targets.items():
        value = (published.get(f"max_rel_error_{group}") or {}).get("value")
        if value is None:
            parts.append(f"**{group}: no model value (missed)**")
            missed += 1
        elif value > target:
            parts.append(f"**{group} {value * 100:.2f} % (target {target * 100:.0f} %, missed)**")
            missed += 1
        else:
            parts.append(f"{group} {value * 100:.2f} % (target {target * 100:.0f} %)")
    n = len(targets)
    lap = published.get("lap_time_rel_error")
    if lap is not None:  # the driven lap (carparam.comparison.lap), where the car names a track
        n += 1
        if lap.get("value") is None:
            parts.append("**lap_time: not compared (missed)**")
            missed += 1
        elif abs(lap["value"]) > LAP_TIME_TARGET:
            parts.append(f"**lap_time {abs(lap['value']) * 100:.2f} % (target {LAP_TIME_TARGET * 100:.0f} %, missed)**")
            missed += 1
        else:
            parts.append(f"lap_time {abs(lap['value']) * 100:.2f} % (target {LAP_TIME_TARGET * 100:.0f} %)")
    head = f"{missed} of {n} targets missed" if missed else f"all {n} targets met"
    return f"**consistency: {head}**: " + ", ".join(parts)


_SOURCE = "simplified double-track model (carparam.model) vs reference manoeuvre"


@dataclass(frozen=True)
class MetricSpeeds:
    """Speeds of the metrics for one car [m/s] and the metrics skipped (name -> reason).

    Attributes
    ----------
    acceleration_m_s : tuple of float
        Targets of the acceleration-time metrics [m/s].
    braking_m_s : tuple of (float, float) or None
        From and to speed of the braking-distance metric [m/s]; None when skipped.
    trace_m_s : tuple of (float, float) or None
        Speed range of the time-to-speed trace metric [m/s]; None when skipped.
    skipped : dict
        Metric name -> why the car's runs cannot measure it.
    """

    acceleration_m_s: tuple
    braking_m_s: tuple | None
    trace_m_s: tuple | None
    skipped: dict


def _kmh_name(v_kmh: float) -> str:
    return f"{v_kmh:g}".replace(".", "p")


def _accel_name(v_kmh: float) -> str:
    return f"accel_time_0_{_kmh_name(v_kmh)}_kmh"


def _braking_name(v_from_kmh: float, v_to_kmh: float) -> str:
    return f"braking_distance_{_kmh_name(v_from_kmh)}_{_kmh_name(v_to_kmh)}_kmh"


def _option_error(key: str, value, problem: str, where) -> InputFileError:
    return InputFileError(f"[options.consistency] {key} = {value!r}: {problem}", where)


def metric_speeds(top_speed_m_s: float, braking_range_m_s: tuple, options=None, *, where=None) -> MetricSpeeds:
    """The metric speeds of a car from its reference runs and the ``[options.consistency]`` table.

    Parameters
    ----------
    top_speed_m_s : float
        Highest speed of the reference's standing start [m/s].
    braking_range_m_s : (float, float)
        Lowest and highest speed of the reference's braking run [m/s].
    options : object, optional
        ``acceleration_speeds_kmh``, ``braking_speeds_kmh``, ``trace_speeds_kmh`` (each None for
        the default), e.g. :class:`~carparam.stages.consistency.ConsistencyOptions`.
    where : path, optional
        The car.toml, named in the error.

    Returns
    -------
    MetricSpeeds

    Raises
    ------
    InputFileError
        A speed named in the options that the reference's runs do not reach (naming the option,
        the value and the reference's range).
    """
    d = METRIC_DEFAULTS
    top_kmh = top_speed_m_s * 3.6
    share_kmh = d["top_speed_share"] * top_kmh
    skipped: dict[str, str] = {}
    named = getattr(options, "acceleration_speeds_kmh", None)
    if named is not None:
        over = [v for v in named if v >= top_kmh]
        if over:
            raise _option_error(
                "acceleration_speeds_kmh",
                list(named),
                f"{', '.join(f'{v:g}' for v in over)} km/h not below the reference's top speed "
                f"{top_kmh:.1f} km/h; expected speeds the car reaches",
                where,
            )
        accel = sorted(set(named))
    else:
        highest = math.floor(share_kmh / d["speed_step_kmh"] + 1e-9) * d["speed_step_kmh"]
        accel = []
        for v in sorted(set(d["acceleration_speeds_kmh"]) | ({highest} if highest > 0 else set())):
            if v <= share_kmh:
                accel.append(v)
            else:
                skipped[_accel_name(v)] = (
                    f"the reference's top speed is {top_kmh:.1f} km/h; {v:g} km/h is above "
                    f"{d['top_speed_share']:.0%} of it ({share_kmh:.1f} km/h)"
                )
    braking = _braking_speeds(accel, braking_range_m_s, getattr(options, "braking_speeds_kmh", None), skipped, where)
    trace = _trace_speeds(share_kmh, getattr(options, "trace_speeds_kmh", None), top_kmh, skipped, where)
    return MetricSpeeds(tuple(v / 3.6 for v in accel), braking, trace, skipped)


def _braking_speeds(accel_kmh, braking_range_m_s, named, skipped, where):
    lo_kmh, hi_kmh = (v * 3.6 for v in braking_range_m_s)
    tol = 1e-6
    if named is not None:
        v_from, v_to = named
        if not (v_from > v_to > 0 and v_from <= hi_kmh + tol and v_to >= lo_kmh - tol):
            raise _option_error(
                "braking_speeds_kmh",
                list(named),
                f"the reference's braking run covers {lo_kmh:.1f}..{hi_kmh:.1f} km/h; expected [from, to] "
                "inside it with from > to",
                where,
            )
        return (v_from / 3.6, v_to / 3.6)
    v_to = METRIC_DEFAULTS["braking_end_speed_kmh"]
    if not accel_kmh:
        skipped["braking_distance"] = "no acceleration speed to brake from"
        return None
    v_from = max(accel_kmh)
    name = _braking_name(v_from, v_to)
    if v_from <= v_to:
        skipped[name] = f"the highest acceleration speed {v_from:g} km/h is not above {v_to:g} km/h"
        return None
    if v_from > hi_kmh + tol or v_to < lo_kmh - tol:
        skipped[name] = f"the reference's braking run covers {lo_kmh:.1f}..{hi_kmh:.1f} km/h"
        return None
    return (v_from / 3.6, v_to / 3.6)


def _trace_speeds(share_kmh, named, top_kmh, skipped, where):
    if named is not None:
        v_from, v_to = named
        if not (0 < v_from < v_to < top_kmh):
            raise _option_error(
                "trace_speeds_kmh",
                list(named),
                f"expected [from, to] with 0 < from < to below the reference's top speed {top_kmh:.1f} km/h",
                where,
            )
        return (v_from / 3.6, v_to / 3.6)
    v_from = METRIC_DEFAULTS["trace_start_speed_kmh"]
    if share_kmh <= v_from:
        skipped[TRACE_METRIC] = (
            f"the reference's top speed {top_kmh:.1f} km/h leaves nothing between {v_from:g} km/h and "
            f"{METRIC_DEFAULTS['top_speed_share']:.0%} of it"
        )
        return None
    return (v_from / 3.6, share_kmh / 3.6)


def _entry(reference: dict, key: str, unit: str, kind: str, problems: list):
    """One reference value checked against its unit and kind (None and a problem when wrong)."""
    entry = reference.get(key)
    if not isinstance(entry, dict) or "value" not in entry:
        problems.append(f"{key} = {entry!r}; expected {{'value', 'unit'}}")
        return None
    if entry.get("unit") != unit:
        problems.append(f"{key} has unit {entry.get('unit')!r}; expected {unit!r}")
        return None
    v = entry["value"]
    if kind == "list" and unit == "":
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            problems.append(f"{key} = {str(v)[:50]}; expected a list of texts")
            return None
        return list(v)
    if kind == "list":
        arr = np.asarray(v, dtype=float) if isinstance(v, list) and v else None
        if arr is None or arr.ndim != 1 or not np.all(np.isfinite(arr)):
            problems.append(f"{key} = {str(v)[:50]}; expected a list of finite numbers")
            return None
        return arr
    if not isinstance(v, (int, float)) or not math.isfinite(v):
        problems.append(f"{key} = {v!r}; expected a finite number")
        return None
    return float(v)


def _read_reference(reference: dict) -> dict:
    problems: list[str] = []
    out: dict[str, Any] = {}  # a float, an array or a list of texts, by REFERENCE_KEYS kind
    for key, (unit, kind) in REFERENCE_KEYS.items():
        if reference.get(key) is None:
            problems.append(f"{key} missing (reference manoeuvres stage)")
            continue
        value = _entry(reference, key, unit, kind, problems)
        if value is not None:
            out[key] = value
    for key, (unit, kind) in OPTIONAL_REFERENCE_KEYS.items():
        if reference.get(key) is not None:
            value = _entry(reference, key, unit, kind, problems)
            if value is not None:
                out[key] = value
    v = out.get("acceleration_tc_slip_target")
    if v is not None and not 0.0 < v < 1.0:
        problems.append(f"acceleration_tc_slip_target = {v!r}; expected a slip ratio 0 < kappa < 1")
    for group in (
        ("acceleration_time", "acceleration_speed", "acceleration_distance"),
        ("braking_time", "braking_speed", "braking_distance"),
        ("cornering_speed", "cornering_ay_max"),
        ("cornering_skipped_speed", "cornering_skipped_reason"),
    ):
        lens = {k: len(out[k]) for k in group if k in out}
        if len(set(lens.values())) > 1:
            problems.append(f"lengths {lens}; expected equal lengths")
    if problems:
        raise StageError("reference manoeuvres: " + "; ".join(problems))
    return out


def _first_reach_times(t, v, targets) -> np.ndarray:
    """Time at which the trace ``v(t)`` first reaches each target speed [s] (linear; NaN: never)."""
    peak = np.maximum.accumulate(v)
    targets = np.asarray(targets, dtype=float)
    k = np.searchsorted(peak, targets * (1 - 1e-12), side="left")
    out = np.full(targets.shape, np.nan)
    ok = k < len(v)
    kk = k[ok]
    first = kk == 0
    prev = np.maximum(kk - 1, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = (targets[ok] - v[prev]) / (v[kk] - v[prev])
    out[ok] = np.where(first, t[0], t[prev] + frac * (t[kk] - t[prev]))
    return out


def _distance_between(v, s, v_from, v_to) -> float:
    order = np.argsort(v)
    d = np.interp([v_from, v_to], v[order], s[order])
    return float(d[1] - d[0])


def _acceleration_rows(model, ref, speeds: MetricSpeeds, rows, curves) -> None:
    t_ref, v_ref = ref["acceleration_time"], ref["acceleration_speed"]
    top = float(v_ref.max())
    acc_model = model
    if "acceleration_tc_slip_target" in ref:
        acc_model = model.with_options(drive_slip_limit=ref["acceleration_tc_slip_target"])
    v_top = top_speed(acc_model)
    acc = solve_acceleration(
        acc_model, start_speed_m_s=float(v_ref[0]), end_speed_m_s=min(top, 0.999 * v_top), top_speed_m_s=v_top
    )
    t_m, v_m = acc.time_s - acc.time_s[0], acc.speed_m_s
    t_r = t_ref - t_ref[0]
    targets = np.asarray(speeds.acceleration_m_s, dtype=float)
    r_times, m_times = _first_reach_times(t_r, v_ref, targets), _first_reach_times(t_m, v_m, targets)
    for v, r, m in zip(targets, r_times, m_times):
        rows.append((_accel_name(round(v * 3.6, 6)), "acceleration", "s", float(r), float(m), {}))
    if speeds.trace_m_s is not None:
        lo, hi = speeds.trace_m_s
        step = METRIC_DEFAULTS["trace_step_kmh"] / 3.6
        grid = np.append(np.arange(lo, hi, step), hi)
        r_tr, m_tr = _first_reach_times(t_r, v_ref, grid), _first_reach_times(t_m, v_m, grid)
        err = np.abs(m_tr - r_tr) / r_tr
        k = int(np.nanargmax(np.where(np.isfinite(err), err, np.inf)))
        extra = {
            "at_speed": float(grid[k]),
            "at_speed_unit": "m/s",
            "speed_range": [float(lo), float(hi)],
        }
        rows.append((TRACE_METRIC, "acceleration_trace", "s", float(r_tr[k]), float(m_tr[k]), extra))
    curves["acceleration"] = {
        "reference_time": t_ref.tolist(),
        "reference_speed": v_ref.tolist(),
        "model_time": acc.time_s.tolist(),
        "model_speed": acc.speed_m_s.tolist(),
    }


def _braking_rows(model, ref, speeds: MetricSpeeds, rows, curves) -> None:
    v0, v1 = ref["braking_start_speed"], ref["braking_end_speed"]
    brk = solve_braking(model, v0, v1, pressure_pa=ref["braking_pressure"])
    curves["braking"] = {
        "reference_speed": ref["braking_speed"].tolist(),
        "reference_distance": ref["braking_distance"].tolist(),
        "model_speed": brk.speed_m_s.tolist(),
        "model_distance": brk.distance_m.tolist(),
    }
    if speeds.braking_m_s is None:
        return
    v_from, v_to = speeds.braking_m_s
    name = _braking_name(round(v_from * 3.6, 6), round(v_to * 3.6, 6))
    r = _distance_between(ref["braking_speed"], ref["braking_distance"], v_from, v_to)
    rows.append((name, "braking", "m", r, brk.distance_between(v_from, v_to), {}))


def _cornering_rows(model, ref, rows, skipped, curves) -> None:
    v_c = ref["cornering_speed"]
    lat = solve_max_lateral(model, v_c, traction_limit=False)
    for v, r, m in zip(v_c, ref["cornering_ay_max"], lat.ay_max_m_s2):
        rows.append((f"ay_max_{int(round(v * 3.6))}_kmh", "cornering", "m/s2", float(r), float(m), {}))
    for v, reason in zip(ref.get("cornering_skipped_speed", ()), ref.get("cornering_skipped_reason", ())):
        skipped[f"ay_max_{int(round(v * 3.6))}_kmh"] = f"the reference reached no steady cornering limit: {reason}"
    curves["cornering"] = {
        "speed": v_c.tolist(),
        "reference_ay_max": ref["cornering_ay_max"].tolist(),
        "model_ay_max": lat.ay_max_m_s2.tolist(),
    }


def compare_with_reference(
    model: DoubleTrackModel,
    reference: dict,
    *,
    targets: dict | None = None,
    options=None,
    where=None,
) -> StageResult:
    """Compare the simplified model with the reference manoeuvres.

    Parameters
    ----------
    model : DoubleTrackModel
        The model filled from the workbook.
    reference : dict
        The reference manoeuvres' parameters ``{key: {"value", "unit"}}`` (:data:`REFERENCE_KEYS`).
    targets : dict, optional
        Largest |relative error| per group (default :data:`TARGETS`).
    options : object, optional
        Metric speeds (:func:`metric_speeds`); default the car's own.
    where : path, optional
        The car.toml, named in an option error.

    Returns
    -------
    StageResult
        Stage ``consistency``: per metric ``<metric>_reference``, ``<metric>_model``,
        ``<metric>_rel_error``; ``max_rel_error_<group>``. ``metrics`` holds ``targets``,
        ``target_met`` (group -> bool) and ``skipped`` (metric -> reason); ``detail["curves"]``
        both models' curves for the overlays.

    Raises
    ------
    StageError
        A reference key missing or with the wrong unit.
    InputFileError
        A metric speed named in ``options`` that the reference does not reach.
    """
    targets = dict(TARGETS if targets is None else targets)
    ref = _read_reference(reference)
    v_b = ref["braking_speed"]
    speeds = metric_speeds(
        float(ref["acceleration_speed"].max()), (float(v_b.min()), float(v_b.max())), options, where=where
    )
    rows: list[tuple[str, str, str, float, float, dict]] = []  # metric, group, unit, reference, model, extra
    curves: dict[str, dict] = {}
    skipped = dict(speeds.skipped)
    _acceleration_rows(model, ref, speeds, rows, curves)
    _braking_rows(model, ref, speeds, rows, curves)
    _cornering_rows(model, ref, rows, skipped, curves)
    params, worst = _publish_rows(rows, skipped, targets)
    met = {g: bool(worst[g] <= targets[g]) for g in targets}
    notes = (
        tuple(
            f"{g}: largest relative error {worst[g] * 100:.2f} % misses the {targets[g] * 100:.0f} % target"
            for g in targets
            if not met[g]
        )
        + tuple(f"{name} skipped: {why}" for name, why in skipped.items())
        + tuple(model.params.assumptions)
    )
    metrics: dict[str, Any] = {"targets": targets, "target_met": met, "skipped": skipped}
    missed = [
        f"{g} {worst[g] * 100:.2f} % (target {targets[g] * 100:.0f} %)"
        if math.isfinite(worst[g])
        else f"{g} (no model value)"
        for g in targets
        if not met[g]
    ]
    if missed:  # the flow's "published, checks failed" (carparam.stage.Stage.check)
        metrics["check_failed"] = "targets missed: " + ", ".join(missed)
    return StageResult("consistency", params, metrics=metrics, notes=notes, detail={"curves": curves})


def _metric_unit(name: str) -> str:
    return "s" if name.startswith("accel_time") else "m" if name.startswith("braking") else "m/s2"


def _publish_rows(rows, skipped: dict, targets: dict) -> tuple[dict, dict]:
    """The published entries of the measured and the skipped metrics; the largest error per group."""
    P = ParameterValue
    params: dict[str, ParameterValue] = {}
    worst: dict[str, float] = {g: 0.0 for g in targets}
    for name, group, unit, r, m, extra in rows:
        if not math.isfinite(r) or r == 0:
            skipped[name] = f"the reference's value is {r!r} {unit}; expected a non-zero finite value to compare with"
            continue
        err = (m - r) / r if math.isfinite(m) else math.inf
        worst[group] = max(worst[group], abs(err))
        params[f"{name}_reference"] = P(
            r, unit, f"{name}: full vehicle (reference manoeuvre)", "reference manoeuvre", dict(extra)
        )
        params[f"{name}_model"] = P(m if math.isfinite(m) else None, unit, f"{name}: simplified model", _SOURCE)
        params[f"{name}_rel_error"] = P(
            err if math.isfinite(err) else None, "1", f"{name}: (model - reference) / reference", _SOURCE
        )
    for name, why in skipped.items():
        unit = _metric_unit(name)
        for part, u in (("reference", unit), ("model", unit), ("rel_error", "1")):
            params[f"{name}_{part}"] = P(None, u, f"{name}: skipped ({why})", _SOURCE, {"skipped": why})
    for group, w in worst.items():
        params[f"max_rel_error_{group}"] = P(
            w if math.isfinite(w) else None,
            "1",
            f"largest |relative error| of the {group} metrics (target {targets[group] * 100:.0f} %)",
            _SOURCE,
        )
    return params, worst


def plot_consistency(result: StageResult, out_dir: str | os.PathLike) -> dict:
    """Overlay figures of both models (PNG): speed vs time, distance vs speed, ay_max vs speed.

    Returns
    -------
    dict
        Figure name -> path.
    """
    from carparam.io.figures import new_figure, save_figure

    c = result.detail["curves"]
    out = {}
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    specs = (
        (
            "acceleration_speed_time",
            "acceleration",
            "time [s]",
            "speed [km/h]",
            lambda d, w: (np.asarray(d[f"{w}_time"]), np.asarray(d[f"{w}_speed"]) * 3.6),
        ),
        (
            "braking_distance_speed",
            "braking",
            "speed [km/h]",
            "distance from brake onset [m]",
            lambda d, w: (np.asarray(d[f"{w}_speed"]) * 3.6, np.asarray(d[f"{w}_distance"])),
        ),
        (
            "ay_max_speed",
            "cornering",
            "speed [km/h]",
            "maximum lateral acceleration [m/s2]",
            lambda d, w: (np.asarray(d["speed"]) * 3.6, np.asarray(d[f"{w}_ay_max"])),
        ),
    )
    for name, key, xl, yl, xy in specs:
        fig = new_figure(figsize=(7, 4.5))
        ax = fig.subplots()
        for who, style in (("reference", "-"), ("model", "--")):
            x, y = xy(c[key], who)
            ax.plot(
                x,
                y,
                style,
                marker="o" if key == "cornering" else None,
                label="full vehicle (reference)" if who == "reference" else "simplified model",
            )
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.grid(True, lw=0.3)
        ax.legend()
        ax.set_title(f"consistency: {key}")
        fig.tight_layout()
        out[name] = str(save_figure(fig, Path(out_dir) / f"{name}.png"))
    return out
