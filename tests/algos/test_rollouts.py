import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.running_mean_std import RunningMeanStd

from es_bench.algos.batched import make_forward, spec_from_policy
from es_bench.algos.lanes import SyncLanes, recipe_for
from es_bench.algos.policies import MlpPolicy
from es_bench.algos.rollouts import (
    PULSE_CHECK_STEPS,
    EvalSettings,
    EvalTask,
    LockstepRollouts,
    ObsMoments,
    ObsNormalizer,
    PopulationResult,
    Pulse,
    VecEnvRollouts,
    moments_chunk,
)
from es_bench.errors import ConfigError, NonFiniteReturnError


def make_population(env_id: str, p: int, seed: int = 0, scale: float = 0.5, **policy_kwargs):
    env = gym.make(env_id)
    pol = MlpPolicy(env.observation_space, env.action_space, **policy_kwargs)
    theta = pol.get_flat_params()
    rng = np.random.default_rng(seed)
    params = theta[None] + scale * rng.standard_normal((p, theta.size)).astype(np.float32)
    return pol, params


def rollouts(env_id: str, pol, p: int, settings: EvalSettings, mode: str = "auto", offset: int = 0):
    recipe = recipe_for(env_id, mode)
    lanes = recipe.make_lanes(p * settings.episodes_per_candidate)
    return LockstepRollouts(lanes, make_forward(spec_from_policy(pol)), settings,
                            num_candidates=p, candidate_offset=offset)


def rollout(pol, params, env_id: str, seed: int, cap: int | None = None) -> tuple[float, int]:
    """Play one episode of one candidate with the torch policy."""
    pol.set_flat_params(params)
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    total, n = 0.0, 0
    while True:
        action, _ = pol.predict(obs)
        obs, r, term, trunc, _ = env.step(action)
        total += r
        n += 1
        if term or trunc or (cap is not None and n >= cap):
            return total, n


@pytest.mark.parametrize("env_id", ["CartPole-v1", "FlappyBird-v0"])
def test_lockstep_returns_equal_single_env_rollouts(env_id):
    pol, params = make_population(env_id, 4)
    ev = rollouts(env_id, pol, 4, EvalSettings(episodes_per_candidate=2))
    seeds = np.array([11, 12])
    res = ev.evaluate(params, EvalTask(seeds))
    assert res.returns.shape == res.lengths.shape == (4, 2)
    for c in range(4):
        for e in range(2):
            ret, n = rollout(pol, params[c], env_id, int(seeds[e]))
            assert res.lengths[c, e] == n
            assert res.returns[c, e] == pytest.approx(ret, abs=1e-9)
    assert res.env_steps == int(res.lengths.sum())
    np.testing.assert_array_equal(res.fitness, res.returns.mean(axis=1))


def test_native_vector_env_is_used_for_flappy_and_sync_for_cartpole():
    assert recipe_for("FlappyBird-v0").vectorization_mode == "vector_entry_point"
    # CartPole's native vector env shares one generator and rejects per-env seeds
    assert recipe_for("CartPole-v1").vectorization_mode == "sync"
    assert recipe_for(gym.make("CartPole-v1")).spec.id == "CartPole-v1"
    assert recipe_for("CartPole-v1", "async").vectorization_mode == "async"


def test_env_steps_are_counted_exactly(step_counter):
    pol, params = make_population("es_bench_test/CountingCartPole-v0", 6)
    ev = rollouts("es_bench_test/CountingCartPole-v0", pol, 6, EvalSettings(episodes_per_candidate=3))
    res = ev.evaluate(params, EvalTask(np.array([1, 2, 3])))
    assert step_counter.steps == res.env_steps > 0
    assert res.idle_steps == 0  # sync lanes only step running episodes


def test_idle_lanes_of_a_vector_env_are_reported_not_counted():
    pol, params = make_population("FlappyBird-v0", 4)
    ev = rollouts("FlappyBird-v0", pol, 4, EvalSettings())
    res = ev.evaluate(params, EvalTask(np.array([5])))
    longest = int(res.lengths.max())
    assert res.env_steps + res.idle_steps == 4 * longest


def test_max_episode_steps_truncates():
    pol, params = make_population("CartPole-v1", 4, scale=0.0)
    with th.no_grad():
        params[:] = 0.0  # constant action: episodes still last > 5 steps
    ev = rollouts("CartPole-v1", pol, 4, EvalSettings(max_episode_steps=5))
    res = ev.evaluate(params, EvalTask(np.array([0])))
    assert res.lengths.max() == 5


def test_common_random_numbers_same_candidate_same_episode():
    pol, params = make_population("FlappyBird-v0", 4)
    params[1] = params[0]
    ev = rollouts("FlappyBird-v0", pol, 4, EvalSettings(episodes_per_candidate=3))
    res = ev.evaluate(params, EvalTask(np.array([7, 8, 9])))
    np.testing.assert_array_equal(res.returns[0], res.returns[1])


