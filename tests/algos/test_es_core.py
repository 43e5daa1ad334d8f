import pickle

import numpy as np
import pytest

from es_bench.algos.es_core import (
    OpenAIES,
    centered_ranks,
    noise_from_seed,
    noise_matrix,
    shape_fitness,
    zscore,
)
from es_bench.errors import ConfigError, NonFiniteReturnError


def sphere(x: np.ndarray) -> float:
    return float(np.sum((x - 1.5) ** 2))


def run(es: OpenAIES, generations: int, objective=sphere) -> None:
    for _ in range(generations):
        ask = es.ask()
        es.tell(ask, [objective(c) for c in es.candidates(ask)])


def make(**kw) -> OpenAIES:
    args = dict(sigma=0.1, learning_rate=0.05, population_size=20, seed=3, maximize=False)
    args.update(kw)
    return OpenAIES(np.zeros(10), **args)


@pytest.mark.parametrize("optimizer", ["adam", "sgd"])
@pytest.mark.parametrize("shaping", ["centered_rank", "zscore", "none"])
def test_minimises_sphere(optimizer, shaping):
    es = make(optimizer=optimizer, fitness_shaping=shaping, learning_rate=0.02)
    start = sphere(es.theta)  # 22.5
    run(es, 300)
    assert sphere(es.theta) < 1e-3 * start


def test_maximisation_is_explicit():
    # maximising -sphere and minimising sphere take identical steps
    a = make(maximize=False)
    b = make(maximize=True)
    run(a, 20)
    run(b, 20, objective=lambda x: -sphere(x))
    np.testing.assert_array_equal(a.theta, b.theta)
    # maximising sphere walks away from the optimum
    c = make(maximize=True)
    run(c, 50)
    assert sphere(c.theta) > sphere(np.zeros(10))


def test_same_seed_same_trajectory_and_different_seed_differs():
    a, b, c = make(seed=7), make(seed=7), make(seed=8)
    for es in (a, b, c):
        run(es, 15)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)


def test_state_dict_resumes_bit_for_bit():
    full = make(weight_decay=0.01)
    run(full, 30)
    half = make(weight_decay=0.01)
    run(half, 12)
    state = pickle.loads(pickle.dumps(half.state_dict()))
    resumed = OpenAIES.from_state_dict(state)
    run(resumed, 18)
    np.testing.assert_array_equal(full.theta, resumed.theta)
    assert full.fingerprint() == resumed.fingerprint()
    # and the seed stream continues too
    np.testing.assert_array_equal(full.ask().seeds, resumed.ask().seeds)


def test_load_state_dict_into_existing_optimizer():
    a = make()
    run(a, 5)
    b = make(seed=99, learning_rate=1.0)
    b.load_state_dict(a.state_dict())
    assert b.learning_rate == a.learning_rate and b.seed == a.seed
    run(a, 5)
    run(b, 5)
    np.testing.assert_array_equal(a.theta, b.theta)


def test_antithetic_pairs_and_noise_from_seeds():
    es = make(population_size=6)
    ask = es.ask()
    assert ask.seeds.shape == (3,)
    cands = es.candidates(ask)
    eps = noise_from_seed(int(ask.seeds[1]), es.num_params)
    np.testing.assert_array_equal(cands[2], es.theta + np.float32(0.1) * eps)
    np.testing.assert_array_equal(cands[3], es.theta + np.float32(-0.1) * eps)
    np.testing.assert_array_equal(cands[2] + cands[3], 2 * es.theta)


def test_worker_slice_equals_full_population():
    es = make(population_size=8)
    ask = es.ask()
    full = es.candidates(ask)
    replica = OpenAIES.from_state_dict(es.state_dict())  # no noise cache
    np.testing.assert_array_equal(replica.candidates(ask, [3, 4, 5]), full[3:6])


def test_replica_applying_same_tell_stays_identical():
    master = make()
    replica = OpenAIES.from_state_dict(master.state_dict())
    for _ in range(10):
        ask = master.ask()
        fit = [sphere(c) for c in master.candidates(ask)]
        master.tell(ask, fit)
        replica.tell(ask, fit)
    np.testing.assert_array_equal(master.theta, replica.theta)
    assert master.fingerprint() == replica.fingerprint()


@pytest.mark.parametrize("antithetic", [True, False])
def test_noise_built_elsewhere_gives_the_same_candidates_and_update(antithetic):
    # What the processes backend's workers do: build their rows, share them for the update.
    master, replica = make(antithetic=antithetic), make(antithetic=antithetic)
    for _ in range(3):
        ask, _ = master.ask(), replica.ask()
        eps = noise_matrix(ask.seeds, master.num_params)
        rows, _ = ask.noise_rows(np.arange(3, 7))
        np.testing.assert_array_equal(replica.candidates(ask, range(3, 7), eps=eps[rows]),
                                      master.candidates(ask)[3:7])
        fit = [sphere(c) for c in master.candidates(ask)]
        master.tell(ask, fit)
        replica.tell(ask, fit, noise=eps)
        assert replica.fingerprint() == master.fingerprint()
    with pytest.raises(ConfigError, match="invalid noise"):
        replica.tell(ask, fit, noise=eps[:-1])
    with pytest.raises(ConfigError, match="invalid eps"):
        replica.candidates(ask, [0, 1], eps=eps[:1])


def test_without_antithetic_odd_population_allowed():
    es = make(antithetic=False, population_size=7)
    ask = es.ask()
    assert ask.seeds.shape == (7,)
    es.tell(ask, np.arange(7.0))


