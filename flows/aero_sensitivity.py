"""The aero sensitivity flow (thesis figure 30): error and training time vs network and data size.

    python -m flows.aero_sensitivity [--car data/cars/f3-ref] [--out out] [--nodes 25 50 100 200]
                                     [--sizes 2048 4096 8192 16384]

Reuses the full-car flow's training-data stage (same cache: an unchanged map FMU, mapping, map and
options take the table from ``<out>/<car id>/.cache``), then trains one network per node count
(two hidden layers each, whole table) and one default-size network per training-set size (the
map nodes plus the first ``size`` Sobol points), with the car's ``[options.aero_sensitivity]``
(or, without it, ``[options.aero_training]``). Each network's off-grid error against the map
over the training box is measured. Writes the table (CSV) and the plot (PNG) under
``<out>/<car id>/artefacts/aero_sensitivity``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("PREFECT_HOME", str(REPO / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("PREFECT_UI_ENABLED", "true")

from prefect import flow, get_run_logger  # noqa: E402
from prefect.utilities.annotations import quote  # noqa: E402

from carparam.errors import CarparamError  # noqa: E402
from carparam.inputs import CarInputs  # noqa: E402
from carparam.stages import aero  # noqa: E402
from tasks.stage_task import run_stage  # noqa: E402

DEFAULT_CAR = "data/cars/f3-ref"
DEFAULT_NODES = (25, 50, 100, 200)
DEFAULT_SIZES = (2048, 4096, 8192, 16384)


@flow(name="aero-sensitivity", log_prints=True)
def aero_sensitivity_flow(
    car: str = DEFAULT_CAR,
    out: str = "out",
    nodes: list[int] | None = None,
    n_jobs: int = 2,
    dask_address: str | None = None,
    training_overrides: dict | None = None,
    sizes: list[int] | None = None,
) -> dict:
    """Train one aero network per node count and per training-set size on the car's data.

    Parameters
    ----------
    car : str
        Car folder (with ``car.toml`` and ``[experiments.aero_map]``).
    out : str
        Output root; results go to ``<out>/<car id>``.
    nodes : list of int, optional
        Nodes per hidden layer, one network each (default 25, 50, 100, 200).
    n_jobs : int
        Local worker processes for the FMU runs of the training data.
    dask_address : str, optional
        ``tcp://host:port`` of a Dask scheduler for those runs.
    training_overrides : dict, optional
        Training options replacing the car's (e.g. ``{"lbfgs_iterations": 800}``).
    sizes : list of int, optional
        Interior training points, one default-size network each (default 2048, 4096, 8192,
        16384; an empty list skips this sweep).

    Returns
    -------
    dict
        ``car``, ``out_dir``, ``table`` and ``figure`` (paths) and ``rows`` (the table).
    """
    logger = get_run_logger()
    inputs = CarInputs.from_folder(car)
    inputs.experiment("aero_map")
    out_dir = str((Path(out) / inputs.id).resolve())
    common: dict[str, Any] = dict(car=quote(inputs), out_dir=out_dir, n_jobs=n_jobs, dask_address=dask_address)
    storage = Path(out_dir) / ".cache"
    data = run_stage.with_options(name=aero.TRAINING_DATA.name, result_storage=storage)(
        stage=quote(aero.TRAINING_DATA), upstream={}, **common
    )
    training = inputs.stage_options("aero_sensitivity") or inputs.stage_options("aero_training")
    training = dict(training)
    training.update(training_overrides or {})
    training["nodes"] = [int(n) for n in (nodes or DEFAULT_NODES)]
    training["sizes"] = [int(n) for n in (DEFAULT_SIZES if sizes is None else sizes)]
    study = run_stage.with_options(name=aero.SENSITIVITY.name, result_storage=storage)(
        stage=quote(aero.SENSITIVITY), upstream={"aero_training_data": data}, options=training, **common
    )
    rows = study["result"]["metrics"]["rows"]
    lines = [
        f"{'study':>13} {'nodes':>6} {'interior':>8} {'params':>7} {'time [s]':>9} {'p99 [%]':>8} "
        f"{'max [%]':>8}  (off-grid, training box, largest over coefficients)  stop"
    ]
    lines += [
        f"{r['study']:>13} {r['nodes']:>6d} {r['n_interior_points']:>8d} {r['n_parameters']:>7d} "
        f"{r['training_time_s']:>9.1f} {r['offgrid_p99_pct']:>8.3f} {r['offgrid_max_pct']:>8.3f}  "
        f"{r['stop_reason']}"
        for r in rows
    ]
    print("\n".join(lines))
    table = str(Path(out_dir) / study["artefacts"]["table"]["path"])
    figure = str(Path(out_dir) / study["artefacts"]["figure:sensitivity"]["path"])
    logger.info("sensitivity table: %s", table)
    return {"car": inputs.id, "out_dir": out_dir, "table": table, "figure": figure, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m flows.aero_sensitivity", description=__doc__.splitlines()[0])
    ap.add_argument("--car", default=DEFAULT_CAR, help="car folder with car.toml (default: %(default)s)")
    ap.add_argument("--out", default="out", help="output root (default: %(default)s)")
    ap.add_argument(
        "--nodes",
        type=int,
        nargs="+",
        default=list(DEFAULT_NODES),
        help="nodes per hidden layer, one network each (default: %(default)s)",
    )
    ap.add_argument(
        "--sizes",
        type=int,
        nargs="*",
        default=list(DEFAULT_SIZES),
        help="interior training points, one default network each; none to skip (default: %(default)s)",
    )
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for the FMU runs (default: %(default)s)")
    ap.add_argument("--dask-address", default=None, help="tcp://host:port of a Dask scheduler for the FMU runs")
    ap.add_argument("--max-iterations", type=int, default=None, help="Adam epochs per training (default: car.toml)")
    ap.add_argument(
        "--lbfgs-iterations", type=int, default=None, help="L-BFGS iterations per training (default: car.toml)"
    )
    ap.add_argument("--time-limit-s", type=float, default=None, help="time cap per training [s] (default: car.toml)")
    args = ap.parse_args(argv)
    overrides = {
        k: v
        for k, v in (
            ("max_iterations", args.max_iterations),
            ("lbfgs_iterations", args.lbfgs_iterations),
            ("time_limit_s", args.time_limit_s),
        )
        if v is not None
    }
    if any(n < 1 for n in args.nodes) or any(n < 1 for n in args.sizes):
        print(
            f"carparam: error: --nodes {args.nodes} --sizes {args.sizes}; expected positive integers", file=sys.stderr
        )
        return 2
    try:
        result = aero_sensitivity_flow(
            car=args.car,
            out=args.out,
            nodes=args.nodes,
            n_jobs=args.jobs,
            dask_address=args.dask_address,
            training_overrides=overrides,
            sizes=args.sizes,
        )
    except CarparamError as exc:
        print(f"\ncarparam: error: {exc}", file=sys.stderr)
        return 1
    print(f"\nsensitivity: {result['table']}\n             {result['figure']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
