"""Consistency of the simplified model with the full vehicle on the reference manoeuvres.

:func:`compare_with_reference` runs :class:`~carparam.model.DoubleTrackModel` on the conditions of each
reference manoeuvre (issue 11's StageResult parameters, :data:`REFERENCE_KEYS`) and publishes, for each
metric, the reference value, the model value and the relative error ``(model - reference) / reference``:

* ``accel_time_0_100_kmh``, ``accel_time_0_200_kmh``, ``accel_time_0_250_kmh`` [s]: from standstill
  (the reference run's first sample) to the speed, full throttle; where the reference publishes its
  traction control's slip cap (``acceleration_tc_slip_target``), the model's driven tyres are held
  to it too (``ModelOptions.drive_slip_limit``); where the workbook has the acceleration
  experiment's measured launch (``acceleration.launch_time`` / ``launch_speed`` /
  ``launch_distance``), the model's standing start begins at its end (``solve_acceleration``);
* ``braking_distance_250_50_kmh`` [m]: from 250 to 50 km/h at the reference's line pressure, the
  model braking from the reference's start speed;
* ``ay_max_<v>_kmh`` [m/s2] for every reference cornering speed: steady state, the speed held
  whatever the traction curve (as the speed-controlled reference does);
* ``max_rel_error_acceleration``, ``max_rel_error_braking``, ``max_rel_error_cornering``: largest
  |relative error| of each group, against the targets :data:`TARGETS` (1 %, 2 %, 2 %).

:func:`plot_consistency` draws the overlays (speed vs time, distance vs speed under braking, ay_max
vs speed) from the curves kept in the result's ``detail["curves"]`` (in memory, not persisted).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from carparam.errors import StageError
from carparam.model import DoubleTrackModel, solve_acceleration, solve_braking, solve_max_lateral, top_speed
from carparam.results import ParameterValue, StageResult

__all__ = ["REFERENCE_KEYS", "TARGETS", "compare_with_reference", "plot_consistency", "verdict_markdown"]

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

#: optional reference keys: the manoeuvre conditions the model then runs under
OPTIONAL_REFERENCE_KEYS = {"acceleration_tc_slip_target": ("1", "scalar")}

#: largest |relative error| per group
TARGETS = {"acceleration": 0.01, "braking": 0.02, "cornering": 0.02}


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
    head = f"{missed} of {len(targets)} targets missed" if missed else f"all {len(targets)} targets met"
    return f"**consistency: {head}**: " + ", ".join(parts)


ACCEL_SPEEDS_KMH = (100, 200, 250)
BRAKING_KMH = (250, 50)
_SOURCE = "simplified double-track model (carparam.model) vs reference manoeuvre"


def _read_reference(reference: dict) -> dict:
    problems = []
    out: dict[str, Any] = {}  # a float or an array, by REFERENCE_KEYS kind
    for key, (unit, kind) in REFERENCE_KEYS.items():
        entry = reference.get(key)
        if entry is None:
            problems.append(f"{key} missing (reference manoeuvres stage)")
            continue
        if not isinstance(entry, dict) or "value" not in entry:
            problems.append(f"{key} = {entry!r}; expected {{'value', 'unit'}}")
            continue
        if entry.get("unit") != unit:
            problems.append(f"{key} has unit {entry.get('unit')!r}; expected {unit!r}")
            continue
        v = entry["value"]
        if kind == "list":
            arr = np.asarray(v, dtype=float) if isinstance(v, list) and v else None
            if arr is None or arr.ndim != 1 or not np.all(np.isfinite(arr)):
                problems.append(f"{key} = {str(v)[:50]}; expected a list of finite numbers")
                continue
            out[key] = arr
        else:
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                problems.append(f"{key} = {v!r}; expected a finite number")
                continue
            out[key] = float(v)
    for group in (
        ("acceleration_time", "acceleration_speed", "acceleration_distance"),
        ("braking_time", "braking_speed", "braking_distance"),
        ("cornering_speed", "cornering_ay_max"),
    ):
        lens = {k: len(out[k]) for k in group if k in out}
        if len(set(lens.values())) > 1:
            problems.append(f"lengths {lens}; expected equal lengths")
    for key, (unit, _) in OPTIONAL_REFERENCE_KEYS.items():
        entry = reference.get(key)
        if entry is None:
            continue
        v = entry.get("value") if isinstance(entry, dict) else None
        if not isinstance(entry, dict) or entry.get("unit") != unit:
            problems.append(f"{key} = {entry!r}; expected {{'value', 'unit': {unit!r}}}")
        elif not isinstance(v, (int, float)) or not 0.0 < v < 1.0:
            problems.append(f"{key} = {v!r}; expected a slip ratio 0 < kappa < 1")
        else:
            out[key] = float(v)
    if problems:
        raise StageError("reference manoeuvres: " + "; ".join(problems))
    return out


def _time_to_speed(t, v, target, label):
    i = np.nonzero(v >= target * (1 - 1e-12))[0]
    if len(i) == 0:
        raise StageError(
            f"reference acceleration reaches {v.max() * 3.6:.1f} km/h; expected {target * 3.6:.0f} km/h for {label}"
        )
    k = int(i[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (target - v[k - 1]) / (v[k] - v[k - 1]) * (t[k] - t[k - 1]))


def _distance_between(v, s, v_from, v_to, label):
    tol = 1e-9 * v_from
    if not (v.max() >= v_from - tol and v.min() <= v_to + tol):
        raise StageError(
            f"reference braking covers {v.min() * 3.6:.1f}..{v.max() * 3.6:.1f} km/h; expected "
            f"{v_to * 3.6:.0f}..{v_from * 3.6:.0f} km/h for {label}"
        )
    order = np.argsort(v)
    d = np.interp([v_from, v_to], v[order], s[order])
    return float(d[1] - d[0])


def compare_with_reference(model: DoubleTrackModel, reference: dict, *, targets: dict | None = None) -> StageResult:
    """Compare the simplified model with the reference manoeuvres.

    Parameters
    ----------
    model : DoubleTrackModel
        The model filled from the workbook.
    reference : dict
        The reference manoeuvres' parameters ``{key: {"value", "unit"}}`` (:data:`REFERENCE_KEYS`).
    targets : dict, optional
        Largest |relative error| per group (default :data:`TARGETS`).

    Returns
    -------
    StageResult
        Stage ``consistency``: per metric ``<metric>_reference``, ``<metric>_model``,
        ``<metric>_rel_error``; ``max_rel_error_<group>``. ``metrics`` holds ``targets`` and
        ``target_met`` (group -> bool); ``detail["curves"]`` both models' curves for the overlays.

    Raises
    ------
    StageError
        A reference key missing, with the wrong unit or not covering the metric's range.
    """
    targets = dict(TARGETS if targets is None else targets)
    ref = _read_reference(reference)
    rows: list[tuple[str, str, str, float, float]] = []  # metric, group, unit, reference, model

    # acceleration from the reference's first sample, under its traction control's slip cap if published
    t_ref, v_ref = ref["acceleration_time"], ref["acceleration_speed"]
    top = float(v_ref.max())
    acc_model = model
    if "acceleration_tc_slip_target" in ref:
        acc_model = model.with_options(drive_slip_limit=ref["acceleration_tc_slip_target"])
    acc = solve_acceleration(
        acc_model, start_speed_m_s=float(v_ref[0]), end_speed_m_s=min(top, 0.999 * top_speed(acc_model))
    )
    for kmh in ACCEL_SPEEDS_KMH:
        name = f"accel_time_0_{kmh}_kmh"
        r = _time_to_speed(t_ref, v_ref, kmh / 3.6, name) - float(t_ref[0])
        m = acc.time_to_speed(kmh / 3.6) - float(acc.time_s[0]) if acc.speed_m_s.max() >= kmh / 3.6 else math.nan
        rows.append((name, "acceleration", "s", r, m))

    # braking at the reference pressure, from its start speed
    v0, v1 = ref["braking_start_speed"], ref["braking_end_speed"]
    brk = solve_braking(model, v0, v1, pressure_pa=ref["braking_pressure"])
    name = f"braking_distance_{BRAKING_KMH[0]}_{BRAKING_KMH[1]}_kmh"
    r = _distance_between(
        ref["braking_speed"], ref["braking_distance"], BRAKING_KMH[0] / 3.6, BRAKING_KMH[1] / 3.6, name
    )
    m = brk.distance_between(BRAKING_KMH[0] / 3.6, BRAKING_KMH[1] / 3.6)
    rows.append((name, "braking", "m", r, m))

    # steady-state cornering, the speed held
    v_c = ref["cornering_speed"]
    lat = solve_max_lateral(model, v_c, traction_limit=False)
    for v, r, m in zip(v_c, ref["cornering_ay_max"], lat.ay_max_m_s2):
        rows.append((f"ay_max_{int(round(v * 3.6))}_kmh", "cornering", "m/s2", float(r), float(m)))

    P = ParameterValue
    params: dict[str, ParameterValue] = {}
    worst: dict[str, float] = {g: 0.0 for g in targets}
    for name, group, unit, r, m in rows:
        if r == 0:
            raise StageError(f"reference {name} = 0 {unit}; expected a non-zero value to compare with")
        err = (m - r) / r if math.isfinite(m) else math.inf
        worst[group] = max(worst[group], abs(err))
        params[f"{name}_reference"] = P(r, unit, f"{name}: full vehicle (reference manoeuvre)", "reference manoeuvre")
        params[f"{name}_model"] = P(m if math.isfinite(m) else None, unit, f"{name}: simplified model", _SOURCE)
        params[f"{name}_rel_error"] = P(
            err if math.isfinite(err) else None, "1", f"{name}: (model - reference) / reference", _SOURCE
        )
    for group, w in worst.items():
        params[f"max_rel_error_{group}"] = P(
            w if math.isfinite(w) else None,
            "1",
            f"largest |relative error| of the {group} metrics (target {targets[group] * 100:.0f} %)",
            _SOURCE,
        )
    met = {g: bool(worst[g] <= targets[g]) for g in targets}
    notes = tuple(
        f"{g}: largest relative error {worst[g] * 100:.2f} % misses the {targets[g] * 100:.0f} % target"
        for g in targets
        if not met[g]
    ) + tuple(model.params.assumptions)
    curves = {
        "acceleration": {
            "reference_time": t_ref.tolist(),
            "reference_speed": v_ref.tolist(),
            "model_time": acc.time_s.tolist(),
            "model_speed": acc.speed_m_s.tolist(),
        },
        "braking": {
            "reference_speed": ref["braking_speed"].tolist(),
            "reference_distance": ref["braking_distance"].tolist(),
            "model_speed": brk.speed_m_s.tolist(),
            "model_distance": brk.distance_m.tolist(),
        },
        "cornering": {
            "speed": v_c.tolist(),
            "reference_ay_max": ref["cornering_ay_max"].tolist(),
            "model_ay_max": lat.ay_max_m_s2.tolist(),
        },
    }
    return StageResult(
        "consistency", params, metrics={"targets": targets, "target_met": met}, notes=notes, detail={"curves": curves}
    )


def plot_consistency(result: StageResult, out_dir: str | os.PathLike) -> dict:
    """Overlay figures of both models (PNG): speed vs time, distance vs speed, ay_max vs speed.

    Returns
    -------
    dict
        Figure name -> path.
    """
    from carparam.figures import new_figure, save_figure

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
