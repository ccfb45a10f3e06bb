"""The aero network as plain numpy: ``aero_nn.json`` reading, writing and evaluation.

``aero_nn.json`` is self-describing (format ``carparam-aero-nn``, version 1)::

    {
      "format": "carparam-aero-nn", "version": 1,
      "activation": "tanh",                   # of every hidden layer; the output layer is linear
      "inputs":  [{"name": "front_ride_height", "unit": "m", "offset": .., "scale": ..,
                   "min": .., "max": ..}, ...],            # x_n = (x - offset) / scale
      "outputs": [{"name": "Cx", "unit": "m2", "offset": .., "scale": .., "min": .., "max": ..}, ...],
                                                            # y = offset + scale * y_n
      "layers": [{"weights": [[..n_in..] x n_out], "biases": [..n_out..]}, ...],
      "training": {...}                                     # metadata: data, options, losses, time
    }

Evaluation (no torch): ``h_0 = x_n``, ``h_k = tanh(W_k h_(k-1) + b_k)`` for the hidden layers,
``y_n = W_L h_(L-1) + b_L``. ``min``/``max`` are the training domain and output range.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from carparam.errors import InputFileError

FORMAT = "carparam-aero-nn"
VERSION = 1
#: Rows per block of a batch evaluation. Small enough that each block's matrix products stay in
#: cache and run on one BLAS thread (OpenBLAS threads larger products; on a shared 2-core machine
#: those threads cost more than they give): 64 measured fastest there, 256 was 5-8x slower.
BATCH_BLOCK = 64
_ACTIVATIONS = {"tanh": np.tanh, "relu": lambda v: np.maximum(v, 0.0), "identity": lambda v: v}


@dataclass(frozen=True)
class AeroNetwork:
    """A trained feed-forward network mapping the five aero inputs to the coefficients.

    Parameters
    ----------
    input_names, input_units, output_names, output_units : tuple of str
        Names and SI units of inputs and outputs.
    input_offset, input_scale : ndarray
        Input normalisation ``x_n = (x - offset) / scale`` [SI units].
    output_offset, output_scale : ndarray
        Output de-normalisation ``y = offset + scale * y_n`` [SI units].
    weights, biases : tuple of ndarray
        Layer ``k``: ``weights[k]`` of shape (n_out, n_in), ``biases[k]`` of shape (n_out,).
    activation : str
        Activation of the hidden layers (``"tanh"``); the last layer is linear.
    input_min, input_max : ndarray
        Training domain per input [SI].
    output_min, output_max : ndarray
        Range of each output over the training data [SI] (the scale of % errors).
    metadata : dict
        Training metadata (JSON-serialisable).
    """

    input_names: tuple
    input_units: tuple
    output_names: tuple
    output_units: tuple
    input_offset: np.ndarray
    input_scale: np.ndarray
    output_offset: np.ndarray
    output_scale: np.ndarray
    weights: tuple
    biases: tuple
    activation: str = "tanh"
    input_min: np.ndarray | None = None
    input_max: np.ndarray | None = None
    output_min: np.ndarray | None = None
    output_max: np.ndarray | None = None
    metadata: dict = field(default_factory=dict, compare=False)
    path: str | None = field(default=None, compare=False)
    # evaluation form, derived in __post_init__ (not arguments, not compared)
    _w: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _b: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _wt: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _act: Callable[[np.ndarray], np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        _check_shapes(self)
        # Evaluation form: the input normalisation folded into the first layer and the output
        # de-normalisation into the last (the same function, fewer passes over the data);
        # transposed (n_in, n_out) copies for row-major batches.
        w = [np.asarray(v, dtype=float) for v in self.weights]
        b = [np.asarray(v, dtype=float) for v in self.biases]
        inv = 1.0 / np.asarray(self.input_scale, dtype=float)
        w_first = w[0] * inv[None, :]
        b_first = b[0] - w_first @ np.asarray(self.input_offset, dtype=float)
        osc = np.asarray(self.output_scale, dtype=float)
        w[0], b[0] = w_first, b_first
        # (with no hidden layer the last layer is the first one: both foldings apply to it)
        w[-1], b[-1] = w[-1] * osc[:, None], np.asarray(self.output_offset, dtype=float) + osc * b[-1]
        object.__setattr__(self, "_w", tuple(w))
        object.__setattr__(self, "_b", tuple(b))
        object.__setattr__(self, "_wt", tuple(np.ascontiguousarray(v.T) for v in w))
        object.__setattr__(self, "_act", _ACTIVATIONS[self.activation])

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """Sizes of every layer, inputs first, outputs last."""
        return (self.weights[0].shape[1],) + tuple(w.shape[0] for w in self.weights)

    def evaluate(self, x) -> np.ndarray:
        """Evaluate the network for one point or a batch.

        Parameters
        ----------
        x : array_like, shape (n_inputs,) or (n, n_inputs)
            Inputs in the order of ``input_names`` [SI units: m, rad].

        Returns
        -------
        ndarray, shape (n_outputs,) or (n, n_outputs)
            Coefficients in the order of ``output_names`` [m2; Cmx m3].
        """
        x = np.asarray(x, dtype=float)
        act = self._act
        if x.ndim == 1:
            h = x
            for w, b in zip(self._w[:-1], self._b[:-1]):
                h = act(w @ h + b)
            return self._w[-1] @ h + self._b[-1]
        return self._evaluate_batch(x)

    def _evaluate_batch(self, x: np.ndarray) -> np.ndarray:
        """Rows in blocks of :data:`BATCH_BLOCK`, in place: each block's layers stay in cache."""
        n = len(x)
        wt, b = self._wt, self._b
        out = np.empty((n, wt[-1].shape[1]))
        bufs = [np.empty((min(n, BATCH_BLOCK), w.shape[1])) for w in wt[:-1]]
        tanh = self.activation == "tanh"
        for s in range(0, n, BATCH_BLOCK):
            e = min(n, s + BATCH_BLOCK)
            h = x[s:e]
            for w, bias, buf in zip(wt[:-1], b[:-1], bufs):
                buf = buf[: e - s]
                np.matmul(h, w, out=buf)
                buf += bias
                if tanh:
                    np.tanh(buf, out=buf)
                else:
                    buf[...] = self._act(buf)
                h = buf
            np.matmul(h, wt[-1], out=out[s:e])
            out[s:e] += b[-1]
        return out

    def inside_domain(self, x) -> np.ndarray:
        """True where a point lies inside the training domain (bool per point)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if self.input_min is None or self.input_max is None:
            raise InputFileError(
                "aero network has no training domain (input min/max); expected one to tell inside from outside",
                self.path,
            )
        return np.all((x >= self.input_min - 1e-12) & (x <= self.input_max + 1e-12), axis=1)

    def to_dict(self) -> dict:
        """The JSON document of this network (see module docstring)."""

        def io(names, units, off, sc, lo, hi):
            return [
                {
                    "name": n,
                    "unit": u,
                    "offset": float(o),
                    "scale": float(s),
                    "min": None if lo is None else float(lo[i]),
                    "max": None if hi is None else float(hi[i]),
                }
                for i, (n, u, o, s) in enumerate(zip(names, units, off, sc))
            ]

        return {
            "format": FORMAT,
            "version": VERSION,
            "activation": self.activation,
            "layer_sizes": list(self.layer_sizes),
            "inputs": io(
                self.input_names, self.input_units, self.input_offset, self.input_scale, self.input_min, self.input_max
            ),
            "outputs": io(
                self.output_names,
                self.output_units,
                self.output_offset,
                self.output_scale,
                self.output_min,
                self.output_max,
            ),
            "layers": [{"weights": w.tolist(), "biases": b.tolist()} for w, b in zip(self.weights, self.biases)],
            "training": self.metadata,
        }

    def save(self, path) -> str:
        """Write ``aero_nn.json`` (floats printed exactly); returns the path."""
        with open(path, "w") as f:
            json.dump(self.to_dict(), f, indent=1)
        return str(path)

    @classmethod
    def from_dict(cls, doc: dict, *, path=None) -> AeroNetwork:
        """Build a network from its JSON document; a malformed document raises InputFileError."""
        try:
            if doc.get("format") != FORMAT:
                raise InputFileError(f"format = {doc.get('format')!r}; expected {FORMAT!r}", path)
            if doc.get("version") != VERSION:
                raise InputFileError(f"version = {doc.get('version')!r}; expected {VERSION}", path)
            ins, outs, layers = doc["inputs"], doc["outputs"], doc["layers"]

            def arr(items, key):
                vals = [it.get(key) for it in items]
                return None if any(v is None for v in vals) else np.array(vals, dtype=float)

            return cls(
                input_names=tuple(i["name"] for i in ins),
                input_units=tuple(i["unit"] for i in ins),
                output_names=tuple(o["name"] for o in outs),
                output_units=tuple(o["unit"] for o in outs),
                input_offset=arr(ins, "offset"),
                input_scale=arr(ins, "scale"),
                output_offset=arr(outs, "offset"),
                output_scale=arr(outs, "scale"),
                weights=tuple(np.array(l["weights"], dtype=float) for l in layers),
                biases=tuple(np.array(l["biases"], dtype=float) for l in layers),
                activation=doc.get("activation", "tanh"),
                input_min=arr(ins, "min"),
                input_max=arr(ins, "max"),
                output_min=arr(outs, "min"),
                output_max=arr(outs, "max"),
                metadata=doc.get("training", {}),
                path=None if path is None else str(path),
            )
        except InputFileError as exc:
            if exc.path is None and path is not None:
                raise InputFileError(exc.detail, path) from None
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise InputFileError(
                f"malformed aero network document ({type(exc).__name__}: {exc}); "
                f"expected the {FORMAT} v{VERSION} layout",
                path,
            ) from None

    @classmethod
    def load(cls, path) -> AeroNetwork:
        """Read ``aero_nn.json``.

        Raises
        ------
        InputFileError
            Not JSON, wrong format, or weights/biases/normalisation that do not match the
            declared layer sizes, inputs and outputs.
        """
        try:
            with open(os.fspath(path)) as f:
                doc = json.load(f)
        except json.JSONDecodeError as exc:
            raise InputFileError(f"not JSON: {exc}", path, exc.lineno) from None
        return cls.from_dict(doc, path=path)


def _check_shapes(net: AeroNetwork) -> None:
    where = net.path
    if net.activation not in _ACTIVATIONS:
        raise InputFileError(f"activation = {net.activation!r}; expected one of {sorted(_ACTIVATIONS)}", where)
    n_in, n_out = len(net.input_names), len(net.output_names)
    if len(net.weights) == 0 or len(net.weights) != len(net.biases):
        raise InputFileError(
            f"{len(net.weights)} weight matrices and {len(net.biases)} bias vectors; expected the same number >= 1",
            where,
        )
    prev = n_in
    for k, (w, b) in enumerate(zip(net.weights, net.biases)):
        if w.ndim != 2 or w.shape[1] != prev:
            raise InputFileError(
                f"layer {k} weights have shape {w.shape}; expected (n, {prev}) "
                f"({'inputs' if k == 0 else f'outputs of layer {k - 1}'} = {prev})",
                where,
            )
        if b.shape != (w.shape[0],):
            raise InputFileError(f"layer {k} biases have shape {b.shape}; expected ({w.shape[0]},)", where)
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
            raise InputFileError(f"layer {k} holds NaN/Inf weights or biases; expected finite numbers", where)
        prev = w.shape[0]
    if prev != n_out:
        raise InputFileError(
            f"last layer has {prev} outputs; expected {n_out} (outputs {list(net.output_names)})", where
        )
    for label, v, n in (
        ("input offset", net.input_offset, n_in),
        ("input scale", net.input_scale, n_in),
        ("output offset", net.output_offset, n_out),
        ("output scale", net.output_scale, n_out),
        ("input min", net.input_min, n_in),
        ("input max", net.input_max, n_in),
        ("output min", net.output_min, n_out),
        ("output max", net.output_max, n_out),
    ):
        if v is None:
            if "offset" in label or "scale" in label:
                raise InputFileError(f"{label} missing; expected {n} values", where)
            continue
        if np.shape(v) != (n,) or not np.all(np.isfinite(v)):
            raise InputFileError(f"{label} has shape {np.shape(v)}; expected {n} finite values", where)
    if np.any(net.input_scale == 0) or np.any(net.output_scale == 0):
        raise InputFileError("a normalisation scale is 0; expected non-zero scales", where)
    if len(net.input_units) != n_in or len(net.output_units) != n_out:
        raise InputFileError("units do not match the inputs/outputs; expected one unit per name", where)
