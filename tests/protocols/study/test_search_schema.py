"""The ``search:`` section of an entry: one-line errors, what validate shows, trial runs and ids."""

from __future__ import annotations

import pytest
from support.protocol_helpers import BASE, ES_BASE, write

from es_bench.cli import main
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import (
    count_runs,
    expand,
    protocol_hash,
    resolve_thresholds,
    search_hash,
    trial_runs,
)

SEARCH = """\
    search:
      trials: 4
      seed: 3
      params:
        learning_rate: {low: 1.0e-4, high: 1.0e-2, log: true}
        hyperparams.batch_size: {choices: [32, 64]}
        gradient_steps: {low: 1, high: 4}
"""


def _with_search(search: str = SEARCH, base: str = BASE) -> str:
    """BASE with a search on the dqn entry (inserted after its policy_kwargs line)."""
    anchor = "    policy_kwargs: {net_arch: [16], activation_fn: Tanh}\n"
    assert anchor in base
    return base.replace(anchor, anchor + search, 1)


def _sub(old: str, new: str, text: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


S = _with_search()
BAD = [
    (
        "low-not-below-high",
        _sub("{low: 1, high: 4}", "{low: 4, high: 4}", S),
        ":19: algorithms.dqn.search.params.gradient_steps: low must be below high, got low 4 and high 4",
    ),
    (
        "log-with-zero-low",
        _sub("low: 1.0e-4, high: 1.0e-2, log: true", "low: 0.0, high: 1.0e-2, log: true", S),
        ":17: algorithms.dqn.search.params.learning_rate: log: true needs low > 0, got low 0.0",
    ),
    (
        "empty-choices",
        _sub("{choices: [32, 64]}", "{choices: []}", S),
        ":18: algorithms.dqn.search.params.hyperparams.batch_size: choices is empty",
    ),
    (
        "choices-and-range",
        _sub("{choices: [32, 64]}", "{choices: [32, 64], low: 1}", S),
        "params.hyperparams.batch_size: give choices or a range (low, high), not both; remove low",
    ),
    (
        "no-range",
        _sub("{low: 1, high: 4}", "{high: 4}", S),
        "params.gradient_steps: give a range {low: L, high: H}",
    ),
    (
        "log-and-step",
        _sub("log: true}", "log: true, step: 1.0e-4}", S),
        "params.learning_rate: give log: true or step, not both",
    ),
    (
        "list-choice",
        _sub("{choices: [32, 64]}", "{choices: [[32], [64]]}", S),
        "choice [32] is not a plain value",
    ),
    (
        "unknown-hyperparameter",
        _sub("gradient_steps: {low", "gradient_stepz: {low", S),
        ":19: algorithms.dqn.search.params.gradient_stepz: unknown hyperparameter of DQN; "
        "did you mean 'gradient_steps'?",
    ),
    (
        "unknown-search-key",
        _sub("      seed: 3\n", "      sed: 3\n", S),
        "algorithms.dqn.search.sed: unknown key 'sed'; did you mean 'seed'?",
    ),
    (
        "whole-section",
        _sub("gradient_steps: {low", "policy_kwargs: {low", S),
        "params.policy_kwargs: search keys name one value, e.g. policy_kwargs.<name>",
    ),
    (
        "same-value-twice",
        _sub("gradient_steps: {low", "hyperparams.learning_rate: {low", S),
        "params.hyperparams.learning_rate: 'hyperparams.learning_rate' names the same value as "
        "'learning_rate'; keep one of them",
    ),
    (
        "key-also-in-grid",
        _with_search(SEARCH + "    grid: {gradient_steps: [1, 2]}\n"),
        "algorithms.dqn: key 'gradient_steps' is in both grid and search.params",
    ),
    (
        "grid-and-search",
        _with_search(SEARCH + "    grid: {tau: [0.5, 1.0]}\n"),
        "algorithms.dqn: give grid: or search:, not both",
    ),
    (
        "median-pruner",
        _sub("      seed: 3\n", "      seed: 3\n      pruner: median\n", S),
        "algorithms.dqn.search.pruner: pruner 'median' is not supported: a run is never stopped midway",
    ),
    (
        "unknown-sampler",
        _sub("      seed: 3\n", "      seed: 3\n      sampler: cmaes\n", S),
        "algorithms.dqn.search.sampler: expected one of 'tpe' or 'random', got 'cmaes'",
    ),
    (
        "startup-trials-without-tpe",
        _sub("      seed: 3\n", "      seed: 3\n      sampler: random\n      startup_trials: 2\n", S),
        "algorithms.dqn.search: startup_trials is the random warm-up of sampler: tpe",
    ),
    (
        "fraction-not-a-threshold",
        _sub("      seed: 3\n", "      seed: 3\n      fraction: 0.5\n", S),
        "algorithms.dqn.search.fraction: fraction 0.5 is not one of the protocol's threshold fractions "
        "(0.05, 0.25)",
    ),
    (
        "fraction-with-final-return",
        _sub("      seed: 3\n", "      seed: 3\n      objective: final_return\n      fraction: 0.25\n", S),
        "algorithms.dqn.search: fraction belongs to objective: steps_to_threshold, not final_return",
    ),
    (
        "no-trials",
        _sub("      trials: 4\n", "", S),
        "algorithms.dqn.search.trials: required key 'trials' is missing",
    ),
    (
        "trials-over-the-cap",
        _sub("trials: 4", "trials: 10001", S),
        "algorithms.dqn.search.trials: must be <= 10000, got 10001",
    ),
    (
        "trial-runs-over-the-cap",
        _sub("trials: 4", "trials: 6000", S),
        "algorithms.dqn.search.trials: the protocol expands to 12,004 runs (dqn 12,000, ppo 4",
    ),
    (
        "repeated-search-seed",
        _sub("      seed: 3\n", "      seed: 3\n      seeds: [1, 1]\n", S),
        "algorithms.dqn.search.seeds: seeds must be distinct, got [1, 1]",
    ),
    (
        "no-params",
        _sub(SEARCH[SEARCH.index("      params:") :], "      params: {}\n", S),
        "algorithms.dqn.search.params: ",
    ),
]


@pytest.mark.parametrize(("case", "text", "expected"), BAD, ids=[b[0] for b in BAD])
def test_bad_search(tmp_path, capsys, case, text, expected):
    path = write(tmp_path, text)
    code = main(["validate", str(path)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "\n" not in err and "Traceback" not in err, err
    assert err.startswith(f"es-bench: error: {path}"), err
    assert expected in err, err


def test_validate_shows_the_search_space(tmp_path, capsys):
    path = write(tmp_path, _with_search())
    assert main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"{path}: ok: tiny, env CartPole-v1, 4 runs and 8 search trial runs" in out
    assert "  dqn: DQN, a search; " in out
    lines = out.splitlines()
    start = lines.index(
        "    search: 4 trial(s) x 2 seed(s) (tpe sampler, seed 3, 10 random startup trial(s)); minimise env "
        "steps to the 5% threshold (median over seeds; a run that never reaches it counts as 2x the "
        "steps it trained)"
    )
    assert lines[start + 1 : start + 4] == [
        "      learning_rate in [0.0001, 0.01] (floats, log)",
        "      hyperparams.batch_size in {32, 64}",
        "      gradient_steps in [1, 4] (integers)",
    ]


def test_a_trial_is_its_entry_with_the_values_applied_like_a_grid_point(tmp_path):
    """A trial's runs have the configuration of the grid point with the same values, plus the trial."""
    searched = load_protocol(write(tmp_path, _with_search(), "s.yaml"), build=False).protocol
    grid = "    grid: {learning_rate: [0.003], hyperparams.batch_size: [64], gradient_steps: [2]}\n"
    gridded = load_protocol(write(tmp_path, _with_search(grid), "g.yaml"), build=False).protocol
    thresholds = resolve_thresholds(searched)
    point = {"learning_rate": 0.003, "hyperparams.batch_size": 64, "gradient_steps": 2}
    trial = trial_runs(searched, "dqn", 5, point, thresholds)
    points = [s for s in expand(gridded, thresholds) if s.entry == "dqn"]
    assert [s.seed for s in trial] == [0, 1]
    for t, g in zip(trial, points, strict=True):
        config = t.config()
        assert config.pop("trial") == {"number": 5, "search": search_hash(searched.algorithms["dqn"])}
        assert config == g.config()
        assert t.hyperparams["learning_rate"] == 0.003 and t.hyperparams["batch_size"] == 64
        assert (t.grid_index, t.grid_point) == (5, point)
        assert t.run_id != g.run_id
    label = "dqn[trial=5,learning_rate=0.003,hyperparams.batch_size=64,gradient_steps=2] seed=0"
    assert trial[0].label == label
    assert {s.entry for s in expand(searched, thresholds)} == {"ppo"}  # the search's runs are its trials
    assert count_runs(searched) == {"dqn": 8, "ppo": 4}


def test_the_search_hash_leaves_out_the_trial_count_only(tmp_path):
    def entry(search: str):
        return load_protocol(write(tmp_path, _with_search(search)), build=False).protocol.algorithms["dqn"]

    base = entry(SEARCH)
    assert search_hash(entry(SEARCH.replace("trials: 4", "trials: 9"))) == search_hash(base)
    assert search_hash(entry(SEARCH.replace("seed: 3", "seed: 4"))) != search_hash(base)
    assert search_hash(entry(SEARCH.replace("high: 4", "high: 5"))) != search_hash(base)


@pytest.mark.parametrize(
    ("text", "expected_hash", "expected_ids"),
    [
        (
            BASE,
            "f452e097dd815e49828652f284aced06c1ed94dacf5c2173f38c33fd773c72bb",
            ["1873569694c4", "982af45d6665", "d68eff9140b0", "a45af2805dad", "c032ecbf68ac", "13487ec4b574"],
        ),
        (
            ES_BASE,
            "90365040b0baf264600ad8ea17d8409adf0117a2141ad01471a5948513977615",
            ["d2421ab587e8", "58153ce05ed4", "be3a3dd9369c"],
        ),
    ],
    ids=["base", "es-base"],
)
def test_protocols_without_a_search_keep_their_ids(tmp_path, text, expected_hash, expected_ids):
    """Pinned from es_bench before searches existed: no key of a protocol without one changed."""
    p = load_protocol(write(tmp_path, text), build=False).protocol
    thresholds = resolve_thresholds(p)
    assert protocol_hash(p, thresholds) == expected_hash
    assert [s.run_id for s in expand(p, thresholds)] == expected_ids
