"""ES algorithms: the NumPy ES core, ES policies, the population's rollouts, backends and ``ESAlgo``.

``ESAlgo`` is a Stable-Baselines3 algorithm (its generation loop is
:class:`PopulationAlgorithm`'s); :class:`OpenAIES` is the Gym-free ask/tell core it is built on,
one :class:`AskTellStrategy` among possible others; the backends (``serial``, ``processes``,
``ray``) evaluate the candidates and keep the strategy's worker replicas in step; ``transfer``
copies ES weights into SB3 DQN/PPO models.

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
    "PopulationAlgorithm": "es_bench.algos.population_algorithm",
    "OpenAIES": "es_bench.algos.es_core",
    "AskTellStrategy": "es_bench.algos.strategy",
    "Ask": "es_bench.algos.strategy",
    "TellStats": "es_bench.algos.strategy",
    "centered_ranks": "es_bench.algos.fitness",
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
