"""Prefect task of the suspension stage: sweep FMUs (or CSV files) -> MR tables -> polynomial fits.

One stage for both axles::

    suspension(front FMU + mapping | front CSV + column mapping,
               rear FMU + mapping | rear CSV + column mapping, [options.suspension])
        -> one tidy sweep table per axle (CSV), parameters.json entries ``front_corner_damper`` ...
           ``rear_arb`` (polynomial coefficients, basis, r2, range), one figure per element

Cached on the FMUs' and mappings' contents (the reference FMUs carry the XML's ``<kinematics>``
hardpoints, baked in at build time), the resolved FMU start values, the options (sweep ranges,
fit options) and the carparam sources of ``STAGE_MODULES["suspension"]``; not on ``n_jobs`` /
``dask_address``, which change where the sweep runs, not its result.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from prefect import task

from tasks.common import (STAGE_MODULES, STAGE_TASK_OPTIONS, input_hashes, publish_link, publish_table,
                          stage_code_version)
from tasks.progress import task_progress

__all__ = ["suspension_stage", "SWEEP_OPTION_KEYS"]

STAGE = "suspension"
STAGE_MODULES[STAGE] = ["suspension.py", "fmu", "artefacts.py", "units.py", "sources.py", "errors.py"]

#: Top-level keys of ``[options.suspension]`` shared by both axles' sweep specs (an axle's own table wins).
SWEEP_OPTION_KEYS = ("ramp_time_s", "experiments")


def _split_options(options: dict | None) -> tuple[dict, dict]:
    """``[options.suspension]`` -> ({axle: sweep option table}, fit options)."""
    from carparam.errors import InputFileError
    from carparam.suspension import DEFAULTS

    opts = dict(options or {})
    shared = {k: opts.pop(k) for k in SWEEP_OPTION_KEYS if k in opts}
    sweeps = {}
    for axle in ("front", "rear"):
        table = opts.pop(axle, None)
        if table is not None and not isinstance(table, dict):
            raise InputFileError(f"[options.suspension] {axle} = {table!r}; expected a table of sweep ranges "
                                 "({ wheel_travel_min_mm = ..., wheel_travel_max_mm = ..., ... })")
        sweeps[axle] = None if table is None else {**shared, **table}
    unknown = sorted(set(opts) - set(DEFAULTS) - {"steer_unit"})
    if unknown:
        raise InputFileError(f"[options.suspension] {', '.join(unknown)}: unknown option(s); expected front, rear, "
                             f"{', '.join(SWEEP_OPTION_KEYS)} or fit options {sorted(DEFAULTS)}")
    return sweeps, opts


def _column_units(table, mapping) -> dict:
    """SI unit of each column of a sweep table (sidecar metadata)."""
    from carparam.suspension import SEMANTIC_COLUMNS
    from carparam.units import si_unit

    units = {"time": "s", "held_m": "m"}
    for col in table.columns:
        if col in SEMANTIC_COLUMNS:
            u = SEMANTIC_COLUMNS[col][1]
            units[col] = table.attrs.get("steer_unit", u) if col == "steer" else u
        elif mapping is not None and col in mapping.signals:
            units[col] = si_unit(mapping.signals[col].unit)
    if "steer_held" in table.columns:
        units["steer_held"] = table.attrs.get("steer_unit", "m")
    return units


@task(name=STAGE, **STAGE_TASK_OPTIONS)
def suspension_stage(car_id: str, front_fmu: dict | None, front_mapping: dict, rear_fmu: dict | None,
                     rear_mapping: dict, options: dict, out_dir: str, n_jobs: int = 1,
                     dask_address: str | None = None, front_csv: dict | None = None, rear_csv: dict | None = None,
                     start_values: dict | None = None) -> dict:
    """Sweep both axles (or read their CSVs), fit every element's MR polynomial, store tables and plots.

    Parameters
    ----------
    car_id : str
        Car id (artifact keys).
    front_fmu, rear_fmu : dict or None
        File records of the sweep FMUs (``None`` for an axle given as CSV).
    front_mapping, rear_mapping : dict
        File records of the axle's mapping: an experiment mapping (``[inputs]``, ``[signals]``) for
        the FMU route, a column mapping (``[columns]``, ``docs/suspension-csv.md``) for the CSV route.
    options : dict
        ``[options.suspension]``: ``front`` / ``rear`` sweep ranges
        (:meth:`carparam.suspension.SweepSpec.from_options`), shared ``ramp_time_s`` /
        ``experiments``, and fit options (:data:`carparam.suspension.DEFAULTS`).
    out_dir : str
        The run's output folder (artefacts, ``.chunks`` of the sweep batch).
    n_jobs, dask_address
        Fan-out of the sweep runs (not part of the cache key).
    front_csv, rear_csv : dict, optional
        File records of sweep-result CSVs (the CSV route; an axle's CSV is used instead of its FMU).
    start_values : dict, optional
        ``{"front": {...}, "rear": {...}}`` FMU start values resolved from the mappings'
        ``[parameters]`` (:func:`carparam.suspension.sweep_start_values`); part of the cache key.

    Returns
    -------
    dict
        ``{"stage": "suspension", "parameters", "metrics", "artefacts"}``; artefacts ``sweep_front``,
        ``sweep_rear`` (tables), ``parameters`` (JSON) and ``figure:<parameter>`` (PNG).
    """
    import matplotlib

    matplotlib.use("Agg")

    from carparam.artefacts import ArtefactStore
    from carparam.errors import StageError
    from carparam.fmu import read_experiment_mapping
    from carparam.suspension import (SweepSpec, compute_suspension_parameters, plot_suspension_fits,
                                     read_suspension_csv, run_sweep, sweep_cases)

    code = stage_code_version(STAGE)
    inputs = input_hashes(front_fmu=front_fmu, front_mapping=front_mapping, rear_fmu=rear_fmu, rear_mapping=rear_mapping,
                          front_csv=front_csv, rear_csv=rear_csv)
    sweeps, fit_opts = _split_options(options)
    sources = {"front": (front_fmu, front_mapping, front_csv), "rear": (rear_fmu, rear_mapping, rear_csv)}
    plans, total = {}, 0
    for axle, (fmu, mapping, csv) in sources.items():
        if csv is not None:
            plans[axle] = ("csv", None)
        elif fmu is not None:
            if sweeps[axle] is None:
                from carparam.errors import InputFileError

                raise InputFileError(f"[options.suspension] {axle} missing; expected the {axle} sweep ranges "
                                     "({ wheel_travel_min_mm = ..., wheel_travel_max_mm = ..., ... }) for the "
                                     "sweep FMU")
            spec = SweepSpec.from_options(sweeps[axle], where=f"[options.suspension] {axle}")
            plans[axle] = ("fmu", sweep_cases(spec))
            total += len(plans[axle][1])
        else:
            raise StageError(f"suspension {axle}: neither a sweep FMU nor a CSV; expected "
                             f"[experiments.suspension_{axle}] fmu = \"...\" or csv = \"...\" in car.toml")

    store = ArtefactStore(out_dir)
    tables, artefacts, metrics = {}, {}, {}
    t0 = time.perf_counter()
    with task_progress(car_id, STAGE, max(total, 1)) as progress:
        done = 0
        for axle, (route, cases) in plans.items():
            fmu, mapping_rec, csv = sources[axle]
            if route == "csv":
                table = read_suspension_csv(csv["path"], mapping_rec["path"],
                                            required=("z_left", "z_right") + (("steer",) if axle == "front" else ()))
                mapping = None
                metrics[f"{axle}_source"] = "csv"
            else:
                mapping = read_experiment_mapping(mapping_rec["path"])

                def _progress(n_done, _n, offset=done):
                    progress(offset + n_done, total)

                table = run_sweep(fmu["path"], cases, mapping, start_values=(start_values or {}).get(axle),
                                  n_jobs=n_jobs, dask_address=dask_address,
                                  chunk_cache=str(Path(out_dir) / ".chunks"), progress=_progress)
                done += len(cases)
                metrics[f"{axle}_source"] = "fmu"
                metrics[f"{axle}_runs"] = len(cases)
            metrics[f"{axle}_rows"] = int(len(table))
            tables[axle] = table
            artefacts[f"sweep_{axle}"] = store.write_table(STAGE, f"sweep_{axle}", table, inputs=inputs, code=code,
                                                           units=_column_units(table, mapping))
    metrics["sweep_wall_s"] = round(time.perf_counter() - t0, 3)

    steer_unit = tables["front"].attrs.get("steer_unit")
    fit_options = dict(fit_opts)
    if steer_unit and "steer_unit" not in fit_options:
        fit_options["steer_unit"] = steer_unit
    result = compute_suspension_parameters(tables["front"], tables["rear"], options=fit_options)

    what = {"corner_damper": "corner damper", "torsion_bar": "torsion bar", "heave_spring": "heave spring",
            "heave_damper": "heave damper", "arb": "anti-roll bar"}
    params = {}
    for name, fit in result.fits.items():
        axle, elem = name.split("_", 1)
        route = plans[axle][0]
        src = (f"suspension sweep FMU ({Path(sources[axle][0]['path']).name})" if route == "fmu"
               else f"suspension sweep CSV ({Path(sources[axle][2]['path']).name})")
        params[name] = {**fit.as_parameter(), "source": f"{src}, least-squares polynomial",
                        "description": f"{axle} {what[elem]} motion ratio: polynomial in "
                                       f"({', '.join(fit.variables)}), coefficients in basis order"}
    metrics["min_r2"] = min((p["r2"] for p in params.values()), default=float("nan"))
    artefacts["parameters"] = store.write_json(STAGE, "parameters", {"stage": STAGE, "code_version": code,
                                                                     "parameters": params}, inputs=inputs, code=code)
    with tempfile.TemporaryDirectory() as tmp:
        for png in plot_suspension_fits(result, tmp, options={k: v for k, v in fit_opts.items()
                                                             if k != "steer_unit"}):
            fig = png.stem.lower().replace(" ", "-")
            artefacts[f"figure:{fig}"] = store.write_bytes(STAGE, fig, "png", png.read_bytes(), inputs=inputs,
                                                           code=code)
    publish_table(car_id, STAGE, params)
    for key, rec in artefacts.items():
        if key.startswith("figure:"):
            publish_link(car_id, STAGE, key.split(":", 1)[1], store.path(rec), "MR data and polynomial fit")
        elif key.startswith("sweep_"):
            publish_link(car_id, STAGE, key, store.path(rec), f"{key.split('_', 1)[1]} axle sweep table (SI)")
    return {"stage": STAGE, "parameters": params, "metrics": metrics, "artefacts": artefacts}
