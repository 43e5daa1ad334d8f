"""es_bench in rl-baselines3-zoo: the ``es`` algorithm, its Optuna sampler and presets for es_bench's envs.

``python -m es_bench.zoo train|enjoy|record_video ...`` runs rl_zoo3's own scripts, with the same
arguments, after three hooks (:func:`register`):

- ``ESAlgo`` is added to rl_zoo3's algorithm table as ``es`` (``--algo es``);
- :func:`~es_bench.zoo.sampler.sample_es_params` is added to its Optuna samplers (``-optimize``)
  and :func:`~es_bench.zoo.sampler.convert_es_params` to its converters (``--trial-id``);
- es_bench's envs are registered with Gymnasium (as ``--gym-packages es_bench`` does).

When no ``--conf-file`` is given, :mod:`.launcher` passes one of the presets shipped in
``es_bench/zoo/hyperparams/`` (``es.yml`` always for ``--algo es``; ``dqn.yml`` / ``ppo.yml``
when they have an entry for the env) and otherwise leaves rl_zoo3's own presets in charge.
See ``docs/zoo.md``.

``rl_zoo3`` is imported only by :func:`register` and the launcher (it patches Gymnasium's
``TimeLimit`` on import), so ``import es_bench.zoo`` does not import it.
"""

from __future__ import annotations

from es_bench.zoo.presets import ALGO, HYPERPARAMS_DIR, conf_file_for, hyperparams_file, load_presets
from es_bench.zoo.registry import register

__all__ = ["ALGO", "HYPERPARAMS_DIR", "conf_file_for", "hyperparams_file", "load_presets", "register"]
