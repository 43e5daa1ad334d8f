"""Growing a study: new seeds, grid values or entries extend a run directory without --fresh."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from support.protocol_helpers import write

from es_bench.cli import main
from es_bench.protocols.store import RunRecord, Store, StoreError

RESOLVED = {
    "name": "p",
    "env": {"id": "CartPole-v1", "kwargs": {}},
    "seeds": [0, 1],
    "budget": {"timesteps": 600},
    "threshold": {"fractions": [0.25]},
    "resolved_thresholds": [[0.25, 140.0]],
    "algorithms": {"dqn": {"algo": "DQN", "grid": {"lr": [0.001]}, "hyperparams": {}}},
}


def _changed(**changes):
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in RESOLVED.items()}
    for path, value in changes.items():
        node = out
        *parents, leaf = path.split("__")
        for part in parents:
            node[part] = dict(node[part])
            node = node[part]
        node[leaf] = value
    return out


@pytest.fixture
def store(tmp_path):
    s = Store(tmp_path, create=True)
    _init(s, RESOLVED, {"a", "b"}, protocol_hash="h1")
    s.register_runs(
        [
            RunRecord("a", "dqn seed=0", "dqn", "DQN", 0, 0, {}, None, {"k": 1}),
            RunRecord("b", "dqn seed=1", "dqn", "DQN", 1, 0, {}, None, {"k": 2}),
        ]
    )
    yield s
    s.close()


def _init(store, resolved, run_ids, protocol_hash="h2"):
    return store.init_protocol(
        name="p",
        protocol_hash=protocol_hash,
        yaml_text="",
        resolved=resolved,
        source_path="p.yaml",
        run_ids=run_ids,
    )


def test_the_same_protocol_is_not_growth(store):
    assert _init(store, RESOLVED, {"a", "b"}, protocol_hash="h1") is False


def test_new_runs_grow_the_study(store):
    grown = _changed(seeds=[0, 1, 2])
    assert _init(store, grown, {"a", "b", "c"}) is True
    assert store._meta("protocol_hash") == "h2"
    assert store.protocol_config()["seeds"] == [0, 1, 2]


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"threshold__fractions": [0.5]}, "threshold.fractions: [0.25] -> [0.5]"),
        ({"resolved_thresholds": [[0.25, 150.0]]}, "resolved_thresholds: [[0.25, 140.0]] -> [[0.25, 150.0]]"),
        ({"env__id": "Acrobot-v1"}, 'env.id: "CartPole-v1" -> "Acrobot-v1"'),
    ],
)
def test_what_shapes_recorded_results_is_refused_even_with_every_run_kept(store, changes, named):
    with pytest.raises(StoreError, match="holds results of a different protocol") as info:
        _init(store, _changed(**changes), {"a", "b", "c"})
    assert named in str(info.value) and "--fresh" in str(info.value)
    assert store._meta("protocol_hash") == "h1"  # nothing recorded


def test_keys_an_older_es_bench_did_not_store_are_not_compared(store):
    """A protocol stored before ``threshold.definition`` existed still grows."""
    grown = _changed(seeds=[0, 1, 2], threshold__definition="random_offset")
    assert _init(store, grown, {"a", "b", "c"}) is True


def test_a_dropped_run_is_refused_with_what_changed(store):
    with pytest.raises(StoreError, match=r"budget\.timesteps: 600 -> 900"):
        _init(store, _changed(budget={"timesteps": 900}), {"x", "y"})


def test_a_dropped_seed_is_refused_naming_its_runs(store):
    with pytest.raises(StoreError, match="its runs dqn seed=0 are not in this protocol"):
        _init(store, _changed(seeds=[1]), {"b"})


def test_without_run_ids_a_change_is_refused(store):
    with pytest.raises(StoreError, match=r"p\.yaml, or this file before an edit"):
        _init(store, _changed(seeds=[0, 1, 2]), None)


def test_registering_again_takes_the_new_grid_index_and_label(store):
    attempt = store.claim_run("a", None)
    store.register_runs([RunRecord("a", "dqn[lr=0.001] seed=0", "dqn", "DQN", 0, 1, {}, None, {"k": 1})])
    run = store.run("a")
    assert (run.grid_index, run.label) == (1, "dqn[lr=0.001] seed=0")
    assert (run.status, run.attempts) == ("running", attempt)  # its state is kept


# --------------------------------------------------------------------------- through the CLI

TINY = """\
name: tiny-grow
env: {id: CartPole-v1}
seeds: [0]
budget: {timesteps: 400}
eval: {every_steps: 200, episodes: 2}
threshold: {fractions: [0.25], reference: {random: 20, optimal: 500}}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 1000}
    policy_kwargs: {net_arch: [16]}
    grid: {learning_rate: [1.0e-3]}
