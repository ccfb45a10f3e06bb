"""The reference lap stage: the full vehicle drives the simplified model's lap of a track.

    reference_lap(static, ..., aero_validation, reference_manoeuvres) -> the model's QSS lap (the
    target) and the full vehicle's driven lap, both on the model's distance grid

Runs when car.toml names a track (``[options.reference_lap] track = "..."``, relative to the car
folder, inside its allowed roots) or the run is given one (``--track FILE``, :func:`with_track`). The target is the QSS lap (:func:`carparam.laptime.qss.simulate_lap`)
of the simplified model the consistency stage uses (:func:`carparam.stages.consistency.model_from_upstream`,
``[options.consistency]``; its driven tyres held to the traction control's slip cap, as for the
standing start) on the track's centre line; the driver (:mod:`carparam.laptime.driven_lap`) takes
its steer feed-forward from the reference manoeuvres' steady-cornering curves and its brake pressure
range from ``[options.braking] max_pressure_bar`` (or ``brake_pressure_max_bar``). The comparison
itself is published by the consistency stage (:mod:`carparam.comparison.lap`).
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from carparam.errors import InputFileError
from carparam.laptime.driven_lap import DriverOptions
from carparam.results import ParameterValue, StageResult, Table
from carparam.stage import Stage, StageInputs
from carparam.stage_options import OptionExamples
from carparam.stages.consistency import MODEL_STAGES, REFERENCE_STAGE

__all__ = [
    "ReferenceLapStage",
    "STAGE",
    "track_path",
    "with_track",
    "check_track_file",
    "rev_limit_rad_s",
    "LAP_TRACES_UNITS",
]

#: Columns of the ``lap_traces`` table (one row per point of the model's lap grid) and their units.
LAP_TRACES_UNITS = {
    "distance": "m",
    "curvature": "1/m",
    "model_time": "s",
    "model_speed": "m/s",
    "model_ax": "m/s2",
    "model_ay": "m/s2",
    "target_speed": "m/s",
    "reference_time": "s",
    "reference_speed": "m/s",
    "reference_ax": "m/s2",
    "reference_an": "m/s2",
    "path_error": "m",
}
_ENVELOPE = {"n_speeds": 20, "n_directions": 36}  # the lap-time flow's grid
_TRACKS: dict[tuple[str, str], object] = {}  # (path, sha256) -> the parsed track (read-only arrays)
_TRACKS_LOCK = threading.Lock()


def _read_track_once(path: Path):
    """The track file parsed once per content in this process (:func:`carparam.laptime.track.read_track`).

    Parsing and the centre-line fit cost about a second and depend on the file alone, so a
    long-lived process (the watcher's ``--run``) reuses the track while its sha256 stays the same.
    Its arrays are made read-only: no run can change what the next one gets.
    """
    from dataclasses import fields

    from carparam.io.car import sha256_file
    from carparam.laptime.track import read_track

    key = (str(path), sha256_file(path))
    with _TRACKS_LOCK:
        track = _TRACKS.get(key)
    if track is None:
        track = read_track(path)
        for f in fields(track):
            value = getattr(track, f.name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        with _TRACKS_LOCK:
            if len(_TRACKS) >= 8:  # the latest contents of a few tracks only
                _TRACKS.pop(next(iter(_TRACKS)))
            _TRACKS[key] = track
    return track


def track_path(car) -> Path:
    """The track file of ``[options.reference_lap] track`` (relative to the car folder, inside its allowed roots).

    A track given on the command line (:func:`with_track`) is an absolute path in a folder of the
    car's ``given_roots``.

    Raises
    ------
    InputFileError
        No track named, a path outside the allowed roots, or no such file.
    """
    from carparam.io.car import load_car, resolve_inside

    rel = car.stage_options("reference_lap").get("track")
    if not rel:
        raise InputFileError("[options.reference_lap] track missing; expected a track CSV path", car.car_toml)
    roots = (*load_car(car.folder).allowed_roots, *getattr(car, "given_roots", ()))
    p = resolve_inside(rel, Path(car.folder), roots, what="[options.reference_lap] track", file=car.car_toml)
    if not p.is_file():
        raise InputFileError(f"[options.reference_lap] track = {rel!r}: no such file {p}", car.car_toml)
    return p


def check_track_file(path) -> Path:
    """``--track FILE`` read as the stage will read it, before any stage runs (its absolute path).

    Raises
    ------
    InputFileError
        No such file, or the file's first problem (:func:`carparam.laptime.track.read_track`: row,
        column, value, expectation).
    """
    from carparam.laptime.track import read_track

    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise InputFileError(f"--track {str(path)!r}: no such file {p}; expected a track CSV", p)
    read_track(p)
    return p


def with_track(car, path):
    """``car`` (:class:`~carparam.inputs.CarInputs`) with its driven lap on the track file ``path``.

    The track replaces any ``[options.reference_lap] track`` of car.toml (the other driver options
    stay), so the stage runs on a car that names none; its folder is allowed as an input root for
    this run. The file is read first (:func:`check_track_file`): a bad track stops the run before
    any stage.
    """
    from dataclasses import replace

    p = check_track_file(path)
    options = dict(car.options)
    options["reference_lap"] = {**_options_table(car), "track": str(p)}
    return replace(car, options=options, given_roots=(*car.given_roots, p.parent))


def without_track(car):
    """``car`` (:class:`~carparam.inputs.CarInputs`) with no driven lap (``--track none``).

    Any ``[options.reference_lap] track`` of car.toml is dropped for this run, so the stage is
    skipped with its reason; the other driver options stay.
    """
    from dataclasses import replace

    options = dict(car.options)
    options["reference_lap"] = {k: v for k, v in _options_table(car).items() if k != "track"}
    return replace(car, options=options)


def _options_table(car) -> dict:
    """``[options.reference_lap]`` of a car (``CarInputs``, ``CarConfig``, or anything with ``car_toml``)."""
    options = getattr(car, "options", None)
    if options is None:
        from carparam.io.tomlfile import read_toml

        options = read_toml(car.car_toml).get("options", {})
    table = options.get("reference_lap", {})
    return table if isinstance(table, dict) else {}


def _steer_map(inputs: StageInputs):
    from carparam.laptime.driven_lap import SteerMap

    t = inputs.upstream["reference_manoeuvres"].read_table("cornering_curves")
    return SteerMap.from_table(t["speed"], t["ay"], t["steering_wheel_angle"], t["body_slip"])


def _start_values(inputs: StageInputs, mapping, options: DriverOptions) -> dict:
    from carparam.manoeuvres.cases import mapping_parameters, semantic_start_values
    from carparam.stages.reference_manoeuvres import ManoeuvreOptions, ReferenceManoeuvresStage

    car = inputs.car
    man = ManoeuvreOptions.from_dict(car.stage_options("reference_manoeuvres"), car.car_toml)
    tyres = {"front": car.tyre_front.path, "rear": car.tyre_rear.path}
    return mapping_parameters(mapping, car.vehicle, tyres) | semantic_start_values(
        mapping,
        driveline_mode=1.0,
        speed_control=0.0,
        steer_mode=0.0,
        throttle=0.0,
        brake_pressure=0.0,
        steering_wheel_angle=0.0,
        rack_ratio=man.rack_ratio_m_per_rad,
        brake_bias_front=ReferenceManoeuvresStage.brake_bias(car),
        tc_slip_target=options.traction_control_slip_target,
        downshift_enabled=1.0,
    )


def rev_limit_rad_s(params) -> float | None:
    """The engine's rev limit [rad/s]: the traction curve's top wheel speed in the top gear.

    ``params`` is the model's :class:`~carparam.model.ModelParameters`; None without gear ratios.
    """
    w, ratios = np.asarray(params.traction_wheel_speed_rad_s, float), params.overall_ratios
    if not ratios or not w.size:
        return None
    return float(w.max()) * float(ratios[-1])


def _brake_pressure_max_pa(car, options: DriverOptions) -> float:
    if options.brake_pressure_max_bar is not None:
        return options.brake_pressure_max_bar * 1e5
    bar = car.stage_options("braking").get("max_pressure_bar")
    if not isinstance(bar, (int, float)) or not bar > 0:
        raise InputFileError(
            f"[options.braking] max_pressure_bar = {bar!r}; expected the brake line pressure range > 0 bar "
            "(or [options.reference_lap] brake_pressure_max_bar)",
            car.car_toml,
        )
    return float(bar) * 1e5


def _deployment_parameters(deployed, driven=None) -> dict:
    """The motor energy on the model's lap and, where the mapping names the FMU's counter, on the driven one."""
    if deployed is None:
        return {}
    P = ParameterValue
    src = "simplified model (QSS lap of the workbook, the motor's deployment rule and energy budget)"
    out = {
        "model_motor_energy_used": P(deployed.energy_used_j, "J", "model: motor energy used on the lap", src),
        "model_motor_energy_spent_at": P(
            deployed.spent_at_m, "m", "model: distance where the motor's budget runs out (None: it lasts the lap)", src
        ),
    }
    energy = None if driven is None else driven.motor_energy_j
    if energy is not None and len(energy):
        src_r = "vehicle-dynamics FMU driven along the model's lap ([signals] motor_energy_used)"
        spent = np.nonzero(energy >= deployed.energy_max_j)[0]
        out["reference_motor_energy_used"] = P(
            float(energy[-1]), "J", "full vehicle: motor energy used on the lap", src_r
        )
        out["reference_motor_energy_spent_at"] = P(
            float(driven.s_m[spent[0]]) if spent.size else None,
            "m",
            "full vehicle: distance where the motor's budget runs out (None: it lasts the lap)",
            src_r,
        )
    return out


def _publish_failure(track, lap, exc: Exception, deployed=None) -> StageResult:
    """The model's lap and why the full vehicle could not drive it (no reference lap time)."""
    P = ParameterValue
    why = " ".join(str(exc).split())
    src_m = "simplified model (QSS lap of the workbook)"
    params = {
        "track_length": P(float(track.length_m), "m", f"track {track.name}: lap length", "track file"),
        "model_lap_time": P(lap.lap_time_s, "s", "model: QSS flying lap time", src_m),
        "reference_lap_time": P(None, "s", f"full vehicle: no driven lap ({why})", "vehicle-dynamics FMU"),
        **_deployment_parameters(deployed),
    }
    return StageResult(
        "reference_lap",
        params,
        {},
        metrics={"check_failed": f"the full vehicle did not drive the lap: {why}"},
        notes=(why,),
    )


