"""es_bench: is Evolution Strategies quicker than deep RL, and does ES pretraining help?

Importing this package registers every es_bench environment with Gymnasium
(``FlappyBird-v0``, ``es_bench/Breakout-v0``, ``es_bench/BreakoutRAM-v0``,
``es_bench/HalfCheetah-v0``, ``es_bench/Hopper-v0``, ``es_bench/Walker2d-v0``).

Gymnasium is a dependency of the package, but the NumPy ES core (``es_bench.algos.es_core``)
is usable on its own (e.g. vendored into a worker image with NumPy only): importing it runs
this file, so registration is skipped, not failed, when Gymnasium cannot be imported.
"""

from __future__ import annotations

import importlib.util

from es_bench.errors import ConfigError, EsBenchError, MissingDependencyError

__version__ = "0.1.0"

if importlib.util.find_spec("gymnasium") is not None:
    from es_bench.envs.registration import register_envs

    register_envs()

__all__ = ["ConfigError", "EsBenchError", "MissingDependencyError", "__version__"]


def __getattr__(name: str):  # lazy: keeps `import es_bench` free of torch/SB3 start-up cost
    if name == "ESAlgo":
        from es_bench.algos import ESAlgo

        return ESAlgo
    raise AttributeError(f"module 'es_bench' has no attribute {name!r}")