@pytest.mark.parametrize("env_id", ["CartPole-v1", "FlappyBird-v0"])
def test_slices_give_identical_results_to_the_full_population(env_id):
    pol, params = make_population(env_id, 6, seed=4)
    settings = EvalSettings(episodes_per_candidate=2, normalize_obs=True, collect_obs_stats=True)
    obs_dim = gym.make(env_id).observation_space.shape
    task = EvalTask(np.array([3, 4]), np.full(obs_dim, 0.1), np.full(obs_dim, 2.0))
    full = rollouts(env_id, pol, 6, settings).evaluate(params, task)
    parts = [
        rollouts(env_id, pol, 3, settings, offset=0).evaluate(params[:3], task),
        rollouts(env_id, pol, 3, settings, offset=3).evaluate(params[3:], task),
    ]
    joined = PopulationResult.concatenate(parts)
    np.testing.assert_array_equal(full.returns, joined.returns)
    np.testing.assert_array_equal(full.lengths, joined.lengths)
    np.testing.assert_array_equal(full.obs_sum, joined.obs_sum)
    np.testing.assert_array_equal(full.obs_sumsq, joined.obs_sumsq)
    for a, b in zip(full.obs_moments(), joined.obs_moments(), strict=True):
        np.testing.assert_array_equal(a, b)


