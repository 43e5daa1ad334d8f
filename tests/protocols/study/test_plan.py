"""Expansion of protocols into runs: counts, stable ids, grids, pretraining, order."""

from __future__ import annotations

from support.protocol_helpers import BASE, ES_BASE, write

from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import (
    apply_grid_point,
    execution_order,
    expand,
    grid_path,
    protocol_hash,
    resolve_thresholds,
)

GRID3x2 = BASE.replace(
    "grid: {learning_rate: [3.0e-4, 1.0e-3]}",
    "grid: {learning_rate: [1.0e-4, 3.0e-4, 1.0e-3], policy_kwargs.net_arch: [[8], [16, 16]]}",
)


def _runs(tmp_path, text, **kw):
    loaded = load_protocol(write(tmp_path, text))
    return loaded.protocol, expand(loaded.protocol, resolve_thresholds(loaded.protocol), **kw)


def test_counts_entries_x_grid_x_seeds(tmp_path):
    _, runs = _runs(tmp_path, BASE)
    assert len(runs) == (1 + 2) * 2
    assert sum(r.entry == "ppo" for r in runs) == 4
    assert {r.grid_index for r in runs if r.entry == "ppo"} == {0, 1}


def test_cartesian_grid(tmp_path):
    _, runs = _runs(tmp_path, GRID3x2)
    ppo = [r for r in runs if r.entry == "ppo"]
    assert len(ppo) == 3 * 2 * 2
    assert len({r.grid_index for r in ppo}) == 6
    first = ppo[0]
    assert first.grid_point == {"learning_rate": 1e-4, "policy_kwargs.net_arch": [8]}
    assert first.hyperparams["learning_rate"] == 1e-4
    assert first.policy_kwargs["net_arch"] == [8]
    assert first.label == "ppo[learning_rate=0.0001,policy_kwargs.net_arch=[8]] seed=0"


def test_ids_are_stable_and_distinct(tmp_path):
    _, a = _runs(tmp_path, BASE)
    _, b = _runs(tmp_path, BASE)
    assert [r.run_id for r in a] == [r.run_id for r in b]
    assert len({r.run_id for r in a}) == len(a)


def test_ids_ignore_executor_and_labels_but_not_hyperparams(tmp_path):
    _, base = _runs(tmp_path, BASE)
    _, jobs = _runs(tmp_path, BASE.replace("executor: {jobs: 1}", "executor: {jobs: 2}"))
    assert [r.run_id for r in base] == [r.run_id for r in jobs]
    _, lr = _runs(tmp_path, BASE.replace("learning_starts: 100", "learning_starts: 101"))
    changed = {r.run_id for r in lr} ^ {r.run_id for r in base}
    assert len(changed) == 4  # the two dqn runs, old and new ids


def test_thresholds_resolved(tmp_path):
    _, runs = _runs(tmp_path, BASE)
    assert runs[0].thresholds == ((0.05, 44.0), (0.25, 140.0))


def test_entry_budget_override(tmp_path):
    text = BASE.replace("    algo: DQN\n", "    algo: DQN\n    budget: {seconds: 5}\n")
    _, runs = _runs(tmp_path, text)
    dqn = next(r for r in runs if r.entry == "dqn")
    ppo = next(r for r in runs if r.entry == "ppo")
    assert (dqn.budget_timesteps, dqn.budget_seconds) == (None, 5.0)
    assert (ppo.budget_timesteps, ppo.budget_seconds) == (600, None)


def test_pretrain_resolved_from_source(tmp_path):
    text = ES_BASE.replace(
        "pretrain: {from: es, timesteps: 1000}",
        "pretrain: {from: es, timesteps: 1000, hyperparams: {sigma: 0.1}}",
    )
    _, runs = _runs(tmp_path, text)
    es_dqn = next(r for r in runs if r.entry == "es_dqn")
    pre = es_dqn.pretrain
    assert pre is not None and pre.source == "es" and pre.algo == "ESAlgo"
    assert pre.hyperparams["sigma"] == 0.1 and pre.hyperparams["population_size"] == 4
    assert pre.policy_kwargs == {"net_arch": [16]}
    assert (pre.timesteps, pre.counts_toward_budget, pre.fine_tune_defaults) == (1000, True, True)


def test_grid_over_pretrain_budget(tmp_path):
    text = ES_BASE.replace(
        "    hyperparams: {buffer_size: 1000}\n",
        "    hyperparams: {buffer_size: 1000}\n    grid: {pretrain.timesteps: [500, 1500]}\n",
    )
    _, runs = _runs(tmp_path, text)
    assert [r.pretrain.timesteps for r in runs if r.entry == "es_dqn"] == [500, 1500]


def test_grid_paths():
    assert grid_path("sigma") == ("hyperparams", "sigma")
    assert grid_path("policy_kwargs.net_arch") == ("policy_kwargs", "net_arch")
    assert grid_path("n_envs") == ("n_envs",)
    entry = {"hyperparams": {"a": 1}, "pretrain": None, "grid": {"x": [1]}}
    out = apply_grid_point(entry, {"a": 2, "env_kwargs.k": 3})
    assert out == {"hyperparams": {"a": 2}, "pretrain": None, "env_kwargs": {"k": 3}}
    assert entry["hyperparams"]["a"] == 1  # not mutated


def test_execution_order_is_seed_major(tmp_path):
    _, runs = _runs(tmp_path, BASE)
    order = execution_order(runs)
    assert [r.seed for r in order] == [0, 0, 0, 1, 1, 1]
    assert [r.entry for r in order[:3]] == ["dqn", "ppo", "ppo"]


def test_protocol_hash_ignores_executor_only(tmp_path):
    p1 = load_protocol(write(tmp_path, BASE)).protocol
    p2 = load_protocol(write(tmp_path, BASE.replace("jobs: 1", "jobs: 2"))).protocol
    p3 = load_protocol(write(tmp_path, BASE.replace("seeds: [0, 1]", "seeds: [0, 2]"))).protocol
    t = resolve_thresholds(p1)
    assert protocol_hash(p1, t) == protocol_hash(p2, t)
    assert protocol_hash(p1, t) != protocol_hash(p3, t)


def test_seed_count_shorthand(tmp_path):
    protocol, runs = _runs(tmp_path, BASE.replace("seeds: [0, 1]", "seeds: 3"))
    assert protocol.seeds == [0, 1, 2]
    assert len(runs) == 9
