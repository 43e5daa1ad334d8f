"""validate and a run build an entry's model with one function: the same model, parameter for parameter."""

from __future__ import annotations

from typing import Any

import pytest
import torch
from support.protocol_helpers import write

from es_bench.protocols.execution import single_run
from es_bench.protocols.execution.obs_guard import FiniteObservations
from es_bench.protocols.study import checks
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.model_build import EnvBuildError, build_model, model_kwargs
from es_bench.protocols.study.plan import RunSpec, expand

FLAPPY_PROTOCOL = """\
name: flappy-builds
env: {id: FlappyBird-v0}
seeds: [3]
budget: {timesteps: 1000}
eval: {every_steps: 500, episodes: 1}
threshold: {fraction: 0.25, reference: {random: 0, optimal: 100}}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}
    policy_kwargs: {net_arch: [16]}
  es_kwargs:
    algo: ESAlgo
    env_kwargs: {frame_skip: 2}
    hyperparams: {population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 1000}
    policy_kwargs: {net_arch: [16], activation_fn: Tanh}
"""


def _run_build(spec: RunSpec) -> Any:
    """The model a run starts from (``single_run._start_training`` without a pretrain)."""
    return single_run.build_model(
        spec.algo,
        spec.policy,
        spec.env_id,
        spec.env_kwargs,
        model_kwargs(spec.hyperparams, spec.policy_kwargs),
        seed=spec.seed,
        n_envs=spec.n_envs,
        vec_normalize=spec.vec_normalize,
    )


def _parameters(model: Any) -> list[torch.Tensor]:
    return [p.detach().cpu().clone() for p in model.policy.parameters()]


@pytest.mark.parametrize("name", ["es", "es_kwargs", "dqn"])
def test_validate_and_a_run_build_the_same_model(tmp_path, name):
    loaded = load_protocol(write(tmp_path, FLAPPY_PROTOCOL), build=False)
    p = loaded.protocol
    entry = p.algorithms[name]
    spec = next(s for s in expand(p) if s.entry == name)
    built: list[Any] = []
    es_models: dict[str, Any] = {}
    checked = checks._build_entry(p, entry, checks._kwargs(entry), es_models, built)
    run = _run_build(spec)
    try:
        assert type(checked) is type(run)
        a, b = _parameters(checked), _parameters(run)
        assert len(a) == len(b) > 0
        for x, y in zip(a, b, strict=True):
            assert torch.equal(x, y)
        if name == "dqn":  # the run's training env alone refuses NaN/inf observations
            assert isinstance(run.get_env(), FiniteObservations)
            assert not isinstance(checked.get_env(), FiniteObservations)
            assert checked.device.type == "cpu"
    finally:
        for model in [*built, *es_models.values(), run]:
            checks._discard(model)


def test_env_errors_are_wrapped_only_when_asked():
    args = ("ESAlgo", "MlpPolicy", "CartPole-v1", {"gravity_x": 1}, {"population_size": 4})
    with pytest.raises(EnvBuildError) as wrapped:
        build_model(*args, seed=0, wrap_env_errors=True)
    with pytest.raises(TypeError) as raw:
        build_model(*args, seed=0)
    assert type(wrapped.value.cause) is type(raw.value)
    assert str(wrapped.value.cause) == str(raw.value)
