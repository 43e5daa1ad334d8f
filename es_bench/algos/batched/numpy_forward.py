"""Batched MLP forward in NumPy (:class:`NumpyForward`); imports no PyTorch.

ES worker processes evaluate MLP policies with this forward and start without importing torch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from es_bench.algos.batched.base import BatchedForward
from es_bench.algos.batched.spec import Activation, ForwardSpec, Linear
from es_bench.errors import bad_value


def _np_activation(name: str, params: dict[str, float], x: np.ndarray) -> None:
    """Apply an activation to ``x`` in place."""
    if name == "Tanh":
        np.tanh(x, out=x)
    elif name == "ReLU":
        np.maximum(x, 0, out=x)
    elif name == "LeakyReLU":
        np.multiply(x, x.dtype.type(params["negative_slope"]), out=x, where=x < 0)
    elif name == "ELU":
        neg = x < 0
        np.multiply(np.expm1(x), x.dtype.type(params["alpha"]), out=x, where=neg)
    elif name == "Sigmoid":
        np.negative(x, out=x)
        np.exp(x, out=x)
        x += 1
        np.reciprocal(x, out=x)
    elif name == "SiLU":
        s = 1 / (1 + np.exp(-x))
        np.multiply(x, s, out=x)


_MATMUL, _ADD, _TANH, _ACT = range(4)


class NumpyForward(BatchedForward):
    """Batched MLP forward in NumPy (float32), with preallocated step buffers."""

    def __init__(self, spec: ForwardSpec) -> None:
        if spec.has_conv:
            raise bad_value("policy", "a CNN policy", "use TorchForward for convolutions")
        super().__init__(spec)
        self._layers: list[Any] = []
        self._buffers: dict[tuple[int, ...], list[tuple]] = {}  # input shape -> plan
        self._full_w: list[np.ndarray] = []
        self._full_b: list[np.ndarray | None] = []

    def prepare(self, params: np.ndarray) -> None:
        """Slice the candidate matrix into stacked ``(P, in, out)`` weights and ``(P, 1, out)`` biases."""
        params = self._check(np.asarray(params, dtype=np.float32))
        p = params.shape[0]
        self._layers = []
        self._full_w, self._full_b = [], []
        for op in self.spec.ops:
            if isinstance(op, Linear):
                n_w = op.in_features * op.out_features
                w = params[:, op.weight_offset : op.weight_offset + n_w]
                w = np.ascontiguousarray(w.reshape(p, op.out_features, op.in_features).transpose(0, 2, 1))
                b = None
                if op.bias_offset is not None:
                    b = params[:, op.bias_offset : op.bias_offset + op.out_features]
                    b = np.ascontiguousarray(b.reshape(p, 1, op.out_features))
                self._layers.append(("linear", w, b))
                self._full_w.append(w)
                self._full_b.append(b)
            elif isinstance(op, Activation):
                self._layers.append(("act", op.name, dict(op.params)))
            # Flatten: the MLP input is flattened once in __call__
        self._buffers = {}

    def _plan(self, shape: tuple[int, ...], weights: list[np.ndarray], biases: list[Any]) -> list[tuple]:
        """Flat list of ``(kind, a, b)`` steps with preallocated outputs for inputs of ``shape``."""
        plan: list[tuple] = []
        li = 0
        for layer in self._layers:
            if layer[0] == "linear":
                out = np.empty((*shape, weights[li].shape[-1]), dtype=np.float32)
                plan.append((_MATMUL, weights[li], out))
                if biases[li] is not None:
                    plan.append((_ADD, biases[li], None))
                li += 1
            elif layer[1] == "Tanh":
                plan.append((_TANH, None, None))
            elif layer[1] != "Identity":
                plan.append((_ACT, layer[1], layer[2]))
        return plan

    @staticmethod
    def _execute(x: np.ndarray, plan: list[tuple]) -> np.ndarray:
        h = x
        matmul, add, tanh = np.matmul, np.add, np.tanh
        for kind, a, b in plan:
            if kind == _MATMUL:
                matmul(h, a, out=b)
                h = b
            elif kind == _ADD:
                add(h, a, out=h)
            elif kind == _TANH:
                tanh(h, out=h)
            else:
                _np_activation(a, b, h)
        return h

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forward ``(P, E, *obs_shape)`` float32 observations; returns ``(P, E, output_dim)``."""
        shape = obs.shape
        plan = self._buffers.get(shape)
        if plan is None:
            plan = self._plan(shape[:2], self._full_w, self._full_b)
            self._buffers[shape] = plan
        x = obs.reshape(shape[0], shape[1], -1)
        if x.dtype != np.float32:
            x = x.astype(np.float32)
        if self.spec.scale_images:
            x = x / np.float32(255.0)
        return self._execute(x, plan)

    def _gathered(self, obs: np.ndarray, candidate: np.ndarray) -> np.ndarray:
        n = obs.shape[0]
        x = obs.reshape(n, 1, -1).astype(np.float32, copy=False)
        if self.spec.scale_images:
            x = x / np.float32(255.0)
        w = [wi[candidate] for wi in self._full_w]
        b = [None if bi is None else bi[candidate] for bi in self._full_b]
        return self._execute(x, self._plan((n, 1), w, b))[:, 0, :].copy()


__all__ = ["NumpyForward"]
