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
precautions, taken by :class:`TorchForward` (see :mod:`.torch_forward`): every call runs with one
intra-op thread, and a single candidate is evaluated as a batch of two.

Modules: :mod:`.spec` (the :class:`ForwardSpec` and :func:`spec_from_policy`), :mod:`.base`
(the :class:`BatchedForward` interface), :mod:`.numpy_forward` and :mod:`.torch_forward`.
Importing this package does not import PyTorch (worker processes rely on it); only building a
:class:`TorchForward` or calling :func:`spec_from_policy` does.
"""

from __future__ import annotations

from typing import Any

from es_bench.algos.batched.base import BatchedForward
from es_bench.algos.batched.numpy_forward import NumpyForward
from es_bench.algos.batched.spec import Activation, Conv2d, Flatten, ForwardSpec, Linear, spec_from_policy
from es_bench.algos.batched.torch_forward import TorchForward
from es_bench.errors import bad_value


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
