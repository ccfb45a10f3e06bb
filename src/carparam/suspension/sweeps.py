"""The generic sweep set of a suspension FMU (thesis 6.2): spec, cases, inputs, batch run, table."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from carparam.errors import InputFileError, StageError

__all__ = [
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
]


#: Defaults of the sweep experiments (one place); ``SweepSpec`` fields without a value here are required.
SWEEP_DEFAULTS: dict[str, Any] = {
    "steer_min": 0.0,  # smallest held steer [m of rack travel or rad of steering angle]
    "steer_max": 0.0,  # largest held steer [m or rad]
    "steer_steps": 1,  # discrete steer values (1: the mid value only)
    "opposite_steps": 5,  # discrete opposite-wheel positions / average travels
    "ramp_points": 61,  # samples of one ramp
    "ramp_time_s": 1.0,  # duration of one ramp [s]
    "steer_unit": "m",  # "m": rack travel, "rad": steering angle
}

#: The sweep experiments (thesis 6.2), in case order within one steer value.
EXPERIMENTS = ("one_wheel", "parallel", "opposite")

#: Semantic inputs of a sweep FMU (``[inputs]`` of its mapping): name -> dimension(s) allowed.
SWEEP_INPUTS = {"z_left": ("length",), "z_right": ("length",), "steer": ("length", "angle")}

# [options.suspension] <axle> keys: base name -> (SweepSpec field, dimension)
_SPEC_QUANTITIES = {
    "wheel_travel_min": ("wheel_travel_min_m", "length"),
    "wheel_travel_max": ("wheel_travel_max_m", "length"),
    "rack_travel_min": ("steer_min", "length"),
    "rack_travel_max": ("steer_max", "length"),
    "steer_angle_min": ("steer_min", "angle"),
    "steer_angle_max": ("steer_max", "angle"),
}
_SPEC_PLAIN = {
    "steer_steps": int,
    "opposite_steps": int,
    "ramp_points": int,
    "ramp_time_s": float,
    "experiments": tuple,
}


@dataclass(frozen=True)
class SweepSpec:
    """Ranges of the suspension sweep experiments of one axle (the generic sweep set).

    Attributes
    ----------
    wheel_travel_min_m, wheel_travel_max_m : float
        Full rebound (< 0) and full bump (> 0) wheel-centre travel [m].
    steer_min, steer_max : float
        Range of the held steer [m of rack travel, or rad of steering angle: ``steer_unit``];
        0, 0 at a rear axle.
    steer_steps : int
        Discrete steer values over the range (1: the mid value).
    opposite_steps : int
        Discrete opposite-wheel positions (``one_wheel``) and average travels (``opposite``).
    ramp_points : int
        Samples along one ramp.
    ramp_time_s : float
        Duration of one ramp [s].
    steer_unit : str
        ``m`` (rack travel) or ``rad`` (steering angle).
    experiments : tuple of str
        Subset of :data:`EXPERIMENTS`.

    Raises
    ------
    InputFileError
        A range that does not contain the design position, a count below 1, an unknown experiment.
    """

    wheel_travel_min_m: float
    wheel_travel_max_m: float
    steer_min: float = SWEEP_DEFAULTS["steer_min"]
    steer_max: float = SWEEP_DEFAULTS["steer_max"]
    steer_steps: int = SWEEP_DEFAULTS["steer_steps"]
    opposite_steps: int = SWEEP_DEFAULTS["opposite_steps"]
    ramp_points: int = SWEEP_DEFAULTS["ramp_points"]
    ramp_time_s: float = SWEEP_DEFAULTS["ramp_time_s"]
    steer_unit: str = SWEEP_DEFAULTS["steer_unit"]
    experiments: tuple = EXPERIMENTS

    def __post_init__(self):
        object.__setattr__(self, "experiments", tuple(self.experiments))
        if not self.wheel_travel_min_m < 0.0 < self.wheel_travel_max_m:
            raise InputFileError(
                f"sweep wheel travel [{self.wheel_travel_min_m * 1e3:g}, "
                f"{self.wheel_travel_max_m * 1e3:g}] mm; expected min < 0 < max"
            )
        if self.steer_min > self.steer_max:
            raise InputFileError(
                f"sweep steer range [{self.steer_min:g}, {self.steer_max:g}] {self.steer_unit}; expected min <= max"
            )
        for name in ("steer_steps", "opposite_steps"):
            if int(getattr(self, name)) < 1:
                raise InputFileError(f"sweep {name} = {getattr(self, name)}; expected >= 1")
        if int(self.ramp_points) < 2:
            raise InputFileError(f"sweep ramp_points = {self.ramp_points}; expected >= 2")
        if not self.ramp_time_s > 0.0:
            raise InputFileError(f"sweep ramp_time_s = {self.ramp_time_s}; expected > 0")
        if self.steer_unit not in ("m", "rad"):
            raise InputFileError(f"sweep steer_unit = {self.steer_unit!r}; expected 'm' (rack travel) or 'rad'")
        bad = [e for e in self.experiments if e not in EXPERIMENTS]
        if bad or not self.experiments:
            raise InputFileError(
                f"sweep experiments {list(self.experiments)}; expected a non-empty subset of {list(EXPERIMENTS)}"
            )

    @classmethod
    def from_options(cls, options: dict, *, where: str = "[options.suspension]") -> SweepSpec:
        """A spec from ``car.toml`` options (one axle's table).

        Keys: ``wheel_travel_min_mm`` / ``wheel_travel_max_mm`` (or ``_m``; required), either
        ``rack_travel_min_mm`` / ``rack_travel_max_mm`` (``_m``) or ``steer_angle_min_deg`` /
        ``steer_angle_max_deg`` (``_rad``), ``steer_steps``, ``opposite_steps``, ``ramp_points``,
        ``ramp_time_s``, ``experiments``.

        Raises
        ------
        InputFileError
            An unknown key, a unit suffix of the wrong kind, a missing wheel travel, rack and steer
            angle mixed, or a bad value (the message starts with ``where``).
        """
        from carparam.units import UnitError, dimension, to_si

        values: dict[str, Any] = {}
        kinds = set()
        for key, value in dict(options).items():
            if key in _SPEC_PLAIN:
                conv = _SPEC_PLAIN[key]
                try:
                    values[key] = tuple(str(v) for v in value) if conv is tuple else conv(value)
                except (TypeError, ValueError):
                    raise InputFileError(f"{where} {key} = {value!r}; expected {conv.__name__}") from None
                continue
            base, _, unit = key.rpartition("_")
            if base not in _SPEC_QUANTITIES:
                allowed = [f"{b}_{'mm' if d == 'length' else 'deg'}" for b, (_, d) in _SPEC_QUANTITIES.items()]
                raise InputFileError(f"{where} {key}: unknown key; expected some of {allowed + list(_SPEC_PLAIN)}")
            fld, dim = _SPEC_QUANTITIES[base]
            try:
                ok = dimension(unit) == dim
            except UnitError:
                ok = False
            if not ok:
                raise InputFileError(
                    f"{where} {key}: unit suffix {unit!r}; expected a {dim} unit "
                    f"({'mm, m' if dim == 'length' else 'deg, rad'})"
                )
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise InputFileError(f"{where} {key} = {value!r}; expected a number")
            if fld.startswith("steer"):
                kinds.add(dim)
            values[fld] = float(to_si(float(value), unit))
        if len(kinds) > 1:
            raise InputFileError(f"{where}: both rack_travel_* and steer_angle_* given; expected one of them")
        missing = [f for f in ("wheel_travel_min_m", "wheel_travel_max_m") if f not in values]
        if missing:
            raise InputFileError(
                f"{where}: {', '.join(m[:-2] + '_mm' for m in missing)} missing; expected the "
                "full rebound and full bump wheel travel"
            )
        if kinds:
            values["steer_unit"] = "m" if kinds == {"length"} else "rad"
        try:
            return cls(**values)
        except InputFileError as exc:
            raise InputFileError(f"{where}: {exc}") from None

    def steer_values(self) -> np.ndarray:
        """Discrete held steer values [m or rad]."""
        if self.steer_steps == 1:
            return np.array([0.5 * (self.steer_min + self.steer_max)])
        return np.linspace(self.steer_min, self.steer_max, self.steer_steps)

    def opposite_values_m(self) -> np.ndarray:
        """Discrete opposite-wheel travels of the ``one_wheel`` runs [m]."""
        if self.opposite_steps == 1:
            return np.array([0.0])
        return np.linspace(self.wheel_travel_min_m, self.wheel_travel_max_m, self.opposite_steps)

    def average_values_m(self) -> np.ndarray:
        """Discrete average travels of the ``opposite`` runs (across half the range) [m]."""
        if self.opposite_steps == 1:
            return np.array([0.0])
        return np.linspace(0.5 * self.wheel_travel_min_m, 0.5 * self.wheel_travel_max_m, self.opposite_steps)


@dataclass(frozen=True)
class SweepCase:
    """One sweep run: experiment, held values and the wheel-travel time series.

    Attributes
    ----------
    experiment : str
        ``one_wheel``, ``parallel`` or ``opposite``.
    steer : float
        Steer held during the run [m of rack travel or rad].
    held_m : float
        Right-wheel travel (``one_wheel``) or average travel (``opposite``) held [m]; 0 for ``parallel``.
    time_s, z_left_m, z_right_m : numpy.ndarray
        Time [s] and wheel-centre travels [m] of the ramp.
    """

    experiment: str
    steer: float
    held_m: float
    time_s: np.ndarray
    z_left_m: np.ndarray
    z_right_m: np.ndarray

    @property
    def rack_m(self) -> float:
        """The held steer as rack travel [m] (reference car)."""
        return self.steer


def _smooth_ramp(n: int) -> np.ndarray:
    """0 -> 1 in n samples, cosine-smoothed (zero slope at both ends)."""
    s = np.linspace(0.0, 1.0, n)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def sweep_cases(spec: SweepSpec, *, experiments=None) -> list[SweepCase]:
    """The sweep set of an axle: steer values x (experiments x held wheel positions).

    For each steer value: ``one_wheel`` (left wheel ramped from full rebound to full bump by a
    cosine-smoothed ramp, right wheel held at each of :meth:`SweepSpec.opposite_values_m`),
    ``parallel`` (both wheels ramped together), ``opposite`` (the travel difference ramped at each
    of :meth:`SweepSpec.average_values_m`, both wheels inside the range).

    Parameters
    ----------
    spec : SweepSpec
        Ranges and counts.
    experiments : sequence of str, optional
        Subset of :data:`EXPERIMENTS` (default ``spec.experiments``).

    Returns
    -------
    list of SweepCase
        ``steer_steps * (opposite_steps + 1 + opposite_steps)`` runs with every experiment.
    """
    experiments = tuple(experiments or spec.experiments)
    bad = set(experiments) - set(EXPERIMENTS)
    if bad:
        raise InputFileError(f"experiments {sorted(bad)}; expected some of {', '.join(EXPERIMENTS)}")
    n = int(spec.ramp_points)
    t = np.linspace(0.0, float(spec.ramp_time_s), n)
    ramp = _smooth_ramp(n)
    zlo, zhi = spec.wheel_travel_min_m, spec.wheel_travel_max_m
    full = zlo + (zhi - zlo) * ramp
    cases = []
    for u in spec.steer_values():
        if "one_wheel" in experiments:
            for zo in spec.opposite_values_m():
                cases.append(SweepCase("one_wheel", float(u), float(zo), t, full, np.full(n, zo)))
        if "parallel" in experiments:
            cases.append(SweepCase("parallel", float(u), 0.0, t, full, full.copy()))
        if "opposite" in experiments:
            for za in spec.average_values_m():
                half = min(zhi - za, za - zlo)
                dz = -2 * half + 4 * half * ramp
                cases.append(SweepCase("opposite", float(u), float(za), t, za + 0.5 * dz, za - 0.5 * dz))
    return cases


def sweep_inputs(mapping) -> dict:
    """The ``[inputs]`` of a sweep mapping: ``{semantic: SignalMap}`` (``z_left``, ``z_right``, ``steer``).

    Parameters
    ----------
    mapping : carparam.fmu.ExperimentMapping
        Read with :func:`carparam.fmu.mapping.read_experiment_mapping`; ``[inputs]`` is in ``mapping.extra``.

    Raises
    ------
    InputFileError
        ``[inputs]`` missing or incomplete, an unknown semantic name, an entry without ``variable``,
        a unit of the wrong kind.
    """
    from carparam.fmu.mapping import SignalMap
    from carparam.units import UnitError, dimension

    raw = mapping.extra.get("inputs")
    if not isinstance(raw, dict):
        raise InputFileError(
            "[inputs] missing; expected z_left, z_right (and steer at a steered axle) = "
            '{ variable = "<FMU input>", unit = "m" }',
            mapping.path,
        )
    out = {}
    for sem, entry in raw.items():
        if sem not in SWEEP_INPUTS:
            raise InputFileError(
                f"[inputs] {sem}: unknown semantic name; expected some of {list(SWEEP_INPUTS)}", mapping.path
            )
        if isinstance(entry, str):
            entry = {"variable": entry}
        if not isinstance(entry, dict) or not isinstance(entry.get("variable"), str):
            raise InputFileError(
                f'[inputs] {sem} = {entry!r}; expected {{ variable = "...", unit = "..." }}', mapping.path
            )
        unit = str(entry.get("unit", "m"))
        try:
            dim = dimension(unit)
        except UnitError as exc:
            raise InputFileError(f"[inputs] {sem}: {exc}", mapping.path) from None
        if dim not in SWEEP_INPUTS[sem]:
            raise InputFileError(
                f"[inputs] {sem}: unit {unit!r} ({dim}); expected a {' or '.join(SWEEP_INPUTS[sem])} unit", mapping.path
            )
        out[sem] = SignalMap(sem, entry["variable"], unit)
    for sem in ("z_left", "z_right"):
        if sem not in out:
            raise InputFileError(
                f"[inputs] {sem} missing; expected the FMU input of the {sem.split('_')[1]} wheel-centre travel",
                mapping.path,
            )
    return out


def sweep_start_values(mapping, *, vehicle=None, tyres: dict | None = None, options: dict | None = None) -> dict:
    """FMU start values of a sweep mapping's ``[parameters]`` (``{}`` when it has none).

    ``vehicle`` / ``tyres`` are needed only for ``vehicle:`` / ``tir.*:`` sources (see
    :func:`carparam.io.sources.make_resolver`); the values are in the FMU's units.
    """
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.io.sources import make_resolver

    if isinstance(mapping, (str, os.PathLike)):
        mapping = read_experiment_mapping(mapping)
    return mapping.start_values(make_resolver(vehicle, tyres, options, mapping.path))


def sweep_table(cases: list[SweepCase], data: list[dict], *, key_columns=("z_left", "z_right", "steer")):
    """One tidy table of a sweep set: ``case``, ``experiment``, ``steer_held``, ``held_m``, then the data.

    Parameters
    ----------
    cases : list of SweepCase
        The runs, in order.
    data : list of dict
        Per run ``{column: array}`` (SI), equal lengths within a run.
    key_columns : sequence of str
        Columns whose repetition marks a repeated sample (a co-simulation runner records the
        initial pose twice, and the held last sample): a row equal to the previous one in all of
        those present is dropped.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    frames = []
    for k, (case, cols) in enumerate(zip(cases, data)):
        df = pd.DataFrame({n: np.asarray(v, float) for n, v in cols.items()})
        keys = [c for c in key_columns if c in df.columns]
        if keys and len(df) > 1:
            zz = df[keys].to_numpy()
            keep = np.ones(len(df), bool)
            keep[1:] = np.any(np.abs(np.diff(zz, axis=0)) > 1e-15, axis=1)
            df = df[keep]
        df.insert(0, "held_m", case.held_m)
        df.insert(0, "steer_held", case.steer)
        df.insert(0, "experiment", case.experiment)
        df.insert(0, "case", k)
        frames.append(df)
    if not frames:
        raise StageError("sweep table: no runs; expected at least one sweep case")
    return pd.concat(frames, ignore_index=True)


def run_sweep(
    fmu_path: str | os.PathLike,
    cases: list[SweepCase],
    mapping,
    *,
    start_values: dict | None = None,
    n_jobs: int = 1,
    chunk_size: int | None = None,
    dask_address: str | None = None,
    chunk_cache: str | os.PathLike | None = None,
    progress=None,
    key_columns=("z_left", "z_right", "steer"),
):
    """Run a sweep set on a sweep FMU with :func:`carparam.fmu.batch.run_batch`; one tidy table (SI).

    Parameters
    ----------
    fmu_path : path
        The FMU: inputs wheel travels (and steer), outputs wheel travels, element displacements, MRs.
    cases : list of SweepCase
        From :func:`sweep_cases`.
    mapping : ExperimentMapping or path
        ``[inputs]`` (semantic ``z_left``, ``z_right``, ``steer`` -> FMU inputs, :func:`sweep_inputs`),
        ``[signals]`` (semantic -> FMU variables recorded: :data:`SEMANTIC_COLUMNS` names and any
        others, e.g. element displacements), ``[experiment] step_size`` (default: the ramp's
        sample interval), ``[parameters]``.
    start_values : dict, optional
        FMU start values (default: the mapping's ``[parameters]`` that need no vehicle,
        :func:`sweep_start_values`).
    n_jobs, chunk_size, dask_address, chunk_cache, progress
        Passed to :func:`carparam.fmu.batch.run_batch`.
    key_columns : sequence of str
        See :func:`sweep_table`.

    Returns
    -------
    pandas.DataFrame
        ``case``, ``experiment``, ``steer_held``, ``held_m`` and one column per signal
        (semantic names, SI); ``steer`` filled with the held value when the mapping has a steer
        input but no steer signal. ``attrs["steer_unit"]`` is ``m`` or ``rad`` (from the steer input).

    Raises
    ------
    InputFileError
        Incomplete ``[inputs]`` / ``[signals]``, or steer values but no steer input.
    FmuError
        Missing FMU variables, failed runs.
    """
    from carparam.fmu.batch import run_batch
    from carparam.fmu.mapping import read_experiment_mapping
    from carparam.units import dimension

    if isinstance(mapping, (str, os.PathLike)):
        mapping = read_experiment_mapping(mapping)
    inputs = sweep_inputs(mapping)
    cases = _checked_sweep(mapping, inputs, cases, key_columns)
    if start_values is None:
        start_values = sweep_start_values(mapping)
    step = mapping.step_size or float(cases[0].time_s[1] - cases[0].time_s[0])
    res = run_batch(
        fmu_path,
        _batch_cases(cases, inputs, start_values),
        output=mapping.output_variables(),
        n_jobs=n_jobs,
        chunk_size=chunk_size,
        dask_address=dask_address,
        chunk_cache=chunk_cache,
        progress=progress,
        step_size=step,
        **mapping.run_limits(),
    )
    table = sweep_table(cases, _semantic_runs(mapping, inputs, cases, res), key_columns=key_columns)
    if "steer" in inputs:
        table.attrs["steer_unit"] = "m" if dimension(inputs["steer"].unit) == "length" else "rad"
    return table


def _semantic_runs(mapping, inputs: dict, cases: list[SweepCase], results: list) -> list[dict]:
    """Each run's signals by semantic name (SI), the held steer filled in where no steer signal is recorded."""
    data = []
    for c, r in zip(cases, results):
        sig = mapping.to_semantic(r)
        sig.pop("time")  # the runner's communication time (may lead the pose by a step): not kept
        if "steer" in inputs and "steer" not in sig:
            sig["steer"] = np.full(len(r), c.steer)
        data.append(sig)
    return data


def _checked_sweep(mapping, inputs: dict, cases, key_columns) -> list[SweepCase]:
    """The cases as a list, after checking the mapping has a signal per key column and a steer input where needed.

    Raises InputFileError (a key column without a signal, steer values without a steer input) or
    StageError (no cases).
    """
    for sem in key_columns:
        if sem != "steer" and sem not in mapping.signals:
            raise InputFileError(
                f"[signals] {sem} missing; expected the FMU variable of the solved {sem} "
                "(the input variable itself if the FMU has no such output)",
                mapping.path,
            )
    cases = list(cases)
    if not cases:
        raise StageError("run_sweep: no cases; expected the list of sweep_cases(spec)")
    if "steer" not in inputs and any(c.steer != 0.0 for c in cases):
        raise InputFileError(
            "[inputs] steer missing but the sweep holds steer values "
            f"{sorted({c.steer for c in cases})}; expected the FMU input of the rack travel or "
            "steering angle",
            mapping.path,
        )
    return cases


def _batch_cases(cases: list[SweepCase], inputs: dict, start_values: dict) -> list:
    """One FMU run per sweep case: its ramps as input time series in the FMU's units, held one sample past the end."""
    from carparam.fmu.batch import BatchCase
    from carparam.units import from_si

    names = list(inputs)
    dtype = [("time", float)] + [(inputs[n].variable, float) for n in names]
    batch = []
    for c in cases:
        series = {"z_left": c.z_left_m, "z_right": c.z_right_m, "steer": np.full(len(c.time_s), c.steer)}
        dt = float(c.time_s[1] - c.time_s[0])
        inp = np.empty(len(c.time_s) + 1, dtype=dtype)
        inp["time"][:-1] = c.time_s
        inp["time"][-1] = c.time_s[-1] + dt  # one held sample: the last ramp point is recorded
        for n in names:
            v = np.asarray(from_si(np.asarray(series[n], float), inputs[n].unit), float)
            inp[inputs[n].variable][:-1] = v
            inp[inputs[n].variable][-1] = v[-1]
        batch.append(BatchCase(start_values=dict(start_values) or None, inputs=inp, stop_time=float(inp["time"][-1])))
    return batch