def test_obs_moments_of_a_slice_match_the_population_with_the_population_chunk():
    # A lane's sums are accumulated chunk by chunk, so a worker holding half of the lanes must
    # use the chunk length of the whole population: with its own (longer) chunk the sums of 1024
    # lanes x 17 dims round differently from the serial rollouts'.
    rng = np.random.default_rng(0)
    steps, lanes, dim = 300, 1024, 17
    obs = rng.standard_normal((steps, lanes, dim))
    chunk = moments_chunk(lanes, (dim,))
    assert chunk < moments_chunk(lanes // 2, (dim,))
    full, half, own = (ObsMoments(lanes, (dim,)), ObsMoments(lanes // 2, (dim,), chunk),
                       ObsMoments(lanes // 2, (dim,)))
    for t in range(steps):
        active = rng.random(lanes) < 0.9
        full.push(obs[t], active)
        half.push(obs[t, : lanes // 2], active[: lanes // 2])
        own.push(obs[t, : lanes // 2], active[: lanes // 2])
    for m in (full, half, own):
        m.flush()
    np.testing.assert_array_equal(half.sum, full.sum[: lanes // 2])
    np.testing.assert_array_equal(half.sumsq, full.sumsq[: lanes // 2])
    assert not np.array_equal(own.sum, full.sum[: lanes // 2])  # why slices need the chunk


def test_worker_slices_use_the_population_moments_chunk():
    from es_bench.algos.backends import WorkerSetup, build_rollouts

    pol, _ = make_population("Pendulum-v1", 2)
    settings = EvalSettings(episodes_per_candidate=2, normalize_obs=True, collect_obs_stats=True)
    setup = WorkerSetup(recipe_for("Pendulum-v1"), spec_from_policy(pol), "auto", "cpu", settings,
                        population_size=3000)
    part = build_rollouts(setup, np.arange(1500, 1501))  # the serial one: np.arange(3000)
    try:
        assert part.moments_chunk == moments_chunk(6000, (3,)) < moments_chunk(2, (3,))
    finally:
        part.close()


def test_obs_moments_match_direct_computation():
    rng = np.random.default_rng(0)
    t, n = 600, 5  # more than one chunk
    obs = rng.standard_normal((t, n, 3))
    lengths = np.array([600, 1, 250, 257, 0])
    mom = ObsMoments(n, (3,), chunk=256)
    for k in range(t):
        mom.push(obs[k], k < lengths)
    mom.flush()
    for lane in range(n):
        x = obs[: lengths[lane], lane]
        np.testing.assert_allclose(mom.sum[lane], x.sum(0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mom.sumsq[lane], (x * x).sum(0), rtol=1e-12, atol=1e-12)


def test_population_moments_update_running_mean_std_like_direct_update():
    pol, params = make_population("CartPole-v1", 4)
    settings = EvalSettings(normalize_obs=True, collect_obs_stats=True)
    res = rollouts("CartPole-v1", pol, 4, settings).evaluate(
        params, EvalTask(np.array([0]), np.zeros(4), np.ones(4))
    )
    mean, var, count = res.obs_moments()
    assert count == res.env_steps
    rms = RunningMeanStd(shape=(4,))
    rms.update_from_moments(mean, var, count)
    assert rms.count == pytest.approx(count + 1e-4)
    assert np.all(var > 0)


def test_obs_normalizer_is_vecnormalize_formula():
    rng = np.random.default_rng(1)
    mean, var = rng.standard_normal(4), rng.uniform(0.01, 3, 4)
    obs = rng.standard_normal((9, 4)) * 100
    got = ObsNormalizer(mean, var, 1e-8, 10.0)(obs)
    want = np.clip((obs - mean) / np.sqrt(var + 1e-8), -10, 10).astype(np.float32)
    np.testing.assert_array_equal(got, want)


def test_nan_return_raises_and_names_the_candidate():
    pol, params = make_population("es_bench_test/NaNReward-v0", 4, scale=2.0)
    # candidate 2 always flaps (action 1), the others never do
    params[:] = 0.0
    last_bias = pol.num_params - 1
    params[2, last_bias] = 5.0
    lanes = SyncLanes([gym.make("es_bench_test/NaNReward-v0") for _ in range(4)])
    ev = LockstepRollouts(lanes, make_forward(spec_from_policy(pol)), EvalSettings(), 4, candidate_offset=8)
    with pytest.raises(NonFiniteReturnError, match="candidate 10 returned nan in episode 0"):
        ev.evaluate(params, EvalTask(np.array([0])))


def test_vecenv_rollouts_run_all_episodes_reproducibly():
    pol, params = make_population("CartPole-v1", 6)
    settings = EvalSettings(episodes_per_candidate=2, normalize_obs=True, collect_obs_stats=True)
    venv = make_vec_env("CartPole-v1", n_envs=4, seed=0)
    ev = VecEnvRollouts(venv, make_forward(spec_from_policy(pol)), settings, 6)
    task = EvalTask(np.array([5, 6]), np.zeros(4), np.ones(4))
    a = ev.evaluate(params, task)
    b = ev.evaluate(params, task)
    assert a.returns.shape == (6, 2)
    np.testing.assert_array_equal(a.returns, b.returns)
    np.testing.assert_array_equal(a.returns, a.lengths)  # CartPole: +1 per step
    assert a.obs_moments()[2] == a.env_steps


def test_sync_and_async_lanes_agree():
    pol, params = make_population("CartPole-v1", 3)
    settings = EvalSettings(episodes_per_candidate=2)
    task = EvalTask(np.array([21, 22]))
    sync = rollouts("CartPole-v1", pol, 3, settings, mode="sync")
    asyn = rollouts("CartPole-v1", pol, 3, settings, mode="async")
    try:
        a, b = sync.evaluate(params, task), asyn.evaluate(params, task)
    finally:
        asyn.close()
    np.testing.assert_array_equal(a.returns, b.returns)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    assert b.idle_steps == 6 * int(b.lengths.max()) - b.env_steps


def _lockstep_cartpole(pol, p: int, settings: EvalSettings):
    return rollouts("CartPole-v1", pol, p, settings)


def _vecenv_cartpole(pol, p: int, settings: EvalSettings):
    return VecEnvRollouts(make_vec_env("CartPole-v1", n_envs=3, seed=0),
                          make_forward(spec_from_policy(pol)), settings, p)


@pytest.mark.parametrize("build", [_lockstep_cartpole, _vecenv_cartpole], ids=["lockstep", "vecenv"])
def test_a_pulse_reports_growing_env_steps_and_changes_nothing(build):
    """Due at every look (0 s): one report every PULSE_CHECK_STEPS steps, each below the total."""
    pol, params = make_population("CartPole-v1", 4)
    settings = EvalSettings(episodes_per_candidate=2)
    task = EvalTask(np.array([3, 4]))
    plain = build(pol, 4, settings).evaluate(params, task)
    reports: list[int] = []
    pulsed = build(pol, 4, settings).evaluate(params, task, Pulse(reports.append, every_seconds=0))
    np.testing.assert_array_equal(pulsed.returns, plain.returns)
    np.testing.assert_array_equal(pulsed.lengths, plain.lengths)
    steps = pulsed.lengths.max() if build is _lockstep_cartpole else None
    if steps is not None:  # lockstep: a look every PULSE_CHECK_STEPS steps while a lane plays
        assert len(reports) == (int(steps) - 1) // PULSE_CHECK_STEPS
    assert len(reports) >= 2
    assert reports == sorted(reports) and len(set(reports)) == len(reports)
    assert 0 < reports[0] and reports[-1] < pulsed.env_steps


def test_a_pulse_waits_its_seconds_and_refuses_negative_ones():
    pol, params = make_population("CartPole-v1", 4)
    reports: list[int] = []
    ev = rollouts("CartPole-v1", pol, 4, EvalSettings(episodes_per_candidate=2))
    ev.evaluate(params, EvalTask(np.array([3, 4])), Pulse(reports.append, every_seconds=3600))
    assert reports == []
    with pytest.raises(ConfigError, match=r"every_seconds.*-1.*seconds >= 0"):
        Pulse(reports.append, every_seconds=-1)
