"""fANOVA importance of grid and search keys, from a synthetic store with a known structure."""

from __future__ import annotations

import sqlite3

import pytest
from support.synthetic_store import BUDGET_STEPS, build_configurations

from es_bench.errors import ConfigError
from es_bench.protocols.results.importance import importance, importance_text

LRS = (1.0e-4, 3.0e-4, 1.0e-3)
STEPS = (1, 2, 4)
SEARCH = {
    "trials": 6,
    "censored_penalty": 3.0,
    "params": {
        "learning_rate": {"low": 1.0e-4, "high": 1.0e-2, "log": True, "step": None, "choices": None},
        "batch_size": {"low": None, "high": None, "log": False, "step": None, "choices": [32, 64, 128]},
    },
}
ALGORITHMS = {
    "dqn": {"algo": "DQN", "grid": {"learning_rate": [*LRS], "gradient_steps": [*STEPS]}, "search": None},
    "es": {"algo": "ESAlgo", "grid": {"sigma": [0.01, 0.1], "learning_rate": [0.01, 0.02]}, "search": None},
    "tuned": {"algo": "DQN", "grid": {}, "search": SEARCH},
    "ppo": {"algo": "PPO", "grid": {}, "search": None},
}


def _runs():
    runs = []
    # dqn: the learning rate drives the steps to threshold (10,000 per level), gradient steps barely
    # (100 per level); seeds 0 and 1 sit 5 steps either side, so a point's median is its base.
    for r, lr in enumerate(LRS):
        for g, gs in enumerate(STEPS):
            base = 1000 + 10_000 * r + 100 * g
            for seed, noise in ((0, -5), (1, 5)):
                point = {"learning_rate": lr, "gradient_steps": gs}
                runs.append(("dqn", "DQN", 3 * r + g, point, seed, 10.0, base + noise, {}))
    # es: never reaches the threshold; sigma drives the final return
    for i, (sigma, lr) in enumerate(((0.01, 0.01), (0.01, 0.02), (0.1, 0.01), (0.1, 0.02))):
        final = (1.0 if sigma == 0.01 else 4.0) + lr
        for seed in (0, 1):
            runs.append(("es", "ESAlgo", i, {"sigma": sigma, "learning_rate": lr}, seed, final, None, {}))
    # tuned: a search whose batch size drives the steps; one trial has a censored seed
    trials = [(3e-4, 32), (2e-3, 32), (5e-3, 64), (1e-4, 64), (8e-4, 128), (4e-3, 128)]
    for n, (lr, batch) in enumerate(trials):
        for seed in (0, 1):
            steps = 2000 * (1 + [32, 64, 128].index(batch))
            if n == 5 and seed == 1:
                steps = None
            trial = {"trial": {"number": n, "search": "abc"}}
            point = {"learning_rate": lr, "batch_size": batch}
            runs.append(("tuned", "DQN", n, point, seed, 5.0, steps, trial))
    runs.append(("ppo", "PPO", 0, {}, 0, 3.0, 500, {}))
    return runs


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory):
    return build_configurations(tmp_path_factory.mktemp("imp") / "run", ALGORITHMS, _runs())


def test_the_driving_grid_key_ranks_first(store_dir):
    report = importance(store_dir, entry="dqn")
    (dqn,) = report.entries
    assert dqn.source == "grid" and len(dqn.configurations) == 9
    assert [k for k, _ in dqn.importances] == ["learning_rate", "gradient_steps"]
    assert dqn.importances[0][1] > 0.9
    assert sum(v for _, v in dqn.importances) == pytest.approx(1.0)
    assert dqn.spread() == (1000.0, 11_100.0, 21_200.0)


def test_the_ranking_is_reproducible(store_dir):
    assert importance(store_dir, entry="dqn").entries == importance(store_dir, entry="dqn").entries


