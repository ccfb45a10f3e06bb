"""Lap consistency: the simplified model's QSS lap against the full vehicle's driven lap of the same track.

Published by the consistency stage where the ``reference_lap`` stage ran (car.toml names a track):

* ``lap_time_reference`` / ``lap_time_model`` / ``lap_time_rel_error`` ((model - reference) /
  reference; target :data:`LAP_TIME_TARGET`), the same per sector (lists);
* ``lap_speed_difference_max`` (model - full vehicle, the largest |difference| [m/s]) and
  ``lap_speed_difference_max_distance`` where it is, ``lap_speed_difference_rms``;
* ``lap_time_loss_braking`` / ``_mid_corner`` / ``_traction`` / ``_straight``: the full vehicle's
  time minus the model's, summed over the points of each phase of the model's lap (braking
  ``ax < -PHASE_AX``, traction ``ax > PHASE_AX``, mid-corner ``|ax| <= PHASE_AX`` in a corner,
  straight otherwise); they add up to the lap-time difference;
* the corners where the driver lowered its target (start, end, fraction held) and the path error.

Figures: speed vs distance of both laps with their difference, the time delta vs distance, the g-g
diagram of both laps.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from carparam.results import ParameterValue, StageResult

__all__ = [
    "LAP_STAGE",
    "LAP_TIME_TARGET",
    "PHASE_AX_M_S2",
    "lap_stage_runs",
    "add_lap_consistency",
    "plot_lap_consistency",
]

#: The stage that drives the full vehicle on the lap.
LAP_STAGE = "reference_lap"
#: Target of the lap-time relative error [1].
LAP_TIME_TARGET = 0.01
#: Longitudinal acceleration of the model's lap that separates braking / traction from mid-corner [m/s2].
PHASE_AX_M_S2 = 0.5
#: Curvature above which a point is in a corner [1/m].
PHASE_CORNER_1PM = 1.0 / 1000.0
_SOURCE = "simplified model vs full vehicle on the lap"


def lap_stage_runs(car) -> bool:
    """Whether the ``reference_lap`` stage runs for this car (it names a track and has the vehicle FMU)."""
    from carparam.stages.reference_lap import STAGE

    return STAGE.skip_reason(car) is None


def _phases(frame) -> dict[str, np.ndarray]:
    ax, k = frame["model_ax"].to_numpy(), np.abs(frame["curvature"].to_numpy())
    braking = ax < -PHASE_AX_M_S2
    traction = ax > PHASE_AX_M_S2
    mid = ~braking & ~traction & (k > PHASE_CORNER_1PM)
    return {"braking": braking, "traction": traction, "mid_corner": mid, "straight": ~(braking | traction | mid)}


def add_lap_consistency(result: StageResult, inputs) -> StageResult:
    """``result`` (the consistency stage's) with the lap metrics, where the lap stage ran; else unchanged."""
    up = inputs.upstream.get(LAP_STAGE)
    if up is None:
        return result
    P = ParameterValue
    lap = {k: e["value"] for k, e in up.result.parameter_table().items()}
    if lap.get("reference_lap_time") is None:  # the full vehicle did not drive the lap: said, not compared
        why = up.result.metrics.get("check_failed", "the driven lap has no lap time")
        params = dict(result.parameters)
        params["lap_time_rel_error"] = P(None, "1", f"lap time: skipped ({why})", _SOURCE, {"skipped": why})
        return dataclasses.replace(
            result, parameters=params, notes=tuple(result.notes) + (f"lap time not compared: {why}",)
        )
    frame = up.read_table("lap_traces")
    t_ref, t_mod = float(lap["reference_lap_time"]), float(lap["model_lap_time"])
    err = (t_mod - t_ref) / t_ref
    s_ref, s_mod = np.asarray(lap["reference_sector_times"], float), np.asarray(lap["model_sector_times"], float)
    dv = (frame["model_speed"] - frame["reference_speed"]).to_numpy()
    k = int(np.argmax(np.abs(dv)))
    # time each point takes to the next one, both laps (the last point closes the lap)
    dt_ref = np.diff(np.append(frame["reference_time"].to_numpy(), t_ref))
    dt_mod = np.diff(np.append(frame["model_time"].to_numpy(), t_mod))
    params = dict(result.parameters)
    params["lap_time_reference"] = P(t_ref, "s", "lap time: full vehicle (driven lap)", "reference lap")
    params["lap_time_model"] = P(t_mod, "s", "lap time: simplified model (QSS)", _SOURCE)
    params["lap_time_rel_error"] = P(
        err, "1", f"lap time: (model - reference) / reference (target {LAP_TIME_TARGET:.0%})", _SOURCE
    )
    params["sector_time_reference"] = P(s_ref.tolist(), "s", "sector times: full vehicle", "reference lap")
    params["sector_time_model"] = P(s_mod.tolist(), "s", "sector times: simplified model", _SOURCE)
    params["sector_time_rel_error"] = P(
        ((s_mod - s_ref) / s_ref).tolist(), "1", "sector times: relative error", _SOURCE
    )
    params["lap_speed_difference_max"] = P(
        float(dv[k]), "m/s", "speed: model - full vehicle, largest |difference|", _SOURCE
    )
    params["lap_speed_difference_max_distance"] = P(
        float(frame["distance"].iloc[k]), "m", "where the largest speed difference is (distance from the line)", _SOURCE
    )
    params["lap_speed_difference_rms"] = P(float(np.sqrt(np.mean(dv**2))), "m/s", "speed: RMS difference", _SOURCE)
    for phase, sel in _phases(frame).items():
        params[f"lap_time_loss_{phase}"] = P(
            float(np.sum(dt_ref[sel] - dt_mod[sel])),
            "s",
            f"lap time: full vehicle - model over the model's {phase.replace('_', '-')} points",
            _SOURCE,
        )
    for key in (
        "lowered_corner_start",
        "lowered_corner_end",
        "lowered_corner_factor",
        "path_error_max",
        "path_error_rms",
    ):
        e = up.result.parameter_table()[key]
        params[f"lap_{key}"] = P(e["value"], e["unit"], f"driven lap: {e['description']}", "reference lap")
    met = abs(err) <= LAP_TIME_TARGET
    metrics = {
        **result.metrics,
        "targets": {**result.metrics.get("targets", {}), "lap_time": LAP_TIME_TARGET},
        "target_met": {**result.metrics.get("target_met", {}), "lap_time": bool(met)},
    }
    if not met:  # the flow's "published, checks failed", beside the manoeuvres' misses
        miss = f"lap_time {abs(err) * 100:.2f} % (target {LAP_TIME_TARGET * 100:.0f} %)"
        prior = metrics.get("check_failed")
        metrics["check_failed"] = f"{prior}, {miss}" if prior else f"targets missed: {miss}"
    notes = result.notes + (
        () if met else (f"lap_time: relative error {err * 100:.2f} % misses the {LAP_TIME_TARGET:.0%} target",)
    )
    detail = {**(result.detail or {}), "lap": frame}
    return dataclasses.replace(result, parameters=params, metrics=metrics, notes=notes, detail=detail)


def plot_lap_consistency(result: StageResult, out_dir) -> list[Path]:
    """Overlay figures of both laps (PNG): speed vs distance (with the difference), time delta, g-g."""
    from carparam.io.figures import new_figure, save_figure

    frame = (result.detail or {}).get("lap")
    if frame is None:
        return []
    s = frame["distance"].to_numpy()
    out = []
    fig = new_figure(figsize=(10, 6))
    a1, a2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    a1.plot(s, frame["model_speed"] * 3.6, label="simplified model (QSS)")
    a1.plot(s, frame["reference_speed"] * 3.6, label="full vehicle (driven)", lw=0.9)
    a1.set(ylabel="speed [km/h]", title="lap: speed vs distance")
    a1.legend(fontsize=8)
    a2.plot(s, (frame["model_speed"] - frame["reference_speed"]) * 3.6, color="k", lw=0.8)
    a2.set(xlabel="distance [m]", ylabel="model - full [km/h]")
    out.append(save_figure(fig, Path(out_dir) / "lap_speed_distance.png"))
    fig = new_figure(figsize=(10, 4))
    ax = fig.subplots()
    ax.plot(s, frame["reference_time"] - frame["model_time"], color="k")
    ax.set(xlabel="distance [m]", ylabel="full vehicle - model [s]", title="lap: time delta vs distance")
    out.append(save_figure(fig, Path(out_dir) / "lap_time_delta.png"))
    fig = new_figure(figsize=(6, 6))
    ax = fig.subplots()
    g = 9.80665
    ax.plot(frame["model_ay"] / g, frame["model_ax"] / g, ".", ms=1.5, label="simplified model (QSS)")
    ax.plot(frame["reference_an"] / g, frame["reference_ax"] / g, ".", ms=1.5, label="full vehicle (driven)")
    ax.set(xlabel="lateral [g]", ylabel="longitudinal [g]", title="lap: g-g")
    ax.legend(fontsize=8, markerscale=6)
    out.append(save_figure(fig, Path(out_dir) / "lap_gg.png"))
    return out
