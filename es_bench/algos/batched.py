"""One forward pass for a whole population: stacked parameters, batched over candidates.

A policy is described once as a :class:`ForwardSpec` (a picklable list of layer operations with
their offsets into the flat parameter vector of :mod:`es_bench.algos.policies`). Each
generation, :meth:`BatchedForward.prepare` slices the ``(P, num_params)`` candidate matrix into
stacked per-layer weights; then every env step costs one call for all candidates:

* :class:`NumpyForward` (MLPs): ``np.matmul`` over ``(P, E, in) @ (P, in, out)``, a fixed
  number of NumPy calls per step whatever ``P`` is;
* :class:`TorchForward` (CNNs, or any net on an accelerator): ``unfold`` + ``baddbmm`` per
  convolution, ``baddbmm`` per linear layer.

Each candidate's output depends only on its own parameters and observations (batched matmul
computes candidate by candidate), so splitting a population across workers gives the same
numbers as evaluating it in one batch. For the PyTorch forward on the CPU this needs two
precautions, taken by :class:`TorchForward` (see :func:`_one_thread`): every call runs with one
intra-op thread, and a single candidate is evaluated as a batch of two.
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from es_bench.algos.lanes import is_image_box
from es_bench.errors import bad_value

# activation class name -> (numpy name, kwargs read from the module)
_ACTIVATIONS: dict[str, tuple[str, ...]] = {
    "Tanh": (),
    "ReLU": (),
    "LeakyReLU": ("negative_slope",),
    "ELU": ("alpha",),
    "Sigmoid": (),
    "SiLU": (),
    "Identity": (),
}


@dataclass(frozen=True)
class Linear:
    """A fully connected layer: weight ``(out, in)`` at ``weight_offset``, optional bias."""

    weight_offset: int
    in_features: int
    out_features: int
    bias_offset: int | None


@dataclass(frozen=True)
class Conv2d:
    """A 2-D convolution: weight ``(out, in, k, k)`` at ``weight_offset``, optional bias."""

    weight_offset: int
    in_channels: int
    out_channels: int
    kernel_size: tuple[int, int]
    stride: tuple[int, int]
    padding: tuple[int, int]
    bias_offset: int | None


@dataclass(frozen=True)
class Activation:
    """An elementwise activation by name (see ``_ACTIVATIONS``) with its parameters."""

    name: str
    params: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class Flatten:
    """Flatten everything after the (candidate, episode) axes."""


Op = Linear | Conv2d | Activation | Flatten


@dataclass(frozen=True)
class ForwardSpec:
    """Picklable description of a policy's forward pass.

    Attributes:
        ops: Layer operations in order (features extractor, then ``net``).
        num_params: Length of the flat parameter vector.
        obs_shape: Shape of one observation as the policy sees it.
        scale_images: Divide observations by 255 first (SB3 image preprocessing).
        output_dim: Number of outputs per observation.
        has_conv: Whether the spec contains a convolution (needs :class:`TorchForward`).
    """

    ops: tuple[Op, ...]
    num_params: int
    obs_shape: tuple[int, ...]
    scale_images: bool
    output_dim: int

    @property
    def has_conv(self) -> bool:
        """Whether any layer is a convolution."""
        return any(isinstance(op, Conv2d) for op in self.ops)


def _pair(v: Any) -> tuple[int, int]:
    return (int(v), int(v)) if isinstance(v, int) else (int(v[0]), int(v[1]))


def _ops_of(module: Any, offsets: dict[int, int], ops: list[Op]) -> None:
    """Append the operations of ``module`` (recursing into containers) to ``ops``."""
    from torch import nn

    if isinstance(module, nn.Linear):
        ops.append(
            Linear(
                offsets[id(module.weight)],
                module.in_features,
                module.out_features,
                None if module.bias is None else offsets[id(module.bias)],
            )
        )
    elif isinstance(module, nn.Conv2d):
        if module.groups != 1 or _pair(module.dilation) != (1, 1) or isinstance(module.padding, str):
            raise bad_value("policy", module, "the batched forward supports plain Conv2d only")
        ops.append(
            Conv2d(
                offsets[id(module.weight)],
                module.in_channels,
                module.out_channels,
                _pair(module.kernel_size),
                _pair(module.stride),
                _pair(module.padding),
                None if module.bias is None else offsets[id(module.bias)],
            )
        )
    elif isinstance(module, nn.Flatten):
        ops.append(Flatten())
    elif type(module).__name__ in _ACTIVATIONS and type(module).__module__.startswith("torch.nn"):
        names = _ACTIVATIONS[type(module).__name__]
        ops.append(Activation(type(module).__name__, tuple((n, float(getattr(module, n))) for n in names)))
    elif isinstance(module, nn.Sequential) or type(module).__name__ in {
        "FlattenExtractor",
        "NatureCNN",
    }:
        for child in module.children():
            _ops_of(child, offsets, ops)
    else:
        raise bad_value(
            "policy",
            type(module).__name__,
            "the batched ES forward supports Linear, Conv2d, Flatten, Sequential and "
            f"{', '.join(_ACTIVATIONS)} modules",
        )


def spec_from_policy(policy: Any) -> ForwardSpec:
    """Describe an :class:`~es_bench.algos.policies.ESPolicy` as a :class:`ForwardSpec`.

    Args:
        policy: The policy (``features_extractor`` then ``net``).

    Returns:
        The spec, with offsets matching ``parameters_to_vector(policy.parameters())``.

    Raises:
        ConfigError: If the policy uses modules the batched forward cannot express.
    """
    offsets: dict[int, int] = {}
    pos = 0
    for p in policy.parameters():
        offsets[id(p)] = pos
        pos += p.numel()
    ops: list[Op] = []
    _ops_of(policy.features_extractor, offsets, ops)
    _ops_of(policy.net, offsets, ops)
    space = policy.observation_space
    scale = bool(policy.normalize_images and is_image_box(space))
    return ForwardSpec(tuple(ops), pos, tuple(space.shape), scale, int(policy.action_dim))


class BatchedForward(ABC):
    """Forward pass of ``P`` candidates at once (see the module docstring)."""

    def __init__(self, spec: ForwardSpec) -> None:
        self.spec = spec
        self.population = 0

    @abstractmethod
    def prepare(self, params: np.ndarray) -> None:
        """Load a ``(P, num_params)`` candidate matrix for the following calls."""

    @abstractmethod
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Map observations ``(P, E, *obs_shape)`` to outputs ``(P, E, output_dim)``."""

    def gathered(self, obs: np.ndarray, candidate: np.ndarray) -> np.ndarray:
        """Map observations ``(N, *obs_shape)`` of lanes owned by ``candidate[N]`` to outputs.

        Used when lanes are reassigned between candidates (SB3 VecEnv evaluation); costs a
        gather of the candidates' weights.
        """
        return self._gathered(obs, np.asarray(candidate, dtype=np.int64))

    @abstractmethod
    def _gathered(self, obs: np.ndarray, candidate: np.ndarray) -> np.ndarray: ...

    def _check(self, params: np.ndarray) -> np.ndarray:
        if params.ndim != 2 or params.shape[1] != self.spec.num_params:
            raise bad_value(
                "params", f"array of shape {params.shape}", f"use (P, {self.spec.num_params})"
            )
        self.population = params.shape[0]
        return params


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


def make_forward(spec: ForwardSpec, kind: str = "auto", device: Any = "cpu") -> BatchedForward:
    """Build the batched forward for a spec.

    Args:
        spec: The forward spec.
        kind: ``"numpy"``, ``"torch"`` or ``"auto"`` (NumPy for MLPs on CPU, torch otherwise).
        device: Torch device (torch forward only).

    Returns:
        A :class:`BatchedForward`.
    """
    if kind not in ("auto", "numpy", "torch"):
        raise bad_value("forward", kind, "use 'auto', 'numpy' or 'torch'")
    if kind == "numpy" and spec.has_conv:
        raise bad_value("forward", kind, "CNN policies need the 'torch' forward")
    if kind == "auto":
        kind = "torch" if spec.has_conv or str(device).split(":")[0] not in ("cpu",) else "numpy"
    return NumpyForward(spec) if kind == "numpy" else TorchForward(spec, device)


__all__ = [
    "Activation",
    "BatchedForward",
    "Conv2d",
    "Flatten",
    "ForwardSpec",
    "Linear",
    "NumpyForward",
    "TorchForward",
    "make_forward",
    "spec_from_policy",
]
