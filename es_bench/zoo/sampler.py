"""The Optuna sampler of ES hyperparameters (sigma, learning rate, population) for rl_zoo3's ``-optimize``.

Same contract as rl_zoo3's ``hyperparams_opt.sample_*_params``: ``sample_es_params(trial,
n_actions, n_envs, additional_args)`` returns keyword arguments of ``ESAlgo``, and
``convert_es_params(trial.params)`` turns a finished trial's raw parameters back into them
(rl_zoo3's ``--trial-id`` loading).
"""

from __future__ import annotations

from typing import Any

#: Search space: (low, high) of each sampled value; the population is ``2 ** population_size_pow``.
SIGMA_RANGE = (0.005, 0.3)  # log-uniform
LEARNING_RATE_RANGE = (1e-4, 0.1)  # log-uniform
POPULATION_POW_RANGE = (3, 7)  # 8 ... 128 candidates (even: antithetic pairs)


def convert_es_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Turn an Optuna trial's raw parameters into ``ESAlgo`` keyword arguments.

    Args:
        sampled_params: ``trial.params``: ``sigma``, ``learning_rate`` and ``population_size_pow``.

    Returns:
        ``sigma``, ``learning_rate`` and ``population_size`` (``2 ** population_size_pow``); any
        other entry is passed through unchanged.
    """
    hyperparams = dict(sampled_params)
    if "population_size_pow" in hyperparams:
        hyperparams["population_size"] = 2 ** int(hyperparams.pop("population_size_pow"))
    return hyperparams


def sample_es_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample ES hyperparameters for one Optuna trial.

    Args:
        trial: An ``optuna.Trial``.
        n_actions: Size of a Box action space (unused: the signature of rl_zoo3's samplers).
        n_envs: Number of training envs (unused).
        additional_args: rl_zoo3's extra arguments (unused).

    Returns:
        ``ESAlgo`` keyword arguments: ``sigma``, ``learning_rate`` and ``population_size``.
    """
    del n_actions, n_envs, additional_args
    sampled = {
        "sigma": trial.suggest_float("sigma", *SIGMA_RANGE, log=True),
        "learning_rate": trial.suggest_float("learning_rate", *LEARNING_RATE_RANGE, log=True),
        "population_size_pow": trial.suggest_int("population_size_pow", *POPULATION_POW_RANGE),
    }
    trial.set_user_attr("population_size", 2 ** sampled["population_size_pow"])
    return convert_es_params(sampled)