"""


@pytest.fixture(scope="module")
def first(tmp_path_factory) -> Path:
    """A finished run directory of TINY (one run), made once."""
    tmp = tmp_path_factory.mktemp("grow")
    out = tmp / "run"
    assert main(["run", str(write(tmp, TINY)), "--out", str(out), "--quiet", "--no-report"]) == 0
    return out


@pytest.fixture
def out(first, tmp_path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(first, copy)
    return copy


def _runs(out: Path) -> dict[tuple[str, int, str], tuple[str, int, int, int]]:
    """(entry, seed, grid) -> (status, attempts, session, grid index)."""
    with Store(out, readonly=True) as store:
        return {
            (r.entry, r.seed, str(r.grid_point)): (r.status, r.attempts, r.session_id, r.grid_index)
            for r in store.runs()
        }


def _grow(tmp_path: Path, out: Path, text: str) -> int:
    protocol = write(tmp_path, text, name="grown.yaml")
    return main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report"])


OLD = ("dqn", 0, "{'learning_rate': 0.001}")


def test_adding_a_seed_extends_the_study(out, tmp_path):
    assert _grow(tmp_path, out, TINY.replace("seeds: [0]", "seeds: [0, 1]")) == 0
    runs = _runs(out)
    assert runs[OLD] == ("finished", 1, 1, 0)  # never redone
    assert runs[("dqn", 1, OLD[2])][:3] == ("finished", 1, 2)


def test_adding_a_grid_value_first_keeps_each_point_on_one_index(out, tmp_path):
    text = TINY.replace("seeds: [0]", "seeds: [0, 1]").replace("[1.0e-3]", "[3.0e-4, 1.0e-3]")
    assert _grow(tmp_path, out, text) == 0
    runs = _runs(out)
    assert runs[OLD] == ("finished", 1, 1, 1)  # its grid point is now the second
    by_point: dict[str, set[int]] = {}
    for (_, _, point), (status, *_, index) in runs.items():
        assert status == "finished"
        by_point.setdefault(point, set()).add(index)
    assert by_point == {"{'learning_rate': 0.0003}": {0}, "{'learning_rate': 0.001}": {1}}


def test_adding_an_entry_extends_the_study(out, tmp_path):
    text = TINY + "  dqn2:\n    algo: DQN\n    hyperparams: {learning_starts: 50, buffer_size: 1000}\n"
    assert _grow(tmp_path, out, text) == 0
    runs = _runs(out)
    assert runs[OLD][:3] == ("finished", 1, 1) and runs[("dqn2", 0, "{}")][0] == "finished"


@pytest.mark.parametrize(
    ("old", "new", "named"),
    [
        ("timesteps: 400", "timesteps: 800", "budget.timesteps: 400 -> 800"),
        ("fractions: [0.25]", "fractions: [0.5]", "threshold.fractions: [0.25] -> [0.5]"),
        ("starts: 100", "starts: 50", "algorithms.dqn.hyperparams.learning_starts: 100 -> 50"),
        ("seeds: [0]", "seeds: [1]", "its runs dqn[learning_rate=0.001] seed=0 are not in this protocol"),
        ("[1.0e-3]", "[3.0e-4]", "its runs dqn[learning_rate=0.001] seed=0 are not in this protocol"),
    ],
)
def test_a_change_to_existing_runs_is_refused_in_one_line(out, tmp_path, capsys, old, new, named):
    before = _runs(out)
    assert _grow(tmp_path, out, TINY.replace(old, new)) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert named in err and "--fresh" in err
    assert _runs(out) == before
