"""Building an entry's untrained model: what a run trains and what ``validate`` builds, written once.

A run (:mod:`es_bench.protocols.execution.single_run`) and the last check of a protocol
(:func:`es_bench.protocols.study.checks.check_models`) build the same model from the same
entry with :func:`build_model`; what differs between them is an argument:

- a run passes ``env_wrapper``: its DQN/PPO training VecEnv is wrapped in the NaN/inf
  observation guard (``es_bench.protocols.execution.obs_guard``, which this room may not
  import), under VecNormalize; the guard passes every observation through unchanged, so the
  model and its initial parameters are the same without it;
- a check passes ``default_device="cpu"`` (it never waits for a GPU), ``wrap_env_errors=True``
  (a failure to make the env is an :class:`EnvBuildError`, so that it is blamed on the env
  and not on a hyperparameter) and ``close_on_failure=True`` (a constructor that fails leaves
  no env open).

Stable-Baselines3 and Gymnasium are imported inside the functions: importing this module
costs nothing.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from es_bench.protocols.study import algorithm_names as algos
from es_bench.protocols.study.envs import make_id

#: The algorithm that builds its own population's vector env from an env id or ``EnvSpec``.
ES_ALGO = "ESAlgo"

#: Wraps an SB3 training VecEnv (before VecNormalize) and returns the wrapped VecEnv.
EnvWrapper = Callable[[Any], Any]


class EnvBuildError(Exception):
    """Making a model's training env failed (``cause`` is what a run would record).

    Args:
        cause: The error the env raised.
    """

    def __init__(self, cause: BaseException) -> None:
        super().__init__(str(cause))
        self.cause = cause


def model_kwargs(hyperparams: dict[str, Any], policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Constructor kwargs as a run resolves them (``policy_kwargs`` inside when there are any).

    Args:
        hyperparams: The entry's hyperparameters, names unresolved.
        policy_kwargs: The entry's policy kwargs, names unresolved.

    Returns:
        The resolved hyperparameters (see ``algorithm_names.resolve_kwargs``), with
        ``policy_kwargs`` when it is not empty.
    """
    kwargs = algos.resolve_kwargs(hyperparams)
    pk = algos.resolve_kwargs(policy_kwargs)
    if pk:
        kwargs["policy_kwargs"] = pk
    return kwargs


def pretrained_kwargs(
    es: Any,
    algo: str,
    hyperparams: dict[str, Any],
    policy_kwargs: dict[str, Any],
    *,
    fine_tune_defaults: bool,
) -> dict[str, Any]:
    """Constructor kwargs of the target of a transfer: compatible with the ES model's network.

    Args:
        es: The ES model whose network is copied in.
        algo: The target's algorithm (``"DQN"`` or ``"PPO"``).
        hyperparams: The target's hyperparameters, names unresolved.
        policy_kwargs: The target's policy kwargs, names unresolved (they override the
            transfer's).
        fine_tune_defaults: For DQN, start from ``pretrained_dqn_kwargs`` (the entry's
            hyperparameters override them).

    Returns:
        The resolved kwargs, ``policy_kwargs`` included.
    """
    transfer = importlib.import_module("es_bench.algos.transfer")
    kwargs = algos.resolve_kwargs(hyperparams)
    if algo == "DQN" and fine_tune_defaults:
        kwargs = transfer.pretrained_dqn_kwargs(es, **kwargs)
    kwargs["policy_kwargs"] = {
        **transfer.transfer_policy_kwargs(es, algo),
        **algos.resolve_kwargs(policy_kwargs),
    }
    return kwargs


