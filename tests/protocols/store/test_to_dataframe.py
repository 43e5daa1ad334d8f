"""``Store.to_dataframe`` and the tables behind it: one row per evaluation, or per run."""

from __future__ import annotations

import math
import sys

import pytest
from support import synthetic_store

from es_bench.errors import ConfigError, MissingDependencyError
from es_bench.protocols.store import CurvePoint, RunRecord, Store
from es_bench.protocols.store.tables import eval_table, run_table

HEAD = [
    "run_id",
    "label",
    "entry",
    "algo",
    "env_id",
    "seed",
    "grid_index",
    "grid.sigma",
    "pretrain_from",
    "status",
    "attempts",
]
EVAL = [
    "eval_index",
    "phase",
    "timesteps",
    "seconds",
    "cpu_seconds",
    "wall_seconds",
    "return_mean",
    "return_std",
    "n_episodes",
    "length_mean",
    "returns",
]
FINAL = [
    "final_return_mean",
    "final_return_std",
    "timesteps",
    "seconds",
    "cpu_seconds",
    "wall_seconds",
    "pretrain_timesteps",
    "pretrain_seconds",
    "auc_steps",
    "auc_seconds",
    "n_evals",
    "stop_reason",
    "cpu_wall_ratio",
    "load_average",
]
THRESHOLDS = [
    f"{c}_{f}"
    for f in ("0.25", "0.5")
    for c in ("threshold", "reached", "steps_to", "seconds_to", "cpu_seconds_to")
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return synthetic_store.build(tmp_path_factory.mktemp("synthetic"))


def _row(rows, label, grid_index=0, **match):
    found = [
        r
        for r in rows
        if r["label"] == label and r["grid_index"] == grid_index and all(r[k] == v for k, v in match.items())
    ]
    assert len(found) == 1, found
    return found[0]


def test_one_row_per_evaluation_with_the_runs_identity(run_dir):
    with Store(run_dir, readonly=True) as store:
        table = eval_table(store)
    assert list(table.columns) == HEAD + EVAL
    assert len(table.rows) == 16 * 11  # the failed run recorded no evaluation
    row = _row(table.rows, "es seed=0", grid_index=1, eval_index=3)  # es[sigma=0.1], slope 0
    assert row["grid.sigma"] == 0.1 and row["algo"] == "ESAlgo" and row["env_id"] == "FlappyBird-v0"
    assert row["status"] == "finished" and row["attempts"] == 1 and row["pretrain_from"] is None
    row = _row(table.rows, "es_dqn seed=1", eval_index=1)  # slope 10, pretrained for 20 s
    assert row == {
        **row,
        "grid.sigma": None,
        "pretrain_from": "es",
        "phase": "pretrain",
        "timesteps": 10_000,
        "seconds": 10.0,
        "cpu_seconds": 20.0,
        "wall_seconds": 15.0,
        "return_mean": 1.0,
        "return_std": 0.5,
        "n_episodes": 10,
        "length_mean": 50.0,
        "returns": [0.5, 1.5],
    }
    assert _row(table.rows, "es_dqn seed=1", eval_index=2)["phase"] == "train"


def test_one_row_per_run_with_final_metrics_and_crossings(run_dir):
    with Store(run_dir, readonly=True) as store:
        table = run_table(store)
    assert list(table.columns) == [*HEAD, *FINAL, "error", *THRESHOLDS]
    assert [r["label"] for r in table.rows][-1] == "dqn seed=4"
    assert len(table.rows) == 17
    es_dqn = _row(table.rows, "es_dqn seed=0")  # slope 9: 5 reached at t = 60, 10 never
    assert {k: es_dqn[k] for k in ("final_return_mean", "timesteps", "pretrain_timesteps", "n_evals")} == {
        "final_return_mean": 9.0,
        "timesteps": 100_000,
        "pretrain_timesteps": 20_000,
        "n_evals": 11,
    }
    assert [es_dqn[c] for c in THRESHOLDS] == [5.0, True, 60_000, 60.0, 120.0, 10.0, False, None, None, None]
    failed = _row(table.rows, "dqn seed=4")
    assert failed["status"] == "failed" and failed["error"] == "RuntimeError: boom"
    assert all(failed[c] is None for c in FINAL)
    assert [failed[c] for c in THRESHOLDS] == [5.0, None, None, None, None, 10.0, None, None, None, None]


def test_dataframe_per_evaluation_and_per_run(run_dir):
    with Store(run_dir, readonly=True) as store:
        evals = store.to_dataframe()
        runs = store.to_dataframe(per="run")
    assert list(evals.columns) == HEAD + EVAL and evals.shape == (176, len(HEAD + EVAL))
    assert list(runs.columns) == [*HEAD, *FINAL, "error", *THRESHOLDS] and len(runs) == 17
    finals = evals.groupby("run_id")["return_mean"].last()
    by_run = runs.set_index("run_id")["final_return_mean"].dropna()
    assert finals.sort_index().tolist() == by_run.sort_index().tolist()
    es = runs[(runs["entry"] == "es") & (runs["grid.sigma"] == 0.01)]
    assert es["seconds_to_0.5"].tolist() == [100.0, 50.0, 40.0, 30.0]
    assert math.isnan(runs.loc[runs["label"] == "dqn seed=0", "seconds_to_0.5"].item())


def test_unfinished_runs_are_in_the_tables(tmp_path):
    run_dir = synthetic_store.build(tmp_path / "d")
    with Store(run_dir) as store:
        pending = RunRecord("pending-1", "dqn seed=9", "dqn", "DQN", 9, 0, {}, None, {"seed": 9})
        running = RunRecord("running-1", "dqn seed=8", "dqn", "DQN", 8, 0, {}, None, {"seed": 8})
        store.register_runs([pending, running])
        attempt = store.claim_run("running-1", None)
        store.add_eval(
            "running-1",
            attempt,
            CurvePoint("running-1", 0, "train", 0, 0.0, 0.0, 0.0, -1.0, 0.0, 2, 7.0, (-1.0, -1.0)),
        )
    with Store(run_dir, readonly=True) as store:
        evals, runs = eval_table(store), run_table(store)
    assert [r["eval_index"] for r in evals.rows if r["run_id"] == "running-1"] == [0]
    assert not [r for r in evals.rows if r["run_id"] == "pending-1"]
    states = {
        r["run_id"]: (r["status"], r["attempts"], r["final_return_mean"], r["reached_0.25"])
        for r in runs.rows
        if r["run_id"] in ("pending-1", "running-1")
    }
    assert states == {"pending-1": ("pending", 0, None, None), "running-1": ("running", 1, None, None)}


def test_bad_per_is_one_line(run_dir):
    with Store(run_dir, readonly=True) as store, pytest.raises(ConfigError) as err:
        store.to_dataframe(per="runs")
    assert str(err.value) == (
        "invalid per: got 'runs'; use 'eval' (one row per evaluation) or 'run' (one row per run)"
    )


def test_without_pandas_the_error_names_the_install(run_dir, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # `import pandas` raises ImportError
    with Store(run_dir, readonly=True) as store, pytest.raises(MissingDependencyError) as err:
        store.to_dataframe()
    assert "pip install pandas" in str(err.value) and "\n" not in str(err.value)
