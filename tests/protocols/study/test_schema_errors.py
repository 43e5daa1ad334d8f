"""Bad protocol files: one line naming the file, the field path and the fix; exit code 2."""

from __future__ import annotations

import pytest
from support.protocol_helpers import BASE, ES_BASE, write

from es_bench.cli import main
from es_bench.protocols.study.loader import ProtocolError, load_protocol


def _sub(old: str, new: str, base: str = BASE) -> str:
    assert old in base, old
    return base.replace(old, new, 1)


# (id, protocol text, expected substring of the message after "<file>")
BAD = [
    ("malformed-yaml", "name: tiny\nenv: {id: CartPole-v1\nseeds: [0]\n", ":3: malformed YAML"),
    ("duplicate-key", BASE + "seeds: [3]\n", ":18: key 'seeds' is given twice"),
    ("not-a-mapping", "- a\n- b\n", ":1: a protocol is a mapping"),
    ("empty-file", "", "got an empty file"),
    (
        "unknown-top-key",
        _sub("budget: {", "budgett: {"),
        ":4: budgett: unknown key 'budgett'; did you mean 'budget'?",
    ),
    (
        "top-level-grid",
        BASE + "grid: {ppo: {learning_rate: [1, 2]}}\n",
        "grid: unknown key 'grid'; a grid belongs to one entry: move it to algorithms.<name>.grid",
    ),
    (
        "unknown-entry-key",
        _sub("    hyperparams: {learning_starts", "    hyperparameters: {learning_starts"),
        ":11: algorithms.dqn.hyperparameters: unknown key 'hyperparameters'; the key is `hyperparams`",
    ),
    (
        "hyperparam-on-entry",
        _sub("    algo: DQN\n", "    algo: DQN\n    gamma: 0.9\n"),
        "algorithms.dqn.gamma: unknown key 'gamma'; hyperparameters go under `hyperparams:`",
    ),
    (
        "unknown-nested-key",
        _sub("eval: {every_steps: 300,", "eval: {every_step: 300,"),
        "eval.every_step: unknown key 'every_step'; did you mean 'every_steps'?",
    ),
    (
        "unknown-hyperparam",
        _sub("learning_starts: 100", "learning_strats: 100"),
        ":11: algorithms.dqn.hyperparams.learning_strats: unknown hyperparameter of DQN; "
        "did you mean 'learning_starts'?",
    ),
    (
        "reserved-hyperparam",
        _sub("learning_starts: 100", "seed: 3"),
        "algorithms.dqn.hyperparams.seed: 'seed' is not a hyperparameter here; seeds come from",
    ),
    (
        "wrong-type",
        _sub("timesteps: 600", "timesteps: lots"),
        ":4: budget.timesteps: expected an integer, got 'lots'",
    ),
    (
        "negative-budget",
        _sub("timesteps: 600", "timesteps: -600"),
        ":4: budget.timesteps: must be > 0, got -600",
    ),
    ("empty-budget", _sub("budget: {timesteps: 600}", "budget: {}"), "budget: give timesteps"),
    (
        "missing-env",
        _sub("env: {id: CartPole-v1}\n", ""),
        "env: required key 'env' is missing",
    ),
    (
        "unknown-env",
        _sub("CartPole-v1", "CartPol-v1"),
        ":2: env.id: unknown env id 'CartPol-v1'; did you mean 'CartPole-v1'?",
    ),
    (
        "unknown-algorithm",
        _sub("algo: DQN", "algo: DQNN"),
        ":10: algorithms.dqn.algo: unknown algorithm 'DQNN'; did you mean 'DQN'?",
    ),
    (
        "unknown-policy",
        _sub("    algo: DQN\n", "    algo: DQN\n    policy: MlpPolcy\n"),
        "algorithms.dqn.policy: unknown policy 'MlpPolcy' for DQN; did you mean 'MlpPolicy'?",
    ),
    (
        "unknown-activation",
        _sub("activation_fn: Tanh", "activation_fn: Tanhh"),
        "algorithms.dqn.policy_kwargs: activation_fn: 'Tanhh' is not in torch.nn or torch.optim; "
        "did you mean 'Tanh'?",
    ),
    (
        "eval-both",
        _sub("every_steps: 300,", "every_steps: 300, every_seconds: 5,"),
        ":5: eval: give exactly one of every_steps and every_seconds",
    ),
    (
        "eval-geometric-and-steps",
        _sub("every_steps: 300,", "every_steps: 300, first_steps: 100,"),
        ":5: eval: give exactly one of every_steps and every_seconds (or first_steps for a geometric",
    ),
    (
        "eval-ratio-too-small",
        _sub("every_steps: 300,", "first_steps: 100, ratio: 1.0,"),
        ":5: eval.ratio: ratio must be a finite number > 1, got 1.0; e.g. 1.25",
    ),
    (
        "eval-ratio-not-a-number",
        _sub("every_steps: 300,", "first_steps: 100, ratio: fast,"),
        ":5: eval.ratio: expected a number, got 'fast'",
    ),
    (
        "eval-ratio-without-first",
        _sub("every_steps: 300,", "every_steps: 300, ratio: 1.5,"),
        ":5: eval: ratio belongs to the geometric schedule: give first_steps with it",
    ),
    (
        "eval-gap-without-first",
        _sub("every_steps: 300,", "every_seconds: 5, max_gap_steps: 1000,"),
        ":5: eval: max_gap_steps belongs to the geometric schedule",
    ),
    (
        "eval-negative-gap",
        _sub("every_steps: 300,", "first_steps: 100, max_gap_steps: 0,"),
        ":5: eval.max_gap_steps: must be > 0, got 0",
    ),
    (
        "eval-first-steps-zero",
        _sub("every_steps: 300,", "first_steps: 0,"),
        ":5: eval.first_steps: must be > 0, got 0",
    ),
    (
        "threshold-definition",
        _sub("threshold: {fractions:", "threshold: {definition: papers, fractions:"),
        ":6: threshold.definition: expected one of 'random_offset' or 'paper', got 'papers'",
    ),
    (
        "threshold-paper-negative-optimal",
        _sub(
            "threshold: {fractions: [0.05, 0.25], reference: {random: 20, optimal: 500}}",
            "threshold: {definition: paper, fractions: [0.25], reference: {random: -20, optimal: -5}}",
        ),
        "threshold.reference: definition: paper takes fraction x optimal, which needs a positive "
        "optimal return, got optimal -5",
    ),
    (
        "threshold-trivial-not-a-number",
        _sub("optimal: 500}", "optimal: 500, trivial: lots}"),
        ":6: threshold.reference.trivial: expected a number, got 'lots'",
    ),
    ("duplicate-seeds", _sub("seeds: [0, 1]", "seeds: [0, 0]"), "seeds: seeds must be distinct"),
    (
        "fraction-range",
        _sub("fractions: [0.05, 0.25]", "fractions: [1.5]"),
        "threshold.fractions: each fraction must be in (0, 1], got 1.5",
    ),
    (
        "no-reference",
        _sub(", reference: {random: 20, optimal: 500}", ""),
        "threshold.reference: es_bench has no reference scores for 'CartPole-v1'; give them",
    ),
    (
        "empty-grid",
        _sub("learning_rate: [3.0e-4, 1.0e-3]", "learning_rate: []"),
        "algorithms.ppo.grid: grid key 'learning_rate' has no values",
    ),
    (
        "grid-unknown-hyperparam",
        _sub("grid: {learning_rate:", "grid: {learnin_rate:"),
        "algorithms.ppo.grid.learnin_rate: unknown hyperparameter of PPO; did you mean 'learning_rate'?",
    ),
    (
        "bad-entry-name",
        _sub("  dqn:\n", "  9dqn:\n"),
        "algorithms: entry name '9dqn' must start with a letter",
    ),
    (
        "executor-kind",
        _sub("executor: {jobs: 1}", "executor: {kind: slurm}"),
        "executor.kind: expected one of 'local' or 'ray', got 'slurm'",
    ),
]

