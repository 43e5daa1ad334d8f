"""The hooks es_bench adds to rl_zoo3's tables (its algorithms, Optuna samplers and converters)."""

from __future__ import annotations

from es_bench.errors import missing_dependency
from es_bench.zoo.presets import ALGO
from es_bench.zoo.sampler import convert_es_params, sample_es_params


def register() -> None:
    """Make ``--algo es`` and es_bench's env ids work in rl_zoo3's scripts (idempotent).

    Adds ``ESAlgo`` (as :class:`~es_bench.zoo.algo.ZooESAlgo`) to ``rl_zoo3.utils.ALGOS`` and
    the ES sampler and converter to ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` /
    ``HYPERPARAMS_CONVERTER`` (the dicts every rl_zoo3 script reads, changed in place), and
    registers es_bench's envs with Gymnasium. Call it before the script builds its argument
    parser (``--algo``'s choices are read from ``ALGOS``).

    Raises:
        MissingDependencyError: If rl_zoo3 (or Optuna, which it needs) is not installed.
    """
    try:
        from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
        from rl_zoo3.utils import ALGOS
    except ImportError as e:
        raise missing_dependency("rl_zoo3", "zoo", "es_bench.zoo") from e
    from es_bench.envs.registration import register_envs
    from es_bench.zoo.algo import ZooESAlgo

    register_envs()
    ALGOS[ALGO] = ZooESAlgo
    HYPERPARAMS_SAMPLER[ALGO] = sample_es_params
    HYPERPARAMS_CONVERTER[ALGO] = convert_es_params