def test_final_return_and_a_flat_objective(store_dir):
    (es,) = importance(store_dir, entry="es", objective="final_return").entries
    assert es.importances[0][0] == "sigma" and es.importances[0][1] > 0.8  # 4 points: a coarser forest
    assert es.spread() == (1.01, pytest.approx(2.515), 4.02)
    # every es run is censored: one objective value (twice the budget), nothing to rank
    (flat,) = importance(store_dir, entry="es").entries
    assert {c.value for c in flat.configurations} == {2.0 * BUDGET_STEPS}
    assert flat.importances == [("learning_rate", 0.0), ("sigma", 0.0)]  # ties: by name
    assert all(c.censored == 2 for c in flat.configurations)


def test_a_search_is_ranked_on_its_own_space_and_penalty(store_dir):
    (tuned,) = importance(store_dir, entry="tuned").entries
    assert tuned.source == "search" and len(tuned.configurations) == 6
    assert tuned.importances[0][0] == "batch_size"
    assert tuned.censored_penalty == 3.0
    # trial 5: 6,000 steps and a censored seed counted as 4 x 10,000 steps: median 23,000
    assert [c.value for c in tuned.configurations] == [2000.0, 2000.0, 4000.0, 4000.0, 6000.0, 23_000.0]
    assert [c.censored for c in tuned.configurations] == [0, 0, 0, 0, 0, 1]


def test_the_table(store_dir):
    text = importance_text(importance(store_dir))
    lines = text.splitlines()
    assert lines[0] == f"configurations ({store_dir}): hyperparameter importance by fANOVA (Optuna, seed 0)"
    assert lines[1].startswith("objective: env steps to the 25% threshold, median over each configuration")
    assert "counts as 2x or 4x the steps it trained (lower is better)" in lines[1]
    assert "dqn (DQN): 9 grid points, 2 seeds each" in lines
    assert "tuned (DQN): 6 search trials, 2 seeds each" in lines
    i = lines.index("dqn (DQN): 9 grid points, 2 seeds each")
    assert lines[i + 1].split() == ["parameter", "importance"]
    assert lines[i + 3].split()[0] == "learning_rate" and lines[i + 4].split()[0] == "gradient_steps"
    assert "(every configuration has the same objective: nothing to rank)" in lines
    spread = lines[lines.index("objective across configurations (the per-configuration medians):") + 3 :]
    assert spread[0].split() == ["dqn", "9", "1,000", "11,100", "21,200", "21.2x", "0/9"]
    assert spread[1].split() == ["es", "4", "20,000", "20,000", "20,000", "1x", "4/4"]
    assert spread[2].split() == ["tuned", "6", "2,000", "4,000", "23,000", "11.5x", "1/6"]
    assert lines[-1] == "not ranked: ppo (it has no grid or search, so one configuration)"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"entry": "ppo"}, "--entry ppo: ppo has no grid or search, so one configuration; nothing to rank"),
        ({"entry": "sac"}, "--entry 'sac': "),
        ({"fraction": 0.5}, "--fraction 0.5: "),
        ({"objective": "auc"}, "--objective 'auc': use one of steps_to_threshold, final_return"),
    ],
)
def test_one_line_errors(store_dir, kwargs, message):
    with pytest.raises(ConfigError) as info:
        importance(store_dir, **kwargs)
    assert str(info.value).startswith(message) and "\n" not in str(info.value)


def test_fewer_than_two_configurations(tmp_path):
    runs = [("dqn", "DQN", 0, {"learning_rate": 1e-3}, 0, 1.0, 100, {})]
    store_dir = build_configurations(tmp_path / "run", {"dqn": ALGORITHMS["dqn"]}, runs)
    with pytest.raises(ConfigError, match="dqn has 1 finished configuration"):
        importance(store_dir, entry="dqn")
    with pytest.raises(ConfigError, match="no entry to rank"):
        importance(store_dir)


def test_the_store_is_read_only(store_dir):
    db = store_dir / "store.sqlite"
    before = db.read_bytes()
    importance(store_dir)
    assert db.read_bytes() == before
    con = sqlite3.connect(db)
    try:
        assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == len(_runs())
    finally:
        con.close()
