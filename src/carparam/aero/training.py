"""Training the aero network with torch (CPU), deterministic and seeded.

torch is imported inside :func:`train_network` only: ``import carparam.aero`` stays light and
:class:`~carparam.aero.network.AeroNetwork` evaluates without torch.

Method (default): Adam on mini-batches of 256 (learning rate 3e-3, halved when the validation
loss stalls for ``patience // 3`` epochs) in float64, inputs scaled to [-1, 1] and outputs
standardised (zero mean, unit variance), mean squared error over all outputs. After every epoch
(L-BFGS: every ``check_every`` iterations) the held-out validation loss is computed; the best
weights are kept and training stops after ``patience`` checks without a relative improvement of
``min_improvement`` (early stopping), at ``max_iterations`` or at ``time_limit_s``.

Measured on the reference car's 19,250 points, 5-100-100-6 tanh, one thread of a shared 2-core
machine: Adam stopped early after about 20 s at a validation RMS of about 0.1 % of each output's
range; full-batch L-BFGS (strong-Wolfe, ``optimizer="lbfgs"``) needed about 40 s (float32) to
60 s (float64) for the same error. Both are available.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from carparam.errors import StageError
from carparam.aero.defaults import DEFAULTS, INPUT_NAMES, INPUT_UNITS, OUTPUT_NAMES, OUTPUT_UNITS
from carparam.aero.network import AeroNetwork


@dataclass(frozen=True)
class TrainingOptions:
    """Options of :func:`train_network` (defaults from ``DEFAULTS``).

    Parameters
    ----------
    hidden_layers : tuple of int
        Nodes of each hidden layer.
    activation : str
        Hidden-layer activation (``"tanh"``).
    optimizer : {"lbfgs", "adam"}
        Full-batch L-BFGS or mini-batch Adam.
    max_iterations : int
        L-BFGS iterations, or Adam epochs.
    check_every : int
        L-BFGS iterations between validation checks (Adam: every epoch).
    patience : int
        Checks without improvement before stopping early.
    min_improvement : float
        Relative decrease of the validation loss that counts as an improvement.
    lbfgs_history : int
        L-BFGS history size.
    adam_learning_rate : float
        Adam step size.
    adam_batch_size : int
        Adam mini-batch size.
    validation_fraction : float
        Share of the table held out for validation (random, seeded).
    seed : int
        Seed of the split and of the weight initialisation.
    n_threads : int
        torch intra-op threads (1 = reproducible and polite on shared cores).
    time_limit_s : float
        Wall-clock cap [s].
    dtype : {"float64", "float32"}
        Training precision.
    input_names, output_names : tuple of str
        Columns of the table used as inputs and outputs.
    """

    hidden_layers: tuple = DEFAULTS["hidden_layers"]
    activation: str = DEFAULTS["activation"]
    optimizer: str = DEFAULTS["optimizer"]
    max_iterations: int = DEFAULTS["max_iterations"]
    check_every: int = DEFAULTS["check_every"]
    patience: int = DEFAULTS["patience"]
    min_improvement: float = DEFAULTS["min_improvement"]
    lbfgs_history: int = DEFAULTS["lbfgs_history"]
    adam_learning_rate: float = DEFAULTS["adam_learning_rate"]
    adam_batch_size: int = DEFAULTS["adam_batch_size"]
    validation_fraction: float = DEFAULTS["validation_fraction"]
    seed: int = DEFAULTS["seed"]
    n_threads: int = DEFAULTS["n_threads"]
    time_limit_s: float = DEFAULTS["time_limit_s"]
    dtype: str = "float64"
    input_names: tuple = INPUT_NAMES
    output_names: tuple = OUTPUT_NAMES

    def __post_init__(self):
        problems = []
        if not self.hidden_layers or any(int(n) < 1 for n in self.hidden_layers):
            problems.append(f"hidden_layers = {self.hidden_layers}; expected one or more positive sizes")
        if self.optimizer not in ("lbfgs", "adam"):
            problems.append(f"optimizer = {self.optimizer!r}; expected 'lbfgs' or 'adam'")
        if self.activation not in ("tanh", "relu"):
            problems.append(f"activation = {self.activation!r}; expected 'tanh' or 'relu'")
        if not 0.0 < self.validation_fraction < 0.9:
            problems.append(f"validation_fraction = {self.validation_fraction}; expected in (0, 0.9)")
        if self.dtype not in ("float64", "float32"):
            problems.append(f"dtype = {self.dtype!r}; expected 'float64' or 'float32'")
        if self.max_iterations < 1 or self.check_every < 1 or self.patience < 1:
            problems.append("max_iterations, check_every and patience must be >= 1")
        if problems:
            raise StageError("bad training options: " + "; ".join(problems))


@dataclass(frozen=True)
class TrainingResult:
    """Outcome of :func:`train_network`.

    Attributes
    ----------
    network : AeroNetwork
        The best network (lowest validation loss).
    iterations : list of int
        Iteration (L-BFGS) or epoch (Adam) of each recorded loss.
    train_losses, validation_losses : list of float
        Mean squared error in normalised output units at each check [1].
    best_iteration : int
        Iteration of the kept weights.
    stop_reason : str
        ``"early stopping"``, ``"max_iterations"``, ``"time limit"`` or ``"converged"``.
    training_time_s : float
        Wall time of the optimisation [s].
    n_train, n_validation : int
        Points in each split.
    validation_rms : dict
        RMS error per output on the validation split [SI units].
    validation_rms_pct : dict
        The same as % of each output's range over the table [%].
    validation_mean_abs_pct : dict
        Mean absolute error per output on the validation split, % of range [%].
    options : TrainingOptions
    files : dict
        Files written (``aero_nn.json``, ``training_curve.png``, ``training_curve.csv``) when an
        ``out_dir`` was given.
    """

    network: AeroNetwork
    iterations: list
    train_losses: list
    validation_losses: list
    best_iteration: int
    stop_reason: str
    training_time_s: float
    n_train: int
    n_validation: int
    validation_rms: dict
    validation_rms_pct: dict
    validation_mean_abs_pct: dict
    options: TrainingOptions
    files: dict = field(default_factory=dict)

    @property
    def validation_accuracy_pct(self) -> float:
        """100 % minus the mean (over outputs) of the mean absolute validation error in % of range."""
        return 100.0 - float(np.mean(list(self.validation_mean_abs_pct.values())))


def _split(n: int, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    n_val = max(1, int(round(fraction * n)))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def train_network(table, options: TrainingOptions | None = None, *, out_dir=None) -> TrainingResult:
    """Train the aero network on a training-data table.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per point: input columns (``options.input_names``, SI) and output columns
        (``options.output_names``, SI), e.g. from :func:`generate_training_data`.
    options : TrainingOptions, optional
        Network and optimiser options (default: ``TrainingOptions()``).
    out_dir : path, optional
        If given, ``aero_nn.json``, ``training_curve.csv`` and ``training_curve.png`` are written
        there; otherwise nothing is written.

    Returns
    -------
    TrainingResult

    Raises
    ------
    StageError
        Missing columns, too few rows, NaN values or a training that diverged (NaN loss).
    """
    import torch  # lazily: the rest of carparam.aero works without torch

    opt = options or TrainingOptions()
    missing = [c for c in (*opt.input_names, *opt.output_names) if c not in table.columns]
    if missing:
        raise StageError(f"training table lacks columns {missing}; have {list(table.columns)}")
    x = table[list(opt.input_names)].to_numpy(dtype=float)
    y = table[list(opt.output_names)].to_numpy(dtype=float)
    if len(x) < 10:
        raise StageError(f"training table has {len(x)} rows; expected at least 10")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise StageError("training table holds NaN/Inf values; expected finite inputs and outputs")

    x_min, x_max = x.min(axis=0), x.max(axis=0)
    x_off = 0.5 * (x_min + x_max)
    x_sc = np.where(x_max > x_min, 0.5 * (x_max - x_min), 1.0)
    y_off = y.mean(axis=0)
    y_sc = np.where(y.std(axis=0) > 0, y.std(axis=0), 1.0)
    y_range = np.where(y.max(axis=0) > y.min(axis=0), y.max(axis=0) - y.min(axis=0), 1.0)
    i_train, i_val = _split(len(x), opt.validation_fraction, opt.seed)

    prev_threads = torch.get_num_threads()
    prev_det = torch.are_deterministic_algorithms_enabled()
    dtype = torch.float64 if opt.dtype == "float64" else torch.float32
    torch.set_num_threads(max(1, int(opt.n_threads)))
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(opt.seed)
        xt = torch.as_tensor((x - x_off) / x_sc, dtype=dtype)
        yt = torch.as_tensor((y - y_off) / y_sc, dtype=dtype)
        xtr, ytr, xva, yva = xt[i_train], yt[i_train], xt[i_val], yt[i_val]
        act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[opt.activation]
        layers, prev = [], x.shape[1]
        for n in opt.hidden_layers:
            layers += [torch.nn.Linear(prev, int(n)), act()]
            prev = int(n)
        layers.append(torch.nn.Linear(prev, y.shape[1]))
        model = torch.nn.Sequential(*layers).to(dtype)
        mse = torch.nn.MSELoss()

        def val_loss():
            with torch.no_grad():
                return float(mse(model(xva), yva))

        def train_loss():
            with torch.no_grad():
                return float(mse(model(xtr), ytr))

        iters, tr_l, va_l = [0], [train_loss()], [val_loss()]
        best = (va_l[0], 0, [p.detach().clone() for p in model.parameters()])
        stale, stop = 0, "max_iterations"
        t0 = time.perf_counter()
        it = 0
        if opt.optimizer == "lbfgs":
            optim = torch.optim.LBFGS(model.parameters(), lr=1.0, max_iter=opt.check_every,
                                      history_size=opt.lbfgs_history, line_search_fn="strong_wolfe",
                                      tolerance_grad=1e-12, tolerance_change=1e-15)

            def closure():
                optim.zero_grad()
                loss = mse(model(xtr), ytr)
                loss.backward()
                return loss
        else:
            optim = torch.optim.Adam(model.parameters(), lr=opt.adam_learning_rate)
            sched = torch.optim.lr_scheduler.ReduceLROnPlateau(optim, factor=0.5,
                                                               patience=max(1, opt.patience // 3))
            gen = torch.Generator().manual_seed(opt.seed)
        while it < opt.max_iterations:
            if opt.optimizer == "lbfgs":
                optim.step(closure)
                n_done = optim.state[optim._params[0]].get("n_iter", it + opt.check_every)
                step_iters = max(1, n_done - it)
                it = n_done
            else:
                perm = torch.randperm(len(xtr), generator=gen)
                for k in range(0, len(xtr), opt.adam_batch_size):
                    idx = perm[k:k + opt.adam_batch_size]
                    optim.zero_grad()
                    loss = mse(model(xtr[idx]), ytr[idx])
                    loss.backward()
                    optim.step()
                it += 1
                step_iters = 1
            iters.append(it)
            tr_l.append(train_loss())
            va_l.append(val_loss())
            if opt.optimizer == "adam":
                sched.step(va_l[-1])
            if not math.isfinite(va_l[-1]):
                raise StageError(f"aero network training diverged: validation loss = {va_l[-1]} at "
                                 f"iteration {it}; try another seed or optimizer")
            if va_l[-1] < best[0] * (1.0 - opt.min_improvement):
                best = (va_l[-1], it, [p.detach().clone() for p in model.parameters()])
                stale = 0
            else:
                stale += 1
            if stale >= opt.patience:
                stop = "early stopping"
                break
            if time.perf_counter() - t0 > opt.time_limit_s:
                stop = "time limit"
                break
            if opt.optimizer == "lbfgs" and step_iters < opt.check_every and stale > 0:
                stop = "converged"  # L-BFGS stopped on its tolerances
                break
        elapsed = time.perf_counter() - t0
        with torch.no_grad():
            for p, b in zip(model.parameters(), best[2]):
                p.copy_(b)
        linears = [m for m in model if isinstance(m, torch.nn.Linear)]
        weights = tuple(m.weight.detach().to(torch.float64).numpy().copy() for m in linears)
        biases = tuple(m.bias.detach().to(torch.float64).numpy().copy() for m in linears)
    finally:
        torch.set_num_threads(prev_threads)
        torch.use_deterministic_algorithms(prev_det)

    # no wall-clock figures in the exported file: the same data and options give the same bytes
    # (training_time_s stays on the result object)
    meta = {
        "n_points": int(len(x)), "n_train": int(len(i_train)), "n_validation": int(len(i_val)),
        "best_iteration": int(best[1]), "stop_reason": stop,
        "final_validation_loss": best[0], "options": _jsonable(asdict(opt)),
        "loss": "mean squared error of standardised outputs",
        "torch_version": torch.__version__,
    }
    network = AeroNetwork(
        input_names=tuple(opt.input_names), input_units=tuple(INPUT_UNITS.get(n, "1") for n in opt.input_names),
        output_names=tuple(opt.output_names),
        output_units=tuple(OUTPUT_UNITS.get(n, "1") for n in opt.output_names),
        input_offset=x_off, input_scale=x_sc, output_offset=y_off, output_scale=y_sc,
        weights=weights, biases=biases, activation=opt.activation,
        input_min=x_min, input_max=x_max, output_min=y.min(axis=0), output_max=y.max(axis=0),
        metadata=meta)
    err = network.evaluate(x[i_val]) - y[i_val]
    rms = np.sqrt(np.mean(err**2, axis=0))
    mae = np.mean(np.abs(err), axis=0)
    result = TrainingResult(
        network=network, iterations=iters, train_losses=tr_l, validation_losses=va_l,
        best_iteration=int(best[1]), stop_reason=stop, training_time_s=elapsed,
        n_train=int(len(i_train)), n_validation=int(len(i_val)),
        validation_rms=dict(zip(opt.output_names, rms.tolist())),
        validation_rms_pct=dict(zip(opt.output_names, (100 * rms / y_range).tolist())),
        validation_mean_abs_pct=dict(zip(opt.output_names, (100 * mae / y_range).tolist())),
        options=opt)
    if out_dir is not None:
        result.files.update(write_training_outputs(result, out_dir))
    return result


def write_training_outputs(result: TrainingResult, out_dir) -> dict:
    """Write ``aero_nn.json``, ``training_curve.csv`` and ``training_curve.png`` into a folder."""
    from carparam.aero.plots import plot_training_curve

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {"aero_nn.json": result.network.save(out / "aero_nn.json")}
    lines = ["iteration,train_loss,validation_loss"] + [
        f"{i},{a:.9g},{b:.9g}" for i, a, b in zip(result.iterations, result.train_losses, result.validation_losses)]
    (out / "training_curve.csv").write_text("\n".join(lines) + "\n")
    files["training_curve.csv"] = str(out / "training_curve.csv")
    files["training_curve.png"] = str(plot_training_curve(result, out))
    return files


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v