ES_BAD = [
    (
        "pretrain-unknown-source",
        _sub("from: es,", "from: ess,", ES_BASE),
        "algorithms.es_dqn.pretrain.from: no algorithm entry named 'ess'; did you mean 'es'?",
    ),
    (
        "pretrain-not-es",
        _sub("from: es,", "from: dqn,", ES_BASE),
        "pretraining starts from an ESAlgo entry, but 'dqn' is DQN",
    ),
    (
        "pretrain-no-budget",
        _sub("pretrain: {from: es, timesteps: 1000}", "pretrain: {from: es}", ES_BASE),
        "algorithms.es_dqn.pretrain: give the ES phase's timesteps and/or seconds",
    ),
    (
        "pretrain-whole-budget",
        _sub("timesteps: 1000}", "timesteps: 5000}", ES_BASE),
        "algorithms.es_dqn.pretrain.timesteps: the ES phase (5000 steps) uses the whole budget",
    ),
    (
        "pretrain-transfer-option",
        _sub("timesteps: 1000}", "timesteps: 1000, transfer: {update_obs_stat: true}}", ES_BASE),
        "algorithms.es_dqn.pretrain.transfer.update_obs_stat: not an option of es_to_dqn; "
        "did you mean 'update_obs_stats'?",
    ),
    (
        "pretrain-target",
        _sub("  es_dqn:\n    algo: DQN", "  es_dqn:\n    algo: SAC", ES_BASE),
        "algorithms.es_dqn.algo: ES pretraining can transfer into DQN, PPO, not SAC",
    ),
    (
        "es-unknown-hyperparam",
        _sub("sigma: 0.05", "sigmaa: 0.05", ES_BASE),
        "algorithms.es.hyperparams.sigmaa: unknown hyperparameter of ESAlgo; did you mean 'sigma'?",
    ),
]


