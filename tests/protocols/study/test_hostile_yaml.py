"""Hostile protocol files: `es-bench validate` answers each with exit code 2 and one line, quickly.

The corpus covers the YAML itself (aliases that expand exponentially, nesting thousands deep, a
list as a key, files over the size limit, bytes that are not text), seeds that are not plain
integers or are out of range, studies over the run cap, numbers that are not finite, and values
that only fail when the model is built (``sigma: -0.1``, unknown env kwargs, a missing engine).

The time bound is generous: it catches a hang or an exponential blow-up, not a slow machine.
Run this file as a script to print each case's time and peak memory::

    python tests/protocols/study/test_hostile_yaml.py
"""

from __future__ import annotations

import resource
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import pytest

if __name__ == "__main__":  # run as a script: import the helpers the way pytest does
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from support.protocol_helpers import BASE, ES_BASE, write

from es_bench.cli import main
from es_bench.protocols.study.source import MAX_BYTES, MAX_DEPTH, parse_yaml

TIME_BOUND_S = 20.0
"""Per case, after the heavy imports (torch, SB3) are warm: a hang or blow-up, not a slow machine."""

MEMORY_BOUND_MB = 200.0
"""Peak Python allocations while parsing one hostile YAML text (tracemalloc)."""


def _sub(old: str, new: str, base: str = BASE) -> str:
    assert old in base, old
    return base.replace(old, new, 1)


# ---------------------------------------------------------------------------------- generators


