import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from torch import nn

from es_bench.algos.batched import Linear, NumpyForward, TorchForward, make_forward, spec_from_policy
from es_bench.algos.policies import CnnPolicy, MlpPolicy
from es_bench.errors import ConfigError

OBS = spaces.Box(-5, 5, (7,), np.float32)


def population(policy, p: int, seed: int = 0, scale: float = 0.2) -> np.ndarray:
    theta = policy.get_flat_params()
    rng = np.random.default_rng(seed)
    return theta[None] + scale * rng.standard_normal((p, theta.size)).astype(np.float32)


def reference(policy, params: np.ndarray, obs: np.ndarray) -> np.ndarray:
    out = []
    for p in range(params.shape[0]):
        policy.set_flat_params(params[p])
        with th.no_grad():
            out.append(policy(th.as_tensor(obs[p])).numpy())
    return np.stack(out)


@pytest.mark.parametrize("activation", [nn.Tanh, nn.ReLU, nn.LeakyReLU, nn.ELU, nn.Sigmoid, nn.SiLU])
@pytest.mark.parametrize("kind", ["numpy", "torch"])
def test_mlp_forward_matches_the_torch_policy(activation, kind):
    pol = MlpPolicy(OBS, spaces.Discrete(3), net_arch=[16, 16], activation_fn=activation)
    params = population(pol, 5)
    obs = np.random.default_rng(1).uniform(-3, 3, (5, 4, 7)).astype(np.float32)
    fwd = make_forward(spec_from_policy(pol), kind)
    fwd.prepare(params)
    out = fwd(obs)
    assert out.shape == (5, 4, 3)
    np.testing.assert_allclose(out, reference(pol, params, obs), rtol=1e-5, atol=1e-5)


def test_auto_forward_kind():
    mlp = spec_from_policy(MlpPolicy(OBS, spaces.Discrete(2)))
    cnn = spec_from_policy(CnnPolicy(spaces.Box(0, 255, (1, 36, 36), np.uint8), spaces.Discrete(2)))
    assert isinstance(make_forward(mlp), NumpyForward)
    assert isinstance(make_forward(cnn), TorchForward)
    with pytest.raises(ConfigError, match="CNN policies need the 'torch' forward"):
        make_forward(cnn, "numpy")
    with pytest.raises(ConfigError, match="invalid forward"):
        make_forward(mlp, "jax")


def test_spec_offsets_follow_parameter_order():
    pol = MlpPolicy(OBS, spaces.Discrete(2), net_arch=[4])
    spec = spec_from_policy(pol)
    lin = [op for op in spec.ops if isinstance(op, Linear)]
    assert [(op.weight_offset, op.bias_offset) for op in lin] == [(0, 28), (32, 40)]
    assert spec.num_params == pol.num_params == 42


@pytest.mark.parametrize("kind", ["numpy", "torch"])
def test_each_candidate_depends_only_on_its_own_parameters(kind):
    # A worker evaluating a slice of the population must get the very same numbers.
    pol = MlpPolicy(OBS, spaces.Box(-1, 1, (2,), np.float32), net_arch=[32, 32])
    params = population(pol, 8)
    obs = np.random.default_rng(2).uniform(-3, 3, (8, 3, 7)).astype(np.float32)
    full = make_forward(spec_from_policy(pol), kind)
    full.prepare(params)
    part = make_forward(spec_from_policy(pol), kind)
    part.prepare(params[3:6])
    np.testing.assert_array_equal(full(obs)[3:6], part(obs[3:6]))


