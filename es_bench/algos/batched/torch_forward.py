"""Batched forward in PyTorch (:class:`TorchForward`): CNNs, or any net on an accelerator.

Convolutions run as ``unfold`` + ``baddbmm``, linear layers as ``baddbmm``. On the CPU every
call is pinned to one intra-op thread and never sees a batch of one (see :func:`_one_thread`).
``torch`` is imported when a :class:`TorchForward` is built, not when this module is imported,
so ``es_bench.algos.batched`` (and with it the NumPy forward) stays importable without PyTorch.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from es_bench.algos.batched.base import BatchedForward
from es_bench.algos.batched.spec import Activation, Conv2d, ForwardSpec, Linear


@contextlib.contextmanager
def _one_thread(th: Any) -> Iterator[None]:
    """Run the enclosed PyTorch CPU work with one intra-op thread, then restore the count.

    Why the CPU forward is pinned to one thread and never sees a batch of one (measured with
    torch 2.13 / oneMKL 2024.2; ``tests/algos/test_batched.py`` checks it):

    * ``bmm``/``baddbmm`` of a batch of one candidate go to MKL's plain ``sgemm``, larger
      batches to ``sgemm_batch``; the two round differently for some shapes (e.g. the
      matrix-vector products of a CNN evaluated on one episode per candidate), so a worker
      whose slice holds one candidate would disagree with the serial batch.
    * A multi-threaded ``sgemm`` splits long reductions between threads (the 1 x 3136 x 512
      linear layer of NatureCNN on one episode differs in the last bits between 1 and 2
      threads). Worker processes run one thread; the serial driver runs
      ``torch.get_num_threads()`` threads (2 on a 2-core machine), and, unless it called
      ``torch.set_num_threads``, with ``MKL_DYNAMIC`` on, under which MKL may change the number
      of threads of a call at run time (MKL documents bitwise reproducibility only for a fixed
      thread count with ``MKL_DYNAMIC`` off).

    With one thread, ``sgemm_batch`` computes each candidate's product by itself with the same
    kernel whatever the batch size and position, so every candidate's output is bit-for-bit
    independent of the batch it is in and of the caller's thread settings. The serial backend
    loses intra-op parallelism for CNNs; the processes backend is the way to use several cores.
    Restoring the count with ``torch.set_num_threads`` also turns ``MKL_DYNAMIC`` off.
    """
    n = th.get_num_threads()
    if n == 1:
        yield
        return
    th.set_num_threads(1)
    try:
        yield
    finally:
        th.set_num_threads(n)


class TorchForward(BatchedForward):
    """Batched forward in PyTorch: convolutions as ``unfold`` + ``baddbmm``, linear as ``baddbmm``.

    On the CPU, every call runs with one intra-op thread and a single candidate (or a single
    gathered lane) is evaluated as a batch of two identical rows, so each candidate's output is
    bit-for-bit independent of the batch and of the caller's thread count (see
    :func:`_one_thread`).

    Args:
        spec: The forward spec.
        device: Torch device for the stacked weights and activations.
    """

    def __init__(self, spec: ForwardSpec, device: Any = "cpu") -> None:
        # Imported here, not at module level, so that importing es_bench.algos.batched (the
        # NumPy forward of the worker processes) does not import PyTorch.
        import torch as th

        super().__init__(spec)
        self._th = th
        self.device = th.device(device)
        self._cpu = self.device.type == "cpu"
        self._pad = False  # one candidate, stored twice (CPU only)
        self._layers: list[Any] = []

    def _threads(self) -> contextlib.AbstractContextManager[None]:
        return _one_thread(self._th) if self._cpu else contextlib.nullcontext()

    def prepare(self, params: np.ndarray) -> None:
        """Slice the candidate matrix into stacked torch weights on :attr:`device`."""
        params = self._check(np.asarray(params, dtype=np.float32))
        self._pad = self._cpu and params.shape[0] == 1
        if self._pad:
            params = np.concatenate([params, params])
        with self._threads():
            self._prepare(params)

    def _prepare(self, params: np.ndarray) -> None:
        th = self._th
        p = params.shape[0]
        flat = th.as_tensor(params, device=self.device)
        self._layers = []
        for op in self.spec.ops:
            if isinstance(op, Linear):
                n_w = op.in_features * op.out_features
                w = flat[:, op.weight_offset : op.weight_offset + n_w]
                w = w.reshape(p, op.out_features, op.in_features).transpose(1, 2).contiguous()
                b = None
                if op.bias_offset is not None:
                    b = flat[:, op.bias_offset : op.bias_offset + op.out_features].reshape(p, 1, -1)
                    b = b.contiguous()
                self._layers.append(("linear", w, b))
            elif isinstance(op, Conv2d):
                kh, kw = op.kernel_size
                k = op.in_channels * kh * kw
                w = flat[:, op.weight_offset : op.weight_offset + op.out_channels * k]
                w = w.reshape(p, op.out_channels, k).contiguous()
                b = None
                if op.bias_offset is not None:
                    b = flat[:, op.bias_offset : op.bias_offset + op.out_channels]
                    b = b.reshape(p, op.out_channels, 1).contiguous()
                self._layers.append(("conv", w, b, op))
            elif isinstance(op, Activation):
                self._layers.append(("act", op.name, dict(op.params)))
            else:
                self._layers.append(("flatten",))

    def _activation(self, name: str, params: dict[str, float], x: Any) -> Any:
        f = self._th.nn.functional
        if name == "Tanh":
            return self._th.tanh(x)
        if name == "ReLU":
            return f.relu(x)
        if name == "LeakyReLU":
            return f.leaky_relu(x, params["negative_slope"])
        if name == "ELU":
            return f.elu(x, params["alpha"])
        if name == "Sigmoid":
            return self._th.sigmoid(x)
        if name == "SiLU":
            return f.silu(x)
        return x

    def _forward_tensor(self, x: Any, layers: list[Any]) -> Any:
        """Forward a ``(P, E, ...)`` float tensor through ``layers``."""
        th = self._th
        p, e = x.shape[0], x.shape[1]
        for layer in layers:
            kind = layer[0]
            if kind == "conv":
                _, w, b, op = layer
                c, h, wd = x.shape[2], x.shape[3], x.shape[4]
                cols = th.nn.functional.unfold(
                    x.reshape(p * e, c, h, wd), op.kernel_size, padding=op.padding, stride=op.stride
                )
                k, n_loc = cols.shape[1], cols.shape[2]
                cols = cols.reshape(p, e, k, n_loc).permute(0, 2, 1, 3).reshape(p, k, e * n_loc)
                out = th.bmm(w, cols) if b is None else th.baddbmm(b, w, cols)
                ho = (h + 2 * op.padding[0] - op.kernel_size[0]) // op.stride[0] + 1
                wo = (wd + 2 * op.padding[1] - op.kernel_size[1]) // op.stride[1] + 1
                x = out.reshape(p, op.out_channels, e, ho, wo).permute(0, 2, 1, 3, 4)
            elif kind == "linear":
                _, w, b = layer
                x = x.reshape(p, e, -1) if x.dim() != 3 else x
                x = th.bmm(x, w) if b is None else th.baddbmm(b, x, w)
            elif kind == "act":
                x = self._activation(layer[1], layer[2], x)
            else:
                x = x.reshape(p, e, -1)
        return x

    def _to_tensor(self, obs: np.ndarray) -> Any:
        th = self._th
        x = th.as_tensor(np.ascontiguousarray(obs), device=self.device).float()
        if self.spec.scale_images:
            x = x / 255.0
        return x

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forward ``(P, E, *obs_shape)`` observations; returns a ``(P, E, output_dim)`` array."""
        if self._pad:
            obs = np.concatenate([obs, obs])
        with self._threads(), self._th.no_grad():
            x = self._to_tensor(obs)
            if not self.spec.has_conv:
                x = x.reshape(x.shape[0], x.shape[1], -1)
            out = self._forward_tensor(x, self._layers).cpu().numpy()
        return out[:1] if self._pad else out

    def _gathered(self, obs: np.ndarray, candidate: np.ndarray) -> np.ndarray:
        single = self._cpu and candidate.shape[0] == 1
        if single:  # a batch of one would take another MKL kernel (see _one_thread)
            obs, candidate = np.concatenate([obs, obs]), np.concatenate([candidate, candidate])
        with self._threads(), self._th.no_grad():
            idx = self._th.as_tensor(candidate, device=self.device)
            layers = []
            for layer in self._layers:
                if layer[0] in ("linear", "conv"):
                    w = layer[1][idx]
                    b = None if layer[2] is None else layer[2][idx]
                    layers.append((layer[0], w, b, *layer[3:]))
                else:
                    layers.append(layer)
            x = self._to_tensor(obs)
            x = x.reshape(x.shape[0], 1, *x.shape[1:])
            if not self.spec.has_conv:
                x = x.reshape(x.shape[0], 1, -1)
            out = self._forward_tensor(x, layers)[:, 0, :].cpu().numpy()
        return out[:1] if single else out


__all__ = ["TorchForward"]