def _publish(track, lap, driven, options: DriverOptions, deployed=None) -> StageResult:
    import pandas as pd

    P = ParameterValue
    src_m, src_r = "simplified model (QSS lap of the workbook)", "vehicle-dynamics FMU driven along the model's lap"
    g = driven.on_grid(lap.s_m)
    frame = pd.DataFrame(
        {
            "distance": lap.s_m,
            "curvature": track.kappa_1pm,
            "model_time": lap.time_s,
            "model_speed": lap.speed_m_s,
            "model_ax": lap.ax_m_s2,
            "model_ay": lap.ay_m_s2,
            "target_speed": np.interp(lap.s_m, driven.path.s_m, driven.path.speed_m_s),
            "reference_time": g["time"],
            "reference_speed": g["speed"],
            "reference_ax": g["ax"],
            "reference_an": g["an"],
            "path_error": g["path_error"],
        }
    )
    t_at = np.interp(lap.sector_boundaries_m, driven.s_m, driven.time_s)
    edges = np.concatenate([[0.0], t_at, [driven.lap_time_s]])
    params = {
        "track_length": P(float(track.length_m), "m", f"track {track.name}: lap length", "track file"),
        "model_lap_time": P(lap.lap_time_s, "s", "model: QSS flying lap time", src_m),
        "reference_lap_time": P(driven.lap_time_s, "s", "full vehicle: driven flying lap time", src_r),
        "sector_boundaries": P(list(lap.sector_boundaries_m), "m", "sector boundaries (distance from the line)", src_m),
        "model_sector_times": P(list(lap.sector_times_s), "s", "model: sector times", src_m),
        "reference_sector_times": P([float(x) for x in np.diff(edges)], "s", "full vehicle: sector times", src_r),
        "lowered_corner_start": P([c[0] for c in driven.lowered], "m", "corners the driver lowered: start", src_r),
        "lowered_corner_end": P([c[1] for c in driven.lowered], "m", "corners the driver lowered: end", src_r),
        "lowered_corner_factor": P(
            [c[2] for c in driven.lowered], "1", "corners the driver lowered: fraction of the target speed held", src_r
        ),
        "path_error_max": P(
            float(np.max(np.abs(driven.path_error_m))), "m", "full vehicle: largest |path error|", src_r
        ),
        "path_error_rms": P(
            float(np.sqrt(np.mean(driven.path_error_m**2))), "m", "full vehicle: RMS path error", src_r
        ),
        "driver_retries": P(driven.retries, "1", "segments the driver retried from a saved state", src_r),
        "steer_ratio": P(driven.steer_ratio, "1", "road-wheel steer per steering-wheel angle (measured)", src_r),
        **_deployment_parameters(deployed, driven),
    }
    tables = {
        "lap_traces": Table(
            frame,
            dict(LAP_TRACES_UNITS),
            "per point of the model's lap grid: the model's QSS lap, the driver's final target and the "
            "full vehicle's driven lap (time, speed, tangential / path-normal acceleration, path error)",
        )
    }
    metrics = {**driven.metrics, "simulated_time_s": driven.simulated_time_s}
    notes = tuple(
        f"the driver lowered the target over {a:.0f}-{b:.0f} m to {f:.1%} of the model's speed"
        for a, b, f in driven.lowered
    )
    return StageResult("reference_lap", params, {}, tables=tables, metrics=metrics, notes=notes, detail=(lap, driven))


