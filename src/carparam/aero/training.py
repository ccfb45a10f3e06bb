"""Training the aero network with torch (CPU), deterministic and seeded.

torch is imported inside :func:`train_network` only: ``import carparam.aero`` stays light and
:class:`~carparam.aero.network.AeroNetwork` evaluates without torch.

Method (default, ``optimizer="adam+lbfgs"``):

1. Inputs scaled to [-1, 1] over the training domain, outputs to [-1, 1] over their range (so
   the loss weighs every coefficient by its range, the scale of the reported % errors); mean
   squared error over all outputs.
2. First layer on the map's node planes (``first_layer_init="map_nodes"``): the multilinear map
   has its kinks on the planes through its nodes, so some first-layer neurons start as steep
   tanh steps across those planes (weight ``k / h`` on one input, ``h`` the node spacing there,
   ``k`` in ``knot_steepness``, centred on the node), at most ``knot_share`` of the layer; the
   other neurons and layers keep torch's default (seeded) initialisation. The node planes are
   read from the table's map nodes (``map_node`` column).
3. Adam on mini-batches (``adam_batch_size``) for ``max_iterations`` epochs, one-cycle learning
   rate peaking at ``adam_learning_rate``; the held-out loss after every epoch, the best weights
   kept, the phase ends early after ``patience`` epochs without a relative improvement of
   ``min_improvement``.
4. L-BFGS polish (full batch, strong-Wolfe line search) from the best Adam weights, up to
   ``lbfgs_iterations``; the held-out loss every ``check_every`` iterations, the best weights
   kept; it stops after ``lbfgs_patience`` checks without a relative improvement of
   ``min_improvement``, or when L-BFGS meets its own tolerances.

**Stopping rule**, in words: the network returned is the one with the lowest held-out loss seen;
each phase ends at its iteration budget or when the held-out loss stalls (above). The held-out
set is ``validation_fraction`` of the points that are not map nodes (map nodes are always
trained on; a table of map nodes alone holds out nodes, and its metadata says so), random and
seeded. The rule counts iterations and compares losses only, so the network does not depend on
how busy the machine is. ``time_limit_s`` is a wall-clock safety limit: a run that passes it
stops with a :class:`~carparam.errors.StageError` naming the stage and the option, never with a
network its iteration counts would not have given.

Deterministic: seeded split and initialisation, ``torch.use_deterministic_algorithms(True)``,
``n_threads`` intra-op threads (1 by default), no wall-clock figure in the exported file: the same
table and options give the same ``aero_nn.json`` bytes on the same machine and torch build.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from carparam.aero.defaults import DEFAULTS, INPUT_NAMES, INPUT_UNITS, OUTPUT_NAMES, OUTPUT_UNITS
from carparam.aero.network import AeroNetwork
from carparam.errors import StageError

#: Column of the training table marking map nodes (see :mod:`carparam.aero.training_data`).
MAP_NODE_COLUMN = "map_node"
_OPTIMIZERS = ("adam+lbfgs", "adam", "lbfgs")


@dataclass(frozen=True)
class TrainingOptions:
    """Options of :func:`train_network` (defaults from ``DEFAULTS``).

    Parameters
    ----------
    hidden_layers : tuple of int
        Nodes of each hidden layer.
    activation : str
        Hidden-layer activation (``"tanh"``).
    optimizer : {"adam+lbfgs", "adam", "lbfgs"}
        Adam then an L-BFGS polish, Adam alone, or full-batch L-BFGS alone.
    max_iterations : int
        Adam epochs (``adam+lbfgs``, ``adam``).
    lbfgs_iterations : int
        L-BFGS iterations (``adam+lbfgs``, ``lbfgs``).
    check_every : int
        L-BFGS iterations between held-out checks.
    patience : int
        Adam epochs without improvement before the Adam phase stops.
    lbfgs_patience : int
        L-BFGS checks without improvement before the polish stops.
    min_improvement : float
        Relative decrease of the held-out loss that counts as an improvement [1].
    lbfgs_history : int
        L-BFGS history size.
    adam_learning_rate : float
        Peak Adam step size of the one-cycle schedule.
    adam_batch_size : int
        Adam mini-batch size.
    validation_fraction : float
        Share of the off-node points held out for early stopping (random, seeded).
    first_layer_init : {"map_nodes", "random"}
        First-layer neurons on the map's node planes (needs map nodes in the table), or torch's
        default initialisation only.
    knot_steepness : tuple of float
        Slopes of the node-plane neurons, in units of 1 / (node spacing).
    knot_share : float
        Largest share of the first layer started on node planes.
    seed : int
        Seed of the split and of the weight initialisation.
    n_threads : int
        torch intra-op threads (1 = reproducible and polite on shared cores).
    time_limit_s : float
        Wall-clock safety limit [s]: passing it is an error (``StageError``), never a shorter
        training.
    dtype : {"float32", "float64"}
        Training precision (the exported weights are float64 either way).
    input_names, output_names : tuple of str
        Columns of the table used as inputs and outputs.
    """

    hidden_layers: tuple = DEFAULTS["hidden_layers"]
    activation: str = DEFAULTS["activation"]
    optimizer: str = DEFAULTS["optimizer"]
    max_iterations: int = DEFAULTS["max_iterations"]
    lbfgs_iterations: int = DEFAULTS["lbfgs_iterations"]
    check_every: int = DEFAULTS["check_every"]
    patience: int = DEFAULTS["patience"]
    lbfgs_patience: int = DEFAULTS["lbfgs_patience"]
    min_improvement: float = DEFAULTS["min_improvement"]
    lbfgs_history: int = DEFAULTS["lbfgs_history"]
    adam_learning_rate: float = DEFAULTS["adam_learning_rate"]
    adam_batch_size: int = DEFAULTS["adam_batch_size"]
    validation_fraction: float = DEFAULTS["validation_fraction"]
    first_layer_init: str = DEFAULTS["first_layer_init"]
    knot_steepness: tuple = DEFAULTS["knot_steepness"]
    knot_share: float = DEFAULTS["knot_share"]
    seed: int = DEFAULTS["seed"]
    n_threads: int = DEFAULTS["n_threads"]
    time_limit_s: float = DEFAULTS["time_limit_s"]
    dtype: str = DEFAULTS["dtype"]
    input_names: tuple = INPUT_NAMES
    output_names: tuple = OUTPUT_NAMES

    def __post_init__(self):
        problems = []
        if not self.hidden_layers or any(int(n) < 1 for n in self.hidden_layers):
            problems.append(f"hidden_layers = {self.hidden_layers}; expected one or more positive sizes")
        if self.optimizer not in _OPTIMIZERS:
            problems.append(f"optimizer = {self.optimizer!r}; expected one of {list(_OPTIMIZERS)}")
        if self.activation not in ("tanh", "relu"):
            problems.append(f"activation = {self.activation!r}; expected 'tanh' or 'relu'")
        if not 0.0 < self.validation_fraction < 0.9:
            problems.append(f"validation_fraction = {self.validation_fraction}; expected in (0, 0.9)")
        if self.dtype not in ("float64", "float32"):
            problems.append(f"dtype = {self.dtype!r}; expected 'float64' or 'float32'")
        if self.first_layer_init not in ("map_nodes", "random"):
            problems.append(f"first_layer_init = {self.first_layer_init!r}; expected 'map_nodes' or 'random'")
        if not self.knot_steepness or any(not float(k) > 0 for k in self.knot_steepness):
            problems.append(f"knot_steepness = {self.knot_steepness}; expected one or more positive numbers")
        if not 0.0 <= self.knot_share <= 1.0:
            problems.append(f"knot_share = {self.knot_share}; expected in [0, 1]")
        for name in ("max_iterations", "lbfgs_iterations"):
            if int(getattr(self, name)) < 0:
                problems.append(f"{name} = {getattr(self, name)}; expected >= 0")
        if self.check_every < 1 or self.patience < 1 or self.lbfgs_patience < 1:
            problems.append(
                f"check_every = {self.check_every}, patience = {self.patience}, lbfgs_patience = "
                f"{self.lbfgs_patience}; expected each >= 1"
            )
        if self.optimizer == "adam" and int(self.max_iterations) < 1:
            problems.append("max_iterations = 0 with optimizer 'adam'; expected >= 1 epoch")
        if self.optimizer == "adam+lbfgs" and int(self.max_iterations) < 1 and int(self.lbfgs_iterations) < 1:
            problems.append("max_iterations = lbfgs_iterations = 0 with optimizer 'adam+lbfgs'; expected a step")
        if self.optimizer == "lbfgs" and int(self.lbfgs_iterations) < 1:
            problems.append("lbfgs_iterations = 0 with optimizer 'lbfgs'; expected >= 1")
        if problems:
            raise StageError("bad training options: " + "; ".join(problems))


@dataclass(frozen=True)
class TrainingResult:
    """Outcome of :func:`train_network`.

    Attributes
    ----------
    network : AeroNetwork
        The best network (lowest held-out loss).
    iterations : list of int
        Optimiser steps at each recorded loss: Adam epochs, then Adam epochs + L-BFGS iterations.
    phases : list of str
        Phase of each record (``"init"``, ``"adam"``, ``"lbfgs"``).
    train_losses, validation_losses : list of float
        Mean squared error of the outputs scaled to [-1, 1], at each record [1].
    best_iteration : int
        Step of the kept weights.
    stop_reason : str
        Why each phase stopped, e.g. ``"adam: max_iterations; lbfgs: early stopping"``.
    training_time_s : float
        Wall time of the optimisation [s].
    n_train, n_validation : int
        Points in each split.
    validation_rms : dict
        RMS error per output on the held-out split [SI units].
    validation_rms_pct : dict
        The same as % of each output's range over the table [%].
    validation_mean_abs_pct : dict
        Mean absolute error per output on the held-out split, % of range [%].
    validation_p99_pct, validation_max_pct : dict
        p99 and max absolute error per output on the held-out split, % of range [%].
    n_knot_neurons : int
        First-layer neurons started on the map's node planes.
    resumed_at_step : int or None
        The step of the checkpoint this training resumed from (None: it ran from the start).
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
    phases: list = field(default_factory=list)
    validation_p99_pct: dict = field(default_factory=dict)
    validation_max_pct: dict = field(default_factory=dict)
    n_knot_neurons: int = 0
    resumed_at_step: int | None = None
    files: dict = field(default_factory=dict)

    @property
    def validation_accuracy_pct(self) -> float:
        """100 % minus the mean (over outputs) of the mean absolute held-out error in % of range."""
        return 100.0 - float(np.mean(list(self.validation_mean_abs_pct.values())))