def _check_line(tmp_path, capsys, text: str, expected: str) -> None:
    path = write(tmp_path, text)
    code = main(["validate", str(path)])
    captured = capsys.readouterr()
    assert code == 2
    err = captured.err.strip()
    assert "\n" not in err, err
    assert "Traceback" not in err
    assert err.startswith(f"es-bench: error: {path}"), err
    assert expected in err, err


@pytest.mark.parametrize(("case", "text", "expected"), BAD, ids=[b[0] for b in BAD])
def test_bad_protocol(tmp_path, capsys, case, text, expected):
    _check_line(tmp_path, capsys, text, expected)


@pytest.mark.parametrize(("case", "text", "expected"), ES_BAD, ids=[b[0] for b in ES_BAD])
def test_bad_es_protocol(tmp_path, capsys, case, text, expected):
    _check_line(tmp_path, capsys, text, expected)


def test_missing_file(tmp_path, capsys):
    code = main(["validate", str(tmp_path / "nope.yaml")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip() == f"es-bench: error: {tmp_path / 'nope.yaml'}: no such file; check the path"


def test_missing_file_suggests_neighbour(tmp_path, capsys):
    write(tmp_path, BASE, "flappy.yaml")
    code = main(["validate", str(tmp_path / "flapy.yaml")])
    assert code == 2
    assert f"did you mean {tmp_path / 'flappy.yaml'}?" in capsys.readouterr().err


def test_error_carries_field_and_line(tmp_path):
    path = write(tmp_path, _sub("n_epochs: 2", "n_epochz: 2"))
    with pytest.raises(ProtocolError) as info:
        load_protocol(path)
    assert info.value.loc == ("algorithms", "ppo", "hyperparams", "n_epochz")
    assert info.value.line == 15


def test_valid_base(tmp_path, capsys):
    assert main(["validate", str(write(tmp_path, BASE))]) == 0
    out = capsys.readouterr().out
    assert "ok: tiny, env CartPole-v1, 6 runs" in out
    assert "ppo: PPO, 2 grid point(s) x 2 seed(s)" in out


def test_geometric_schedule_and_paper_definition(tmp_path, capsys):
    text = _sub("every_steps: 300,", "first_steps: 100, ratio: 1.5, max_gap_steps: 200,")
    text = _sub("threshold: {fractions:", "threshold: {definition: paper, fractions:", text)
    loaded = load_protocol(write(tmp_path, text))
    ev = loaded.protocol.eval
    assert (ev.every_steps, ev.first_steps, ev.ratio, ev.max_gap_steps) == (None, 100, 1.5, 200)
    assert loaded.protocol.threshold.definition == "paper"
    assert main(["validate", str(write(tmp_path, text))]) == 0
    # paper: fraction x optimal = 0.05 x 500 and 0.25 x 500 (not 20 + f x 480)
    assert "thresholds (fraction -> return): 0.05 -> 25.00, 0.25 -> 125.00" in capsys.readouterr().out
    default_ratio = load_protocol(write(tmp_path, _sub("every_steps: 300,", "first_steps: 100,")))
    assert default_ratio.protocol.eval.ratio == 1.25


def test_yaml_floats_and_algo_case(tmp_path):
    text = _sub("learning_rate: [3.0e-4, 1.0e-3]", "learning_rate: [3e-4, 1e-3]")
    text = _sub("algo: PPO", "algo: ppo", text)
    loaded = load_protocol(write(tmp_path, text))
    ppo = loaded.protocol.algorithms["ppo"]
    assert ppo.grid["learning_rate"] == [3e-4, 1e-3]
    assert ppo.algo == "PPO"


def test_prefill_epsilon_needs_prefill_steps(tmp_path):
    base = "pretrain: {from: es, timesteps: 1000}"
    text = ES_BASE.replace(base, "pretrain: {from: es, timesteps: 1000, prefill_epsilon: 0}")
    with pytest.raises(ProtocolError, match="prefill_epsilon is the exploration of the replay-buffer"):
        load_protocol(write(tmp_path, text))
    bad = ES_BASE.replace(base, "pretrain: {from: es, timesteps: 1000, prefill_steps: 8, prefill_epsilon: 2}")
    with pytest.raises(ProtocolError, match="prefill_epsilon"):
        load_protocol(write(tmp_path, bad))


# Bounds and values a run would fail on (issue 15): each one line, at the field's line.
BOUNDED_BAD = [
    (
        "seeds-as-strings",
        _sub("seeds: [0, 1]", 'seeds: ["0", "1"]'),
        ":3: seeds: seeds[0] is '0', not an integer; write seeds as plain integers (no quotes, not "
        "true/false), e.g. seeds: [0, 1, 2] or seeds: 3",
    ),
    (
        "seeds-as-booleans",
        _sub("seeds: [0, 1]", "seeds: [true, false]"),
        ":3: seeds: seeds[0] is True, not an integer",
    ),
    (
        "seed-over-numpy-range",
        _sub("seeds: [0, 1]", f"seeds: [{2**63}]"),
        ":3: seeds: seeds[0] is 9223372036854775808, outside the seed range 0 to 4294967295 (NumPy's, "
        "which SB3 seeds with); pick a smaller seed",
    ),
    (
        "seed-count-over-cap",
        _sub("seeds: [0, 1]", "seeds: 1000000"),
        ":3: seeds: a seed count of 1,000,000 is over the limit of 10,000 runs a protocol may hold; "
        "give fewer seeds or split the study into several protocols",
    ),
    (
        "runs-over-cap",
        _sub(
            "grid: {learning_rate: [3.0e-4, 1.0e-3]}",
            f"grid: {{learning_rate: [{', '.join(f'{(i + 1) * 1e-6:.6f}' for i in range(6000))}]}}",
        ),
        ":17: algorithms.ppo.grid: the protocol expands to 12,002 runs (ppo 12,000, dqn 2: grid points x 2 "
        "seeds per entry), over the limit of 10,000 runs (MAX_RUNS); shrink the grids or the seeds, or "
        "split the study into several protocols",
    ),
    (
        "budget-seconds-infinite",
        _sub("budget: {timesteps: 600}", "budget: {seconds: .inf}"),
        ":4: budget.seconds: expected a finite number, got inf; .inf and .nan never end a run or "
        "compare: give a number",
    ),
    (
        "reference-nan",
        _sub("random: 20", "random: .nan"),
        ":6: threshold.reference.random: expected a finite number, got nan",
    ),
    (
        "eval-seconds-infinite",
        _sub("every_steps: 300", "every_seconds: .inf"),
        ":5: eval.every_seconds: expected a finite number, got inf",
    ),
    (
        "env-kwargs-unknown",
        _sub("env: {id: CartPole-v1}", "env: {id: CartPole-v1, kwargs: {gravity_x: 1}}"),
        ":2: env.kwargs: CartPole-v1 cannot be made with these kwargs, so every run would fail: TypeError: "
        "CartPoleVectorEnv.__init__() got an unexpected keyword argument 'gravity_x'; fix or remove the "
        "kwargs (or install what the env needs)",
    ),
    (
        "list-as-key",
        BASE + "[a, b]: 1\n",
        ":18: a list is used as a key; keys are plain names or numbers (write `key: value`, and a list "
        "or mapping as the value)",
    ),
    (
        "recursive-alias",
        BASE + "x: &a [*a]\n",
        ":18: alias *a is inside its own anchor &a, which makes an endless value; alias a finished value "
        "or write the value out",
    ),
    (
        "deep-nesting",
        BASE + "x: " + "[" * 5000 + "]" * 5000 + "\n",
        ":18: lists and mappings nest more than 100 levels deep here (aliases expanded); a protocol nests "
        "a few levels: flatten the structure",
    ),
    (
        "billion-laughs",
        BASE + "".join(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9) if i else 'lol'}]\n" for i in range(9)),
        ":23: the document expands to more than 100,000 values (each use of an alias counts its whole "
        "anchor), over the limit of a protocol; write the values out or alias smaller anchors",
    ),
]