class ReferenceLapStage(Stage[DriverOptions]):
    """The full vehicle driven along the simplified model's lap of the track car.toml names."""

    name = "reference_lap"
    check = True  # the full vehicle's lap: a check of the workbook, not a parameter of it
    option_examples = OptionExamples(("preview_time_s", "long"), ("speed_factor_min", 1.5, "less than 1"))
    description = "vehicle-dynamics FMU + driver model on the simplified model's QSS lap of a track"
    files = ("vehicle_dynamics_fmu", "vehicle_dynamics_mapping", "tyre_front", "tyre_rear")
    experiments = ("vehicle_dynamics",)
    upstream = MODEL_STAGES + (REFERENCE_STAGE,)  # the simplified model (model_from_upstream) and the cornering curves
    Options = DriverOptions

    def skip_reason(self, car) -> str | None:
        """No vehicle-dynamics experiment, or no track named in ``[options.reference_lap]``."""
        reason = super().skip_reason(car)
        if reason is None and not _options_table(car).get("track"):
            reason = (
                f"the car names no track ([options.reference_lap] track in {car.car_toml.name}); "
                "the reference_lap stage drives the full vehicle on one (or give one: --track FILE)"
            )
        return reason

    def key_values(self, car) -> dict:
        """The track file's content and the option tables of other stages it reads."""
        from carparam.io.car import sha256_file

        named = bool(_options_table(car).get("track"))
        return {
            "track_sha256": sha256_file(track_path(car)) if named else None,
            "consistency": car.stage_options("consistency"),
            "reference_manoeuvres": car.stage_options("reference_manoeuvres"),
            "braking": car.stage_options("braking"),
        }

    def run(self, inputs: StageInputs, options: DriverOptions) -> StageResult:
        from carparam.fmu.mapping import read_experiment_mapping
        from carparam.fmu.pool import current_pool
        from carparam.laptime.deployment import budgeted_lap
        from carparam.laptime.driven_lap import (
            CannotFollowTrack,
            DriverLostPath,
            drive_path_isolated,
            drive_paths,
            path_from_lap,
        )
        from carparam.laptime.qss import Upshifts, simulate_lap
        from carparam.model import build_envelope
        from carparam.stages.consistency import ConsistencyOptions, model_from_upstream

        car = inputs.car
        copt = ConsistencyOptions.from_table(car.stage_options("consistency"), stage="consistency", path=car.car_toml)
        # the car's traction control holds the driven wheels' slip, as in the consistency stage's
        # standing start: the model's driven tyres are held to the same cap
        model = model_from_upstream(inputs, copt).with_options(drive_slip_limit=options.traction_control_slip_target)
        track = _read_track_once(track_path(car))
        p = model.params
        envelope = build_envelope(model, **_ENVELOPE)
        shifts = p.shift_wheel_speed_rad_s * p.rolling_radius_rear_m
        # the upshifts take the time the car's straight-line acceleration measured (the workbook's)
        gears = {
            "shift_speed_m_s": shifts,
            "upshifts": Upshifts.from_model(model, top_speed_m_s=envelope.top_speed_m_s),
        }
        # a hybrid's motor deploys by the car's rule until its energy budget is spent
        deployed = budgeted_lap(model, envelope, track, **_ENVELOPE, **gears)
        lap = simulate_lap(envelope, track, **gears) if deployed is None else deployed.lap
        mapping = read_experiment_mapping(inputs.file("vehicle_dynamics_mapping"))
        job = dict(
            fmu_path=inputs.file("vehicle_dynamics_fmu"),
            mapping=mapping,
            path=path_from_lap(track, lap),
            options=options,
            start_values=_start_values(inputs, mapping, options),
            brake_pressure_max_pa=_brake_pressure_max_pa(car, options),
            steer_map=_steer_map(inputs),
            rev_limit_rad_s=rev_limit_rad_s(p),
        )
        # on a worker of the run's FMU pool where there is one (it has the vehicle FMU open from the
        # manoeuvres), else in a child of its own: bounded by the same timeout either way
        pool = current_pool()
        try:
            driven = drive_paths([job], pool)[0] if pool is not None else drive_path_isolated(**job)
        except (DriverLostPath, CannotFollowTrack) as exc:
            # a check reports: the full vehicle's failure to drive the lap is its result
            return _publish_failure(track, lap, exc, deployed)
        return _publish(track, lap, driven, options, deployed)

    def figures(self, result: StageResult, folder) -> list:
        return []


STAGE = ReferenceLapStage()