def split_points(n: int, fraction: float, seed: int, candidates=None) -> tuple[np.ndarray, np.ndarray]:
    """Seeded train / held-out split of ``n`` rows; only ``candidates`` (indices) may be held out.

    Returns
    -------
    (ndarray, ndarray)
        Sorted training and held-out row indices.
    """
    rng = np.random.default_rng(seed)
    cand = np.arange(n) if candidates is None else np.asarray(candidates, dtype=int)
    if len(cand) < 2:
        raise StageError(
            f"{len(cand)} points can be held out for validation; expected at least 2 points that are not map nodes"
        )
    perm = rng.permutation(cand)
    n_val = max(1, int(round(fraction * len(cand))))
    val = np.sort(perm[:n_val])
    train = np.setdiff1d(np.arange(n), val)
    return train, val


def knot_planes(x_nodes: np.ndarray, x_min: np.ndarray, x_max: np.ndarray) -> list[tuple[int, float, float]]:
    """The map's interior node planes seen in the training table.

    Parameters
    ----------
    x_nodes : ndarray, shape (n, n_inputs)
        Map-node rows of the table [SI].
    x_min, x_max : ndarray
        Training domain [SI].

    Returns
    -------
    list of (input index, node value, spacing)
        One entry per interior node value of each input (strictly inside the domain) with the
        smaller spacing to its neighbours [SI].
    """
    planes = []
    for j in range(x_nodes.shape[1]):
        v = np.unique(x_nodes[:, j])
        for k in range(1, len(v) - 1):
            if x_min[j] < v[k] < x_max[j]:
                planes.append((j, float(v[k]), float(min(v[k] - v[k - 1], v[k + 1] - v[k]))))
    return planes