def laughs(levels: int, width: int = 9) -> str:
    """ "Billion laughs": each level a list of ``width`` aliases of the level before."""
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels + 1):
        lines.append(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


def laughs_maps(levels: int, width: int = 9) -> str:
    """Billion laughs with mappings: each level a mapping of ``width`` aliases."""
    lines = ["m0: &m0 {a: lol, b: lol}"]
    for i in range(1, levels + 1):
        items = ", ".join(f"k{j}: *m{i - 1}" for j in range(width))
        lines.append(f"m{i}: &m{i} {{{items}}}")
    return "\n".join(lines) + "\n"


def laughs_merge(levels: int, width: int = 9) -> str:
    """Billion laughs through merge keys (``<<: [*a, *a, ...]``)."""
    lines = ["m0: &m0 {a: lol, b: lol}"]
    for i in range(1, levels + 1):
        lines.append(f"m{i}: &m{i} {{<<: [{', '.join([f'*m{i - 1}'] * width)}], x{i}: 1}}")
    return "\n".join(lines) + "\n"


def laughs_in_protocol(levels: int) -> str:
    """A protocol whose hyperparameters hold the laughs."""
    anchors = laughs(levels).replace("\n", "\n  ")
    return BASE + f"save_models: false\ndescription: x\nx-anchors:\n  {anchors}\n"


def nested(depth: int, kind: str = "list") -> str:
    """Flow lists (``[[[...]]]``) or mappings (``{a: {a: ...}}``) nested ``depth`` deep."""
    if kind == "list":
        return "a: " + "[" * depth + "]" * depth + "\n"
    return "a: " + "{a: " * depth + "1" + "}" * depth + "\n"


def block_nested(depth: int) -> str:
    """Block mappings nested ``depth`` deep by indentation."""
    return "".join(f"{' ' * i}k{i}:\n" for i in range(depth)) + " " * depth + "v: 1\n"


def alias_chain(depth: int) -> str:
    """Each anchor a one-element list of the one before: shallow text, deep once expanded."""
    lines = ["c0: &c0 [1]"] + [f"c{i}: &c{i} [*c{i - 1}]" for i in range(1, depth + 1)]
    return "\n".join(lines) + "\n"


def flat_list(n_bytes: int) -> str:
    """A flat list of ones that fills ``n_bytes``."""
    return "x: [" + "1," * ((n_bytes - 8) // 2) + "1]\n"


def many_keys(n_bytes: int) -> str:
    """A mapping of as many keys as fit in ``n_bytes``."""
    lines, size, i = [], 0, 0
    while size < n_bytes - 20:
        line = f"k{i}: {i}\n"
        lines.append(line)
        size += len(line)
        i += 1
    return "".join(lines)


def many_entries(n: int) -> str:
    """A protocol with ``n`` algorithm entries and one seed (``n`` runs)."""
    head = _sub("seeds: [0, 1]", "seeds: [0]").split("algorithms:")[0]
    return head + "algorithms:\n" + "".join(f"  e{i}: {{algo: DQN}}\n" for i in range(n))


def grid(n: int, m: int, seeds: str = "[0, 1]") -> str:
    """BASE with an ``n`` x ``m`` PPO grid."""
    lrs = ", ".join(f"{(i + 1) * 1e-6:.8f}" for i in range(n))
    epochs = ", ".join(str(i + 1) for i in range(m))
    text = _sub(
        "grid: {learning_rate: [3.0e-4, 1.0e-3]}", f"grid: {{learning_rate: [{lrs}], n_epochs: [{epochs}]}}"
    )
    return _sub("seeds: [0, 1]", f"seeds: {seeds}", text)


# ---------------------------------------------------------------------------------- corpus

# (id, file content (text or bytes, or a function giving it), expected part of the message)
YAML_CASES: list[tuple[str, str | bytes | Callable[[], str | bytes], str]] = [
    ("laughs-6-levels", lambda: laughs(6), "expands to more than 100,000 values"),
    ("laughs-9-levels", lambda: laughs(9), "expands to more than 100,000 values"),
    ("laughs-30-levels", lambda: laughs(30), "expands to more than 100,000 values"),
    ("laughs-mappings", lambda: laughs_maps(9), "expands to more than 100,000 values"),
    ("laughs-merge-keys", lambda: laughs_merge(9), "expands to more than 100,000 values"),
    ("laughs-in-a-protocol", lambda: laughs_in_protocol(8), "expands to more than 100,000 values"),
    ("recursive-list-alias", "x: &a [1, *a]\n", "alias *a is inside its own anchor &a"),
    ("recursive-mapping-alias", "x: &a {y: *a}\n", "alias *a is inside its own anchor &a"),
    ("recursive-alias-in-protocol", BASE + "x: &a [*a]\n", "alias *a is inside its own anchor &a"),
    ("nested-lists-5000", lambda: nested(5000), f"nest more than {MAX_DEPTH} levels deep"),
    ("nested-mappings-5000", lambda: nested(5000, "map"), f"nest more than {MAX_DEPTH} levels deep"),
    ("nested-lists-101", lambda: nested(MAX_DEPTH + 1), f"nest more than {MAX_DEPTH} levels deep"),
    ("nested-blocks-300", lambda: block_nested(300), f"nest more than {MAX_DEPTH} levels deep"),
    ("nested-through-aliases", lambda: alias_chain(150), f"nest more than {MAX_DEPTH} levels deep"),
    ("list-as-key", BASE + "[a, b]: 1\n", ":18: a list is used as a key"),
    ("mapping-as-key", BASE + "{a: 1}: 2\n", ":18: a mapping is used as a key"),
    ("complex-key", BASE + "? [a, b]\n: 1\n", ":18: a list is used as a key"),
    ("alias-of-list-as-key", "x: &k [1]\n*k : 2\n", ":2: a list or mapping (alias *k) is used as a key"),
    ("list-key-in-hyperparams", _sub("learning_starts: 100", "[1]: 100"), ":11: a list is used as a key"),
    ("over-the-size-limit", lambda: BASE + "#" * (MAX_BYTES + 10) + "\n", "over the 1,000,000-byte limit"),
    ("one-megabyte-flat-list", lambda: flat_list(MAX_BYTES - 100), "expands to more than 100,000 values"),
    ("one-megabyte-of-keys", lambda: many_keys(MAX_BYTES - 100), "expands to more than 100,000 values"),
    ("two-documents", BASE + "---\n" + BASE, "malformed YAML: expected a single document"),
    ("undefined-alias", BASE + "x: *nope\n", "malformed YAML: found undefined alias"),
    ("tab-indentation", "name: tiny\nenv:\n\tid: CartPole-v1\n", "malformed YAML"),
    ("not-utf8", b"name: tiny\xff\xfe\nenv: {id: CartPole-v1}\n", "is not UTF-8 text"),
    ("nul-character", "name: ti\x00ny\n", "malformed YAML"),
    ("python-tag", BASE + "x: !!python/object/apply:os.system ['echo hi']\n", "malformed YAML"),
    ("unknown-tag", BASE + "x: !evil thing\n", "malformed YAML"),
    ("nested-duplicate-key", _sub("buffer_size: 1000", "buffer_size: 1000, buffer_size: 9"), "given twice"),
    ("null-key", BASE + "null: 1\n", "is not a name"),
    ("very-long-key", lambda: BASE + "k" * 900 + ": 1\n", "unknown key 'kkkkkk"),
    ("very-long-name", lambda: _sub("name: tiny", "name: 9" + "x" * 500_000), "must start with a letter"),
    (
        "deep-aliases-just-under-the-budgets",
        lambda: "a: &a " + "[" * 98 + "1" + "]" * 98 + "\nb: [" + ", ".join(["*a"] * 1000) + "]\n",
        "a: unknown key 'a'",
    ),
    ("top-level-list", "- 1\n- 2\n", "a protocol is a mapping"),
    ("top-level-scalar", "just text\n", "a protocol is a mapping"),
]

SEED_CASES = [
    ("seeds-strings", _sub("seeds: [0, 1]", 'seeds: ["0", "1"]'), "seeds[0] is '0', not an integer"),
    ("seeds-booleans", _sub("seeds: [0, 1]", "seeds: [true, false]"), "seeds[0] is True, not an integer"),
    ("seeds-floats", _sub("seeds: [0, 1]", "seeds: [0.0, 1.0]"), "seeds[0] is 0.0, not an integer"),
    ("seeds-infinite", _sub("seeds: [0, 1]", "seeds: [1e400]"), "seeds[0] is inf, not an integer"),
    (
        "seed-2-to-the-63",
        _sub("seeds: [0, 1]", f"seeds: [0, {2**63}]"),
        "seeds[1] is 9223372036854775808, outside",
    ),
    (
        "seed-2-to-the-32",
        _sub("seeds: [0, 1]", f"seeds: [{2**32}]"),
        "outside the seed range 0 to 4294967295",
    ),
    ("seed-negative", _sub("seeds: [0, 1]", "seeds: [-1]"), "seeds[0] is -1, outside the seed range"),
    ("seed-count-string", _sub("seeds: [0, 1]", 'seeds: "5"'), "seeds: expected a list"),
    (
        "seed-count-million",
        _sub("seeds: [0, 1]", "seeds: 1000000"),
        "a seed count of 1,000,000 is over the limit",
    ),
    ("seed-count-10-to-15", _sub("seeds: [0, 1]", f"seeds: {10**15}"), "is over the limit of 10,000 runs"),
]

RUN_CASES = [
    ("grid-1000-by-1000", lambda: grid(1000, 1000), "expands to 2,000,002 runs (ppo 2,000,000, dqn 2"),
    ("grid-100-by-100-two-seeds", lambda: grid(100, 100), "expands to 20,002 runs"),
    ("ten-thousand-and-one-entries", lambda: many_entries(10_001), "expands to 10,001 runs"),
]

NUMBER_CASES = [
    (
        "budget-seconds-inf",
        _sub("budget: {timesteps: 600}", "budget: {seconds: .inf}"),
        "budget.seconds: expected a finite",
    ),
    (
        "budget-seconds-nan",
        _sub("budget: {timesteps: 600}", "budget: {seconds: .nan}"),
        "budget.seconds: expected a finite",
    ),
    (
        "budget-timesteps-inf",
        _sub("timesteps: 600", "timesteps: .inf"),
        "budget.timesteps: expected a finite",
    ),
    (
        "budget-timesteps-1e300",
        _sub("timesteps: 600", "timesteps: 1e300"),
        "budget.timesteps: expected an integer, got 1e+300",
    ),
    (
        "eval-every-seconds-inf",
        _sub("every_steps: 300", "every_seconds: .inf"),
        "eval.every_seconds: expected a finite",
    ),
    (
        "reference-random-nan",
        _sub("random: 20", "random: .nan"),
        "threshold.reference.random: expected a finite",
    ),
    (
        "reference-optimal-inf",
        _sub("optimal: 500", "optimal: .inf"),
        "threshold.reference.optimal: expected a finite",
    ),
    (
        "reference-trivial-nan",
        _sub("optimal: 500}", "optimal: 500, trivial: .nan}"),
        "reference.trivial: expected a finite",
    ),
    ("fraction-nan", _sub("fractions: [0.05, 0.25]", "fractions: [.nan]"), "each fraction must be in (0, 1]"),
    (
        "pretrain-seconds-inf",
        _sub("pretrain: {from: es, timesteps: 1000}", "pretrain: {from: es, seconds: .inf}", ES_BASE),
        "pretrain.seconds: expected a finite",
    ),
]

BUILD_CASES = [
    (
        "sigma-negative",
        _sub("sigma: 0.05", "sigma: -0.1", ES_BASE),
        ":10: algorithms.es.hyperparams.sigma: ESAlgo cannot be built on CartPole-v1 with these settings, "
        "so every run would fail: ConfigError: invalid sigma: got -0.1; use a finite number > 0",
    ),
    (
        "population-zero",
        _sub("population_size: 4", "population_size: 0", ES_BASE),
        "invalid population_size: got 0",
    ),
    ("population-four", _sub("population_size: 4", "population_size: four", ES_BASE), "got 'four'"),
    (
        "grid-value-sigma-negative",
        _sub(
            "    policy_kwargs: {net_arch: [16]}\n  dqn",
            "    policy_kwargs: {net_arch: [16]}\n    grid: {sigma: [0.1, -0.1]}\n  dqn",
            ES_BASE,
        ),
        "algorithms.es.grid.sigma: with grid value sigma=-0.1, ESAlgo cannot be built",
    ),
    (
        "pretrain-sigma-negative",
        _sub(
            "pretrain: {from: es, timesteps: 1000}",
            "pretrain: {from: es, timesteps: 1000, hyperparams: {sigma: -1}}",
            ES_BASE,
        ),
        "algorithms.es_dqn.pretrain.hyperparams.sigma: the ES phase ('es') cannot be built on CartPole-v1",
    ),
    (
        "env-kwargs-unknown",
        _sub("env: {id: CartPole-v1}", "env: {id: CartPole-v1, kwargs: {gravity_x: 1}}"),
        ":2: env.kwargs: CartPole-v1 cannot be made with these kwargs, so every run would fail: TypeError:",
    ),
    (
        "eval-kwargs-unknown",
        _sub("env: {id: CartPole-v1}", "env: {id: CartPole-v1, eval_kwargs: {gravity_x: 1}}"),
        "env.eval_kwargs: CartPole-v1 cannot be made with these kwargs",
    ),
    (
        "entry-env-kwargs-unknown",
        _sub("    algo: PPO\n", "    algo: PPO\n    env_kwargs: {gravity_x: 2}\n"),
        ":15: algorithms.ppo.env_kwargs: CartPole-v1 cannot be made with these kwargs",
    ),
    (
        "learning-rate-text",
        _sub("learning_starts: 100,", "learning_starts: 100, learning_rate: fast,"),
        "algorithms.dqn: DQN cannot be built on CartPole-v1 with these settings, so every run would fail: "
        "AssertionError: The learning rate schedule must be a float or a callable, not fast",
    ),
    (
        "ppo-n-steps-zero",
        _sub("n_steps: 128", "n_steps: 0"),
        "algorithms.ppo.hyperparams.n_steps: PPO cannot be built",
    ),
    (
        "net-arch-huge",
        _sub("net_arch: [16], activation", "net_arch: [100000, 100000], activation"),
        "algorithms.dqn.policy_kwargs: net_arch [100000, 100000] makes about 10,000,200,000 weights",
    ),
]

LIMIT_CASES = [
    (
        "n-envs-a-billion",
        _sub("    algo: PPO\n", "    algo: PPO\n    n_envs: 1000000000\n"),
        "n_envs: must be <= 1024",
    ),
    (
        "eval-episodes-a-billion",
        _sub("episodes: 2", "episodes: 1000000000"),
        "eval.episodes: must be <= 1024",
    ),
    (
        "replay-buffer-of-a-trillion",
        _sub("buffer_size: 1000", "buffer_size: 1000000000000"),
        "algorithms.dqn: DQN cannot be built on CartPole-v1 with these settings, so every run would fail: "
        "MemoryError: Unable to allocate",
    ),
    (
        "grid-key-through-a-string",
        _sub("grid: {learning_rate: [3.0e-4, 1.0e-3]}", "grid: {policy.x: [1, 2]}"),
        "algorithms.ppo.grid.policy.x: grid key 'policy.x' goes through 'policy', which holds 'MlpPolicy'",
    ),
    (
        "long-grid-over-a-long-list",
        lambda: _sub(
            "    algo: PPO\n",
            f"    algo: PPO\n    env_kwargs: {{big: [{', '.join(['1'] * 5000)}]}}\n",
            grid(1000, 1, seeds="[0]"),
        ),
        "the grid points' configurations hold 5,0",
    ),
]

CORPUS = LIMIT_CASES + YAML_CASES + SEED_CASES + RUN_CASES + NUMBER_CASES + BUILD_CASES


def _content(content: str | bytes | Callable[[], str | bytes]) -> str | bytes:
    return content() if callable(content) else content


def _write(tmp_path: Path, content: str | bytes) -> Path:
    path = tmp_path / "p.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


@pytest.fixture(scope="module", autouse=True)
def warm_imports() -> None:
    """Import torch (with torch._dynamo, which a first optimizer imports) and SB3 outside the timings."""
    import stable_baselines3  # noqa: F401
    import torch._dynamo  # noqa: F401

    import es_bench.algos  # noqa: F401


def test_the_corpus_is_large_and_distinct():
    ids = [case[0] for case in CORPUS]
    assert len(ids) >= 40
    assert len(set(ids)) == len(ids)


@pytest.mark.parametrize(("case", "content", "expected"), CORPUS, ids=[c[0] for c in CORPUS])
def test_validate_refuses_in_one_line(tmp_path, capsys, case, content, expected):
    path = _write(tmp_path, _content(content))
    start = time.perf_counter()
    code = main(["validate", str(path)])
    elapsed = time.perf_counter() - start
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert code == 2, captured.out[:500]
    assert "Traceback" not in err
    assert "\n" not in err, err[:2000]
    assert err.startswith(f"es-bench: error: {path}"), err[:500]
    assert expected in err, err[:2000]
    assert len(err) < 2000, f"a {len(err)}-character message"
    assert elapsed < TIME_BOUND_S, f"{case}: {elapsed:.1f} s"


@pytest.mark.parametrize(("case", "content", "expected"), YAML_CASES, ids=[c[0] for c in YAML_CASES])
def test_parsing_stays_within_memory(case, content, expected):
    data = _content(content)
    if isinstance(data, bytes):
        return
    tracemalloc.start()
    try:
        try:
            parse_yaml(data, "p.yaml")
        except Exception:  # refused (most cases) or left to the schema: only the cost counts here
            pass
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak / 2**20 < MEMORY_BOUND_MB, f"{case}: {peak / 2**20:.0f} MB"


def test_a_missing_engine_fails_in_validate(tmp_path, capsys):
    import gymnasium as gym

    def no_engine(**kwargs):
        raise gym.error.DependencyNotInstalled('The engine is not installed; run `pip install "engine"`')

    env_id = "EsBenchHostile/NoEngine-v0"
    gym.register(env_id, entry_point=no_engine)
    try:
        path = write(tmp_path, _sub("CartPole-v1", env_id))
        assert main(["validate", str(path)]) == 2
        err = capsys.readouterr().err.strip()
    finally:
        gym.registry.pop(env_id, None)
    assert "\n" not in err
    assert (
        f":2: env.id: {env_id} cannot be made, so every run would fail: DependencyNotInstalled: "
        'The engine is not installed; run `pip install "engine"`'
    ) in err


@pytest.mark.parametrize(
    ("hyperparams", "env_kwargs"),
    [({"sigma": -0.1}, {}), ({"population_size": "four"}, {}), ({}, {"gravity_x": 1})],
    ids=["sigma", "population", "env-kwargs"],
)
def test_validate_gives_the_message_a_run_records(tmp_path, capsys, hyperparams, env_kwargs):
    """The error `validate` shows holds the one line the run would have recorded."""
    from es_bench.protocols.execution.single_run import build_model

    try:
        build_model(
            "ESAlgo", "MlpPolicy", "CartPole-v1", env_kwargs, {"population_size": 4, **hyperparams}, seed=0
        )
    except Exception as exc:
        run_message = " ".join(f"{type(exc).__name__}: {exc}".split())
    else:
        raise AssertionError("the run would not fail")
    text = _sub("population_size: 4", f"population_size: {hyperparams.get('population_size', 4)}", ES_BASE)
    text = _sub("sigma: 0.05", f"sigma: {hyperparams.get('sigma', 0.05)}", text)
    if env_kwargs:
        text = _sub("    algo: ESAlgo\n", "    algo: ESAlgo\n    env_kwargs: {gravity_x: 1}\n", text)
    assert main(["validate", str(write(tmp_path, text))]) == 2
    assert run_message in capsys.readouterr().err


def test_a_megabyte_protocol_validates_quickly(tmp_path, capsys):
    """Just under the size limit, legitimately: a long description and shared anchors."""
    text = _sub("name: tiny\n", "name: tiny\ndescription: " + "long " * ((MAX_BYTES - 2000) // 5) + "\n")
    text = _sub(
        "hyperparams: {learning_starts: 100, buffer_size: 1000}",
        "hyperparams: &dqn {learning_starts: 100, buffer_size: 1000}",
        text,
    )
    text += "  dqn2:\n    algo: DQN\n    hyperparams: {<<: *dqn, gamma: 0.9}\n"
    path = write(tmp_path, text)
    assert path.stat().st_size < MAX_BYTES
    start = time.perf_counter()
    assert main(["validate", str(path)]) == 0
    assert time.perf_counter() - start < TIME_BOUND_S
    assert "ok: tiny, env CartPole-v1, 8 runs" in capsys.readouterr().out


def test_a_study_at_the_run_cap_is_counted_built_and_accepted(tmp_path, capsys):
    """10,000 runs (a 100 x 100 DQN grid, one seed): accepted; a model is built for each of 64 points."""
    lrs = ", ".join(f"{(i + 1) * 1e-5:.6f}" for i in range(100))
    gammas = ", ".join(f"{0.9 + i * 1e-3:.4f}" for i in range(100))
    text = BASE.split("  ppo:")[0].replace("seeds: [0, 1]", "seeds: [0]")
    text += f"    grid: {{learning_rate: [{lrs}], gamma: [{gammas}]}}\n"
    start = time.perf_counter()
    assert main(["validate", str(write(tmp_path, text))]) == 0
    assert time.perf_counter() - start < 3 * TIME_BOUND_S
    assert "10000 runs" in capsys.readouterr().out


# ---------------------------------------------------------------------------------- measuring


def _measure(content: str | bytes) -> tuple[float, float, float]:
    """Seconds, tracemalloc peak (MB) and the process's peak RSS so far (MB) of one validate."""
    import contextlib
    import io
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp), content)
        tracemalloc.start()
        start = time.perf_counter()
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            main(["validate", str(path)])
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return seconds, peak, rss


if __name__ == "__main__":
    warm_imports.__wrapped__()  # type: ignore[attr-defined]
    for case, content, _ in CORPUS:
        seconds, peak, rss = _measure(_content(content))
        print(f"{case:34s} {seconds:6.2f} s  peak {peak:7.1f} MB traced  {rss:7.0f} MB RSS so far")
