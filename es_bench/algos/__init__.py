"""ES algorithms: the NumPy ES core, ES policies, batched population evaluation and ``ESAlgo``.

``ESAlgo`` is a Stable-Baselines3 algorithm; :class:`OpenAIES` is the Gym-free ask/tell core it
is built on; ``transfer`` copies ES weights into SB3 DQN/PPO models.

Names are imported lazily, so ES worker processes (which need only the core, the lanes and the
NumPy forward) start without importing PyTorch or Stable-Baselines3.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ESAlgo": "es_bench.algos.es_algo",
    "ESPolicy": "es_bench.algos.policies",
    "MlpPolicy": "es_bench.algos.policies",
    "CnnPolicy": "es_bench.algos.policies",
    "OpenAIES": "es_bench.algos.es_core",
    "Ask": "es_bench.algos.es_core",
    "TellStats": "es_bench.algos.es_core",
    "centered_ranks": "es_bench.algos.es_core",
    "Backend": "es_bench.algos.backends",
    "SerialBackend": "es_bench.algos.backends",
    "ProcessBackend": "es_bench.algos.backends",
    "register_backend": "es_bench.algos.backends",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'es_bench.algos' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