def _knot_layer(planes, x_off, x_sc, width: int, steepness, share: float):
    """First-layer rows (weights, biases) of the node-plane neurons, in normalised inputs."""
    n_max = int(math.floor(share * width))
    rows = []
    # round-robin over the inputs, so a narrow layer still covers every input's planes
    by_input: dict = {}
    for j, c, h in planes:
        by_input.setdefault(j, []).append((c, h))
    order = []
    depth = max((len(v) for v in by_input.values()), default=0)
    for k in range(depth):
        for j in sorted(by_input):
            if k < len(by_input[j]):
                order.append((j, *by_input[j][k]))
    for s in steepness:
        for j, c, h in order:
            cn, hn = (c - x_off[j]) / x_sc[j], h / x_sc[j]
            w = float(s) / hn
            rows.append((j, w, -w * cn))
    return rows[:n_max]


def _check_time_limit(t0: float, opt: TrainingOptions, where: str) -> None:
    """Raise when the training has run past ``opt.time_limit_s`` (a guard, never a stopping rule).

    Raises
    ------
    StageError
        Naming the stage, the option, its value and where the training was.
    """
    elapsed = time.perf_counter() - t0
    if elapsed > opt.time_limit_s:
        raise StageError(
            f"aero_training: the training ran {elapsed:.0f} s, past [options.aero_training] time_limit_s = "
            f"{opt.time_limit_s:g} s, at {where}; expected it to finish on its iteration counts "
            "(raise time_limit_s, or lower max_iterations / lbfgs_iterations); a network stopped by the "
            "clock would depend on the machine's load, so none is published"
        )