def test_equal_fitness_gives_no_step():
    es = make()
    before = es.theta.copy()
    ask = es.ask()
    stats = es.tell(ask, np.ones(20))
    np.testing.assert_array_equal(es.theta, before)
    assert stats.grad_norm == 0.0


def test_centered_ranks_and_ties():
    np.testing.assert_allclose(centered_ranks(np.array([10.0, -1.0, 3.0])), [0.5, -0.5, 0.0])
    r = centered_ranks(np.array([1.0, 1.0, 2.0, 0.0]))
    np.testing.assert_allclose(r, [0.0, 0.0, 0.5, -0.5])  # ties share rank 1.5 of 0..3
    assert centered_ranks(np.array([5.0, 5.0])).tolist() == [0.0, 0.0]
    z = zscore(np.array([1.0, 2.0, 3.0]))
    assert abs(z.mean()) < 1e-12 and abs(z.std() - 1) < 1e-12
    assert zscore(np.ones(4)).tolist() == [0.0] * 4
    np.testing.assert_array_equal(shape_fitness(np.array([3.0, 1.0]), "none"), [3.0, 1.0])


def test_weight_decay_shrinks_parameters():
    es = OpenAIES(np.ones(5), sigma=0.1, learning_rate=0.1, population_size=4, weight_decay=1.0,
                  seed=0, optimizer="sgd", momentum=0.0)
    ask = es.ask()
    es.tell(ask, np.zeros(4))  # flat fitness: only the decay acts
    np.testing.assert_allclose(es.theta, np.ones(5) * (1 - 0.1), rtol=1e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sigma": 0.0}, "invalid sigma: got 0.0"),
        ({"sigma": -1.0}, "invalid sigma"),
        ({"sigma": float("nan")}, "invalid sigma"),
        ({"population_size": 5}, "antithetic sampling needs an even population"),
        ({"population_size": 1, "antithetic": False}, "invalid population_size"),
        ({"learning_rate": -0.1}, "invalid learning_rate"),
        ({"fitness_shaping": "rank"}, "invalid fitness_shaping"),
        ({"optimizer": "rmsprop"}, "invalid optimizer"),
        ({"momentum": 1.0}, "invalid momentum"),
        ({"weight_decay": -1}, "invalid weight_decay"),
        ({"seed": -3}, "invalid seed"),
    ],
)
def test_bad_hyperparameters_raise_one_line_config_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match) as info:
        make(**kwargs)
    assert "\n" not in str(info.value)


def test_bad_inputs():
    with pytest.raises(ConfigError, match="invalid x0"):
        OpenAIES(np.zeros((2, 2)), sigma=0.1, learning_rate=0.1, population_size=4)
    with pytest.raises(ConfigError, match="invalid x0"):
        OpenAIES(np.array([np.nan]), sigma=0.1, learning_rate=0.1, population_size=4)
    es = make()
    ask = es.ask()
    with pytest.raises(ConfigError, match="one value per candidate"):
        es.tell(ask, [1.0, 2.0])
    with pytest.raises(ConfigError, match="state for 3 parameters"):
        es.load_state_dict(OpenAIES(np.zeros(3), sigma=1, learning_rate=1, population_size=2).state_dict())


def test_non_finite_fitness_is_refused_and_names_candidate():
    es = make()
    before = es.theta.copy()
    ask = es.ask()
    fit = np.zeros(20)
    fit[13] = np.inf
    with pytest.raises(NonFiniteReturnError, match="candidate 13"):
        es.tell(ask, fit)
    np.testing.assert_array_equal(es.theta, before)


@pytest.mark.parametrize("antithetic", [True, False])
def test_a_replica_reuses_its_slice_noise_in_the_update(antithetic, monkeypatch):
    # What a Ray actor does: build its slice's candidates, then apply the master's update.
    from es_bench.algos import es_core

    master, replica = make(antithetic=antithetic), make(antithetic=antithetic)
    built = []
    real = es_core.noise_from_seed
    monkeypatch.setattr(es_core, "noise_from_seed", lambda s, n, d: built.append(s) or real(s, n, d))
    for _ in range(3):
        ask, _ = master.ask(), replica.ask()
        np.testing.assert_array_equal(replica.candidates(ask, range(4, 12)), master.candidates(ask)[4:12])
        built.clear()
        fit = [sphere(c) for c in master.candidates(ask)]
        master.tell(ask, fit)
        replica.tell(ask, fit)
        assert replica.fingerprint() == master.fingerprint()
        assert len(built) == replica.num_noise - (4 if antithetic else 8)  # only the other rows


def test_slice_candidates_write_each_owned_noise_row_once():
    es = make(population_size=10)
    ask = es.ask()
    shared = np.full((5, es.num_params), np.nan, dtype=np.float32)
    parts = [es.slice_candidates(ask, np.arange(a, b), shared) for a, b in ((0, 4), (4, 7), (7, 10))]
    np.testing.assert_array_equal(np.concatenate(parts), es.candidates(ask))
    np.testing.assert_array_equal(shared, es.noise(ask))


def test_pickles_without_the_noise_caches():
    es = make(population_size=20)
    ask = es.ask()
    es.candidates(ask)
    assert es._cache is not None
    copy = pickle.loads(pickle.dumps(es))
    assert copy._cache is None and copy._partial is None
    assert copy.fingerprint() == es.fingerprint()
    np.testing.assert_array_equal(copy.candidates(ask), es.candidates(ask))
    old = dict(es.__dict__)  # as pickled by es_bench 0.1.0: with a cache, without _partial
    del old["_partial"]
    legacy = OpenAIES.__new__(OpenAIES)
    legacy.__setstate__(old)
    assert legacy._cache is None and legacy._partial is None