@pytest.mark.parametrize("kind", ["numpy", "torch"])
def test_gathered_forward_matches_population_forward(kind):
    pol = MlpPolicy(OBS, spaces.Discrete(2), net_arch=[8])
    params = population(pol, 4)
    obs = np.random.default_rng(3).uniform(-3, 3, (6, 7)).astype(np.float32)
    owner = np.array([3, 0, 0, 2, 1, 3])
    fwd = make_forward(spec_from_policy(pol), kind)
    fwd.prepare(params)
    got = fwd.gathered(obs, owner)
    want = np.stack([reference(pol, params[[c]], obs[[i]][None])[0, 0] for i, c in enumerate(owner)])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_cnn_forward_matches_the_torch_policy_and_scales_images():
    pol = CnnPolicy(spaces.Box(0, 255, (4, 84, 84), np.uint8), spaces.Discrete(4))
    params = population(pol, 3, scale=0.01)
    obs = np.random.default_rng(4).integers(0, 256, (3, 2, 4, 84, 84)).astype(np.uint8)
    fwd = make_forward(spec_from_policy(pol))
    fwd.prepare(params)
    out = fwd(obs)
    np.testing.assert_allclose(out, reference(pol, params, obs), rtol=1e-4, atol=1e-5)
    part = make_forward(spec_from_policy(pol))
    part.prepare(params[1:])
    np.testing.assert_array_equal(out[1:], part(obs[1:]))


def _splits(p: int) -> list[list[int]]:
    """Ways a backend may cut ``p`` candidates into contiguous slices (serial: one slice)."""
    return [[p], [p // 2, p - p // 2], [1, p - 1], [1] * p]


@pytest.mark.parametrize(
    ("obs_shape", "features_dim", "episodes"),
    [((1, 36, 36), 16, 1), ((1, 36, 36), 16, 2), ((4, 84, 84), 512, 1)],
    ids=["tiny-E1", "tiny-E2", "atari-E1"],
)
def test_cnn_forward_of_a_candidate_ignores_its_batch_and_the_thread_count(
    obs_shape, features_dim, episodes
):
    # The serial backend runs the whole population in the caller's torch thread settings (2 on
    # a 2-core machine); a worker runs its slice, possibly a single candidate, with 1 thread.
    # MKL's batch-of-one sgemm and multi-threaded sgemm round differently from the 1-thread
    # sgemm_batch, so without TorchForward's precautions (one thread, no batch of one) these
    # differ in the last bits: tiny-E1 in every split with a one-candidate slice, with 1 or 2
    # threads; atari-E1 in those splits with 2 threads.
    pol = CnnPolicy(spaces.Box(0, 255, obs_shape, np.uint8), spaces.Discrete(4),
                    features_extractor_kwargs={"features_dim": features_dim})
    params = population(pol, 4, scale=0.05)
    obs = np.random.default_rng(5).integers(0, 256, (4, episodes, *obs_shape)).astype(np.uint8)
    spec = spec_from_policy(pol)
    caller_threads = th.get_num_threads()
    outputs = {}
    try:
        for threads in (1, 2):
            th.set_num_threads(threads)
            for split in _splits(4):
                parts, start = [], 0
                for size in split:
                    fwd = TorchForward(spec)
                    fwd.prepare(params[start : start + size])
                    parts.append(fwd(obs[start : start + size]))
                    start += size
                outputs[(threads, tuple(split))] = np.concatenate(parts)
                assert th.get_num_threads() == threads  # the caller's setting is restored
            if episodes == 1:  # gathered lanes: one observation per candidate, as here
                fwd = TorchForward(spec)
                fwd.prepare(params)
                lanes = obs[:, 0]
                outputs[(threads, "gathered, one lane per call")] = np.stack(
                    [fwd.gathered(lanes[[c]], np.array([c])) for c in range(4)]
                )
                outputs[(threads, "gathered, all lanes")] = fwd.gathered(lanes, np.arange(4))[:, None]
    finally:
        th.set_num_threads(caller_threads)
    reference_out = outputs[(1, (4,))]
    for key, out in outputs.items():
        np.testing.assert_array_equal(out, reference_out, err_msg=f"{key}")


def test_unsupported_modules_are_rejected():
    pol = MlpPolicy(OBS, spaces.Discrete(2), activation_fn=nn.GELU)
    with pytest.raises(ConfigError, match="batched ES forward supports"):
        spec_from_policy(pol)


def test_prepare_checks_the_parameter_matrix():
    fwd = make_forward(spec_from_policy(MlpPolicy(OBS, spaces.Discrete(2))))
    with pytest.raises(ConfigError, match="invalid params"):
        fwd.prepare(np.zeros((2, 5), np.float32))