def _checked_arrays(table, opt: TrainingOptions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The table's inputs, outputs and map-node flags, checked (columns, rows, finite, nodes for their init)."""
    missing = [c for c in (*opt.input_names, *opt.output_names) if c not in table.columns]
    if missing:
        raise StageError(f"training table lacks columns {missing}; have {list(table.columns)}")
    x = table[list(opt.input_names)].to_numpy(dtype=float)
    y = table[list(opt.output_names)].to_numpy(dtype=float)
    if len(x) < 10:
        raise StageError(f"training table has {len(x)} rows; expected at least 10")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise StageError("training table holds NaN/Inf values; expected finite inputs and outputs")
    is_node = (
        (table[MAP_NODE_COLUMN].to_numpy(dtype=float) == 1.0)
        if MAP_NODE_COLUMN in table.columns
        else np.zeros(len(x), dtype=bool)
    )
    if opt.first_layer_init == "map_nodes" and not is_node.any():
        raise StageError(
            f"first_layer_init = 'map_nodes' but the training table has no map nodes (column "
            f"{MAP_NODE_COLUMN!r} = 1); expected a table from generate_training_data with "
            "map_nodes = true, or first_layer_init = 'random'"
        )
    return x, y, is_node


def _centre_and_half_range(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per column ``(min, max, centre, half range)``; a constant column's half range is 1."""
    v_min, v_max = v.min(axis=0), v.max(axis=0)
    return v_min, v_max, 0.5 * (v_min + v_max), np.where(v_max > v_min, 0.5 * (v_max - v_min), 1.0)


def _build_model(torch, opt: TrainingOptions, n_in: int, n_out: int, dtype, knots: list):
    """The tanh (or relu) network, its first layer's knot neurons set; torch's seed set before."""
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[opt.activation]
    layers, prev = [], n_in
    for n in opt.hidden_layers:
        layers += [torch.nn.Linear(prev, int(n)), act()]
        prev = int(n)
    layers.append(torch.nn.Linear(prev, n_out))
    model = torch.nn.Sequential(*layers).to(dtype)
    first = cast("torch.nn.Linear", model[0])  # the first layer built above
    with torch.no_grad():
        for r, (j, w, b) in enumerate(knots):
            first.weight[r].zero_()
            first.weight[r, j] = w
            first.bias[r] = b
    return model


class _History:
    """The loss history and the best weights of a training (held-out loss), checked for divergence."""

    def __init__(self, torch, model, data, min_improvement: float):
        self.torch, self.model, self.min_improvement = torch, model, min_improvement
        self.xtr, self.ytr, self.xva, self.yva = data
        self.mse = torch.nn.MSELoss()
        tr0, va0 = self.losses()
        self.iters, self.phases, self.train, self.validation = [0], ["init"], [tr0], [va0]
        self.best_loss, self.best_step, self.best_weights = va0, 0, self.weights()

    def weights(self) -> list:
        return [p.detach().clone() for p in self.model.parameters()]

    def losses(self) -> tuple[float, float]:
        with self.torch.no_grad():
            return float(self.mse(self.model(self.xtr), self.ytr)), float(self.mse(self.model(self.xva), self.yva))

    def record(self, step: int, phase: str) -> bool:
        """Log the losses after ``step``; keep the weights if best; whether it improved by min_improvement."""
        tr, va = self.losses()
        self.iters.append(step)
        self.phases.append(phase)
        self.train.append(tr)
        self.validation.append(va)
        if not math.isfinite(va):
            raise StageError(
                f"aero network training diverged: held-out loss = {va} at {phase} step {step}; "
                "expected a finite loss (try another seed or a lower adam_learning_rate)"
            )
        improved = va < self.best_loss * (1.0 - self.min_improvement)
        if va < self.best_loss:
            self.best_loss, self.best_step, self.best_weights = va, step, self.weights()
        return improved

    def snapshot(self) -> dict:
        """The records, the best and the current weights, as a checkpoint holds them."""
        return dict(
            iters=self.iters,
            phases=self.phases,
            tr_l=self.train,
            va_l=self.validation,
            best_loss=self.best_loss,
            best_step=self.best_step,
            best_params=self.best_weights,
            params=self.weights(),
        )

    def resume(self, saved: dict) -> None:
        """Continue from a checkpoint's records and weights (:meth:`snapshot`)."""
        self.iters, self.phases, self.train, self.validation = (saved[k] for k in ("iters", "phases", "tr_l", "va_l"))
        self.best_loss, self.best_step, self.best_weights = saved["best_loss"], saved["best_step"], saved["best_params"]
        with self.torch.no_grad():
            for p, b in zip(self.model.parameters(), saved["params"]):
                p.copy_(b)

    def restore_best(self) -> None:
        with self.torch.no_grad():
            for p, b in zip(self.model.parameters(), self.best_weights):
                p.copy_(b)


def _run_adam(torch, history: _History, opt: TrainingOptions, t0: float, ckpt=None, saved=None) -> tuple[int, str]:
    """Adam epochs (one-cycle learning rate, seeded batches) with early stopping; ``(epochs, reason)``.

    With ``ckpt`` the state is saved every ``ckpt.every`` epochs; ``saved`` (an Adam-phase
    checkpoint) resumes at the epoch after it.
    """
    model, xtr, ytr, mse = history.model, history.xtr, history.ytr, history.mse
    optim = torch.optim.Adam(model.parameters(), lr=opt.adam_learning_rate)
    n_batches = math.ceil(len(xtr) / opt.adam_batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        optim, max_lr=opt.adam_learning_rate, total_steps=int(opt.max_iterations) * n_batches
    )
    gen = torch.Generator().manual_seed(opt.seed)
    stale, step, start = 0, 0, 0
    if saved is not None:
        optim.load_state_dict(saved["optimizer"])
        sched.load_state_dict(saved["schedule"])
        gen.set_state(saved["generator"])
        stale, step, start = int(saved["stale"]), int(saved["step"]), int(saved["epoch"])
    for epoch in range(start, int(opt.max_iterations)):
        perm = torch.randperm(len(xtr), generator=gen)
        for k in range(0, len(xtr), opt.adam_batch_size):
            idx = perm[k : k + opt.adam_batch_size]
            optim.zero_grad()
            loss = mse(model(xtr[idx]), ytr[idx])
            loss.backward()
            optim.step()
            sched.step()
        step += 1
        stale = 0 if history.record(step, "adam") else stale + 1
        if stale >= opt.patience:
            return step, f"adam: early stopping after {epoch + 1} epochs"
        _check_time_limit(t0, opt, f"Adam epoch {epoch + 1} of {opt.max_iterations}")
        if ckpt is not None and (epoch + 1) % ckpt.every == 0:
            state = dict(step=step, epoch=epoch + 1, stale=stale, optimizer=optim.state_dict())
            state.update(schedule=sched.state_dict(), generator=gen.get_state())
            ckpt.save({**history.snapshot(), "phase": "adam", "reasons": [], **state})
    return step, f"adam: max_iterations after {step} epochs"


def _run_lbfgs(
    torch, history: _History, step: int, opt: TrainingOptions, t0: float, ckpt=None, saved=None, reasons=()
) -> str:
    """L-BFGS from the best Adam weights, checked every ``check_every`` iterations; the stop reason.

    With ``ckpt`` the state is saved at every check (with the earlier phases' ``reasons``);
    ``saved`` (an L-BFGS-phase checkpoint) resumes after its check.
    """
    model, xtr, ytr, mse = history.model, history.xtr, history.ytr, history.mse
    if saved is None:
        history.restore_best()
    lbfgs = torch.optim.LBFGS(
        model.parameters(),
        lr=1.0,
        max_iter=opt.check_every,
        max_eval=3 * opt.check_every,
        history_size=opt.lbfgs_history,
        line_search_fn="strong_wolfe",
        tolerance_grad=1e-12,
        tolerance_change=1e-15,
    )

    def closure():
        lbfgs.zero_grad()
        loss = mse(model(xtr), ytr)
        loss.backward()
        return loss

    done, stale, reason = 0, 0, "lbfgs_iterations"
    if saved is not None:
        lbfgs.load_state_dict(saved["optimizer"])
        done, stale = int(saved["done"]), int(saved["stale"])
    while done < opt.lbfgs_iterations:
        lbfgs.param_groups[0]["max_iter"] = min(opt.check_every, int(opt.lbfgs_iterations) - done)
        before = lbfgs.state[lbfgs._params[0]].get("n_iter", 0)
        lbfgs.step(closure)
        ran = lbfgs.state[lbfgs._params[0]].get("n_iter", before) - before
        done += max(ran, 1)
        stale = 0 if history.record(step + done, "lbfgs") else stale + 1
        if ran == 0:
            reason = "converged (L-BFGS tolerances)"
            break
        if stale >= opt.lbfgs_patience:
            reason = "early stopping"
            break
        _check_time_limit(t0, opt, f"L-BFGS iteration {done} of {opt.lbfgs_iterations}")
        if ckpt is not None:
            state = dict(step=step, done=done, stale=stale, optimizer=lbfgs.state_dict())
            ckpt.save({**history.snapshot(), "phase": "lbfgs", "reasons": list(reasons), **state})
    return f"lbfgs: {reason} after {done} iterations"


def _fit_weights(torch, opt: TrainingOptions, xs: np.ndarray, ys: np.ndarray, split, knots: list, ckpt=None):
    """Train on the scaled data; ``(history, reasons, seconds, weights, biases, resumed_at)`` with the best
    weights; resumed from ``ckpt``'s saved state where there is one (``resumed_at`` its step, else None)."""
    i_train, i_val = split
    prev_threads = torch.get_num_threads()
    prev_det = torch.are_deterministic_algorithms_enabled()
    dtype = torch.float64 if opt.dtype == "float64" else torch.float32
    torch.set_num_threads(max(1, int(opt.n_threads)))
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(opt.seed)
        xt, yt = torch.as_tensor(xs, dtype=dtype), torch.as_tensor(ys, dtype=dtype)
        model = _build_model(torch, opt, xs.shape[1], ys.shape[1], dtype, knots)
        history = _History(torch, model, (xt[i_train], yt[i_train], xt[i_val], yt[i_val]), opt.min_improvement)
        saved = ckpt.load() if ckpt is not None else None
        resumed_at = None if saved is None else int(saved["iters"][-1])
        reasons: list[str] = [] if saved is None else list(saved["reasons"])
        if saved is not None:
            history.resume(saved)
        in_lbfgs = saved is not None and saved["phase"] == "lbfgs"
        t0 = time.perf_counter()
        step = 0 if saved is None else int(saved["step"])
        if opt.optimizer in ("adam+lbfgs", "adam") and opt.max_iterations > 0 and not in_lbfgs:
            step, reason = _run_adam(torch, history, opt, t0, ckpt, saved)
            reasons.append(reason)
        if opt.optimizer in ("adam+lbfgs", "lbfgs") and opt.lbfgs_iterations > 0:
            reasons.append(_run_lbfgs(torch, history, step, opt, t0, ckpt, saved if in_lbfgs else None, reasons))
        elapsed = time.perf_counter() - t0
        history.restore_best()
        linears = [m for m in model if isinstance(m, torch.nn.Linear)]
        weights = tuple(m.weight.detach().to(torch.float64).numpy().copy() for m in linears)
        biases = tuple(m.bias.detach().to(torch.float64).numpy().copy() for m in linears)
    finally:
        torch.set_num_threads(prev_threads)
        torch.use_deterministic_algorithms(prev_det)
    return history, reasons, elapsed, weights, biases, resumed_at


def _validation_figures(network: AeroNetwork, x: np.ndarray, y: np.ndarray, y_range: np.ndarray, names) -> tuple:
    """Held-out errors per output: RMS [SI], RMS, mean, p99 and max |error| [% of range]."""
    err = network.evaluate(x) - y
    abs_pct = 100.0 * np.abs(err) / y_range
    rms = np.sqrt(np.mean(err**2, axis=0))
    return tuple(
        dict(zip(names, values.tolist()))
        for values in (
            rms,
            100 * rms / y_range,
            abs_pct.mean(axis=0),
            np.percentile(abs_pct, 99, axis=0),
            abs_pct.max(axis=0),
        )
    )


def _network(opt: TrainingOptions, x: np.ndarray, y: np.ndarray, weights, biases, meta: dict) -> AeroNetwork:
    """The exported network: the trained weights with the tables' scaling and ranges."""
    x_min, x_max, x_off, x_sc = _centre_and_half_range(x)
    y_min, y_max, y_off, y_sc = _centre_and_half_range(y)
    return AeroNetwork(
        input_names=tuple(opt.input_names),
        input_units=tuple(INPUT_UNITS.get(n, "1") for n in opt.input_names),
        output_names=tuple(opt.output_names),
        output_units=tuple(OUTPUT_UNITS.get(n, "1") for n in opt.output_names),
        input_offset=x_off,
        input_scale=x_sc,
        output_offset=y_off,
        output_scale=y_sc,
        weights=weights,
        biases=biases,
        activation=opt.activation,
        input_min=x_min,
        input_max=x_max,
        output_min=y_min,
        output_max=y_max,
        metadata=meta,
    )


def _metadata(
    opt: TrainingOptions, torch_version: str, is_node, split, held_out_from: str, n_knots: int, history, stop: str
) -> dict:
    """The exported network's record of its training.

    No wall-clock figures: the same data and options give the same bytes (training_time_s stays on
    the result object).
    """
    i_train, i_val = split
    return {
        "n_points": int(len(is_node)),
        "n_map_nodes": int(is_node.sum()),
        "n_train": int(len(i_train)),
        "n_validation": int(len(i_val)),
        "validation_points": held_out_from,
        "n_knot_neurons": n_knots,
        "best_iteration": int(history.best_step),
        "stop_reason": stop,
        "final_validation_loss": history.best_loss,
        "options": _jsonable(asdict(opt)),
        "loss": "mean squared error of the outputs scaled to [-1, 1] over their range",
        "torch_version": torch_version,
    }


def train_network(
    table, options: TrainingOptions | None = None, *, out_dir=None, checkpoint_dir=None, checkpoint_every: int = 10
) -> TrainingResult:
    """Train the aero network on a training-data table (method: module docstring).

    Parameters
    ----------
    table : pandas.DataFrame
        One row per point: input columns (``options.input_names``, SI), output columns
        (``options.output_names``, SI) and, for ``first_layer_init="map_nodes"``, the
        ``map_node`` column (1 = a node of the map), e.g. from :func:`generate_training_data`.
    options : TrainingOptions, optional
        Network and optimiser options (default: ``TrainingOptions()``).
    out_dir : path, optional
        If given, ``aero_nn.json``, ``training_curve.csv`` and ``training_curve.png`` are written
        there; otherwise nothing is written.
    checkpoint_dir : path, optional
        If given, the training's state is saved there every ``checkpoint_every`` Adam epochs and
        at every L-BFGS check (:mod:`carparam.aero.checkpoint`), a training killed before the end
        resumes from its last checkpoint, to the same result as an uninterrupted one, and the
        checkpoint is removed at the end.
    checkpoint_every : int
        Adam epochs between checkpoints [1].

    Returns
    -------
    TrainingResult

    Raises
    ------
    StageError
        Missing columns, too few rows, NaN values, ``first_layer_init="map_nodes"`` without map
        nodes in the table, a training that diverged (NaN loss), or one that ran past
        ``time_limit_s`` (a wall-clock guard, never a stopping rule).
    """
    import torch  # lazily: the rest of carparam.aero works without torch

    opt = options or TrainingOptions()
    x, y, is_node = _checked_arrays(table, opt)
    x_min, x_max, x_off, x_sc = _centre_and_half_range(x)
    _, _, y_off, y_sc = _centre_and_half_range(y)
    i_train, i_val, held_out_from = _held_out_split(len(x), is_node, opt)
    planes = knot_planes(x[is_node], x_min, x_max) if opt.first_layer_init == "map_nodes" else []
    knots = _knot_layer(planes, x_off, x_sc, int(opt.hidden_layers[0]), opt.knot_steepness, opt.knot_share)
    ckpt = _checkpoint(checkpoint_dir, checkpoint_every, x, y, is_node, opt)
    history, reasons, elapsed, weights, biases, resumed_at = _fit_weights(
        torch, opt, (x - x_off) / x_sc, (y - y_off) / y_sc, (i_train, i_val), knots, ckpt
    )
    if ckpt is not None:
        ckpt.remove()
    stop = "; ".join(reasons)
    meta = _metadata(opt, torch.__version__, is_node, (i_train, i_val), held_out_from, len(knots), history, stop)
    network = _network(opt, x, y, weights, biases, meta)
    figures = _validation_figures(network, x[i_val], y[i_val], 2.0 * y_sc, list(opt.output_names))
    result = _training_result(network, history, stop, elapsed, (i_train, i_val), figures, len(knots), resumed_at, opt)
    if out_dir is not None:
        result.files.update(write_training_outputs(result, out_dir))
    return result


def _held_out_split(n: int, is_node: np.ndarray, opt: TrainingOptions) -> tuple[np.ndarray, np.ndarray, str]:
    """``(train indices, validation indices, what the validation points are held out from)``.

    Off-node points are held out (map nodes are always trained on); a table of map nodes alone
    holds out nodes (recorded in the metadata).
    """
    off_node = (~is_node).sum() >= 2
    held_out_from = "off-node points" if off_node else "all points (the table has only map nodes)"
    i_train, i_val = split_points(n, opt.validation_fraction, opt.seed, np.flatnonzero(~is_node) if off_node else None)
    return i_train, i_val, held_out_from


def _training_result(network, history, stop: str, elapsed: float, split, figures, n_knots: int, resumed_at, opt):
    """The :class:`TrainingResult` of a finished training (``figures``: :func:`_validation_figures`)."""
    i_train, i_val = split
    rms, rms_pct, mean_pct, p99_pct, max_pct = figures
    return TrainingResult(
        network=network,
        iterations=history.iters,
        phases=history.phases,
        train_losses=history.train,
        validation_losses=history.validation,
        best_iteration=int(history.best_step),
        stop_reason=stop,
        training_time_s=elapsed,
        n_train=int(len(i_train)),
        n_validation=int(len(i_val)),
        validation_rms=rms,
        validation_rms_pct=rms_pct,
        validation_mean_abs_pct=mean_pct,
        validation_p99_pct=p99_pct,
        validation_max_pct=max_pct,
        n_knot_neurons=n_knots,
        resumed_at_step=resumed_at,
        options=opt,
    )


def _checkpoint(folder, every: int, x, y, is_node, opt: TrainingOptions):
    """The training's :class:`TrainingCheckpoint` in ``folder`` (None without a folder)."""
    if folder is None:
        return None
    import torch

    from carparam.aero.checkpoint import TrainingCheckpoint, training_fingerprint

    fp = training_fingerprint(x, y, is_node, _jsonable(asdict(opt)), torch.__version__)
    return TrainingCheckpoint(folder, fp, every)


def write_training_outputs(result: TrainingResult, out_dir) -> dict:
    """Write ``aero_nn.json``, ``training_curve.csv`` and ``training_curve.png`` into a folder."""
    from carparam.aero.plots import plot_training_curve

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {"aero_nn.json": result.network.save(out / "aero_nn.json")}
    lines = ["iteration,train_loss,validation_loss"] + [
        f"{i},{a:.9g},{b:.9g}" for i, a, b in zip(result.iterations, result.train_losses, result.validation_losses)
    ]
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