ES_BOUNDED_BAD = [
    (
        "sigma-negative",
        _sub("sigma: 0.05", "sigma: -0.1", ES_BASE),
        ":10: algorithms.es.hyperparams.sigma: ESAlgo cannot be built on CartPole-v1 with these settings, "
        "so every run would fail: ConfigError: invalid sigma: got -0.1; use a finite number > 0; fix the "
        "value",
    ),
    (
        "population-size-zero",
        _sub("population_size: 4", "population_size: 0", ES_BASE),
        ":10: algorithms.es.hyperparams.population_size: ESAlgo cannot be built on CartPole-v1 with these "
        "settings, so every run would fail: ConfigError: invalid population_size: got 0; use an integer >= 2",
    ),
    (
        "population-size-text",
        _sub("population_size: 4", "population_size: four", ES_BASE),
        "ConfigError: invalid population_size: got 'four'; use an integer >= 2",
    ),
]


@pytest.mark.parametrize(("case", "text", "expected"), BOUNDED_BAD, ids=[b[0] for b in BOUNDED_BAD])
def test_bounded_and_run_failing_protocols(tmp_path, capsys, case, text, expected):
    _check_line(tmp_path, capsys, text, expected)


@pytest.mark.parametrize(("case", "text", "expected"), ES_BOUNDED_BAD, ids=[b[0] for b in ES_BOUNDED_BAD])
def test_es_values_a_run_would_fail_on(tmp_path, capsys, case, text, expected):
    _check_line(tmp_path, capsys, text, expected)


def test_merge_keys_and_seed_counts_still_load(tmp_path):
    text = _sub("hyperparams: {learning_starts: 100,", "hyperparams: &dqn {learning_starts: 100,")
    text = _sub("seeds: [0, 1]", "seeds: 3", text)
    text += "  dqn2:\n    algo: DQN\n    hyperparams: {<<: *dqn, gamma: 0.9}\n"
    loaded = load_protocol(write(tmp_path, text))
    assert loaded.protocol.seeds == [0, 1, 2]
    merged = loaded.protocol.algorithms["dqn2"].hyperparams
    assert merged == {"learning_starts": 100, "buffer_size": 1000, "gamma": 0.9}