def model_env(
    algo: str,
    env_id: str,
    env_kwargs: dict[str, Any],
    n_envs: int,
    seed: int,
    vec_normalize: dict[str, Any] | None = None,
    *,
    env_wrapper: EnvWrapper | None = None,
) -> Any:
    """What a model of ``algo`` is built on: an env id or ``EnvSpec`` for ESAlgo, a VecEnv for SB3.

    ESAlgo gets the env id, or with env kwargs the ``EnvSpec`` of a ``gym.make`` probe (closed
    at once; its spec holds the kwargs and the lanes are built from it). SB3 algorithms get a
    seeded :func:`es_bench.envs.sb3_vec_env.make_sb3_vec_env` VecEnv (the env's native vector
    env in one NumPy call where it matches the scalar env bit for bit, else ``make_vec_env``'s
    DummyVecEnv), passed through ``env_wrapper``, then VecNormalize'd if asked.

    Args:
        algo: Algorithm name.
        env_id: Gymnasium id as the protocol writes it (made as :func:`~es_bench.protocols.study.envs.make_id`
            of it).
        env_kwargs: ``gym.make`` kwargs.
        n_envs: SB3 VecEnv size (not used by ESAlgo).
        seed: The seed of the VecEnv.
        vec_normalize: VecNormalize kwargs, or None.
        env_wrapper: Applied to the SB3 VecEnv before VecNormalize, or None.

    Returns:
        An env id, an ``EnvSpec`` or a VecEnv.
    """
    env_id = make_id(env_id)  # es_bench's env even where another package holds the written id
    if algos.canonical_name(algo) == ES_ALGO:
        import gymnasium as gym

        if not env_kwargs:
            return env_id
        probe = gym.make(env_id, **env_kwargs)
        probe.close()
        return probe.spec
    from es_bench.envs.sb3_vec_env import make_sb3_vec_env  # imports SB3: built lazily

    venv = make_sb3_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs or None)
    if env_wrapper is not None:
        venv = env_wrapper(venv)
    if vec_normalize is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize(venv, **vec_normalize)
    return venv


def build_model(
    algo: str,
    policy: str,
    env_id: str,
    env_kwargs: dict[str, Any],
    kwargs: dict[str, Any],
    *,
    seed: int,
    n_envs: int = 1,
    vec_normalize: dict[str, Any] | None = None,
    env_wrapper: EnvWrapper | None = None,
    default_device: str | None = None,
    wrap_env_errors: bool = False,
    close_on_failure: bool = False,
) -> Any:
    """Build an untrained model of ``algo`` on its env (:func:`model_env`).

    Args:
        algo: Algorithm name.
        policy: Policy name.
        env_id: Gymnasium id.
        env_kwargs: ``gym.make`` kwargs.
        kwargs: Constructor kwargs, already resolved (:func:`model_kwargs`), ``policy_kwargs``
            included.
        seed: The seed of the model and its env.
        n_envs: SB3 VecEnv size.
        vec_normalize: VecNormalize kwargs, or None.
        env_wrapper: Applied to an SB3 training VecEnv before VecNormalize (a run's
            observation guard), or None.
        default_device: The ``device`` of a constructor that takes one when ``kwargs`` names
            none (a check's ``"cpu"``), or None for the constructor's own default.
        wrap_env_errors: Raise a failure to make the env as :class:`EnvBuildError`.
        close_on_failure: Close the env when the constructor fails.

    Returns:
        The model.

    Raises:
        EnvBuildError: With ``wrap_env_errors``, if the env cannot be made (its ``cause`` is
            the error a run would record).
        Exception: Whatever the env (without ``wrap_env_errors``) or the constructor raises.
    """
    cls = algos.resolve_algorithm(algo)
    if (
        default_device is not None
        and "device" not in kwargs
        and "device" in algos.constructor_parameters(cls)[0]
    ):
        kwargs = {**kwargs, "device": default_device}
    try:
        env = model_env(algo, env_id, env_kwargs, n_envs, seed, vec_normalize, env_wrapper=env_wrapper)
    except Exception as exc:
        if not wrap_env_errors:
            raise
        raise EnvBuildError(exc) from exc
    try:
        return cls(policy, env, seed=seed, verbose=0, **kwargs)
    except BaseException:
        close = getattr(env, "close", None)  # an id or an EnvSpec holds nothing open
        if close_on_failure and callable(close):
            close()
        raise
