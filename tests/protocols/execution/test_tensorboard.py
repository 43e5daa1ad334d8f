"""``executor: {tensorboard: true}``: SB3 event files per run, run ids and protocol hash unchanged."""

from __future__ import annotations

import importlib.util
from dataclasses import replace

import pytest
from support.protocol_helpers import BASE, ES_BASE, write

from es_bench.protocols.execution.runner import run_protocol
from es_bench.protocols.execution.single_run import with_tensorboard_log
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import expand, protocol_hash, resolve_thresholds
from es_bench.protocols.study.source import ProtocolError

#: The run ids of BASE as es_bench computed them before ``executor.tensorboard`` existed.
BASE_IDS = ["1873569694c4", "982af45d6665", "d68eff9140b0", "a45af2805dad", "c032ecbf68ac", "13487ec4b574"]

FLAPPY_DQN = """\
name: tb
env: {id: FlappyBird-v0}
seeds: [0]
budget: {timesteps: 200}
eval: {every_steps: 100, episodes: 1, max_episode_steps: 50}
threshold: {fraction: 0.25}
executor: {tensorboard: true}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 50, buffer_size: 500}
    policy_kwargs: {net_arch: [8]}
"""


def _plan(tmp_path, text):
    p = load_protocol(write(tmp_path, text), build=False).protocol
    thresholds = resolve_thresholds(p)
    return expand(p, thresholds), protocol_hash(p, thresholds)


def test_the_key_changes_no_run_id_and_no_protocol_hash(tmp_path):
    runs, digest = _plan(tmp_path, BASE)
    assert [r.run_id for r in runs] == BASE_IDS
    assert not any(r.tensorboard for r in runs)
    with_tb, digest_tb = _plan(
        tmp_path, BASE.replace("executor: {jobs: 1}", "executor: {jobs: 1, tensorboard: true}")
    )
    assert [r.run_id for r in with_tb] == BASE_IDS and digest_tb == digest
    assert all(r.tensorboard for r in with_tb)
    assert all("tensorboard" not in r.config() for r in with_tb)


def test_every_model_of_a_run_gets_its_log_dir(tmp_path):
    runs, _ = _plan(tmp_path, ES_BASE)
    es_dqn = next(r for r in runs if r.entry == "es_dqn")
    assert with_tensorboard_log(es_dqn, tmp_path) is es_dqn  # off: unchanged
    spec = with_tensorboard_log(replace(es_dqn, tensorboard=True), tmp_path)
    log = str(tmp_path / "tensorboard" / es_dqn.run_id)
    assert spec.hyperparams == {**es_dqn.hyperparams, "tensorboard_log": log}
    assert spec.pretrain.hyperparams == {**es_dqn.pretrain.hyperparams, "tensorboard_log": log}
    assert spec.run_id == es_dqn.run_id
    own = replace(es_dqn, tensorboard=True, hyperparams={**es_dqn.hyperparams, "tensorboard_log": "/mine"})
    assert with_tensorboard_log(own, tmp_path).hyperparams["tensorboard_log"] == "/mine"


def test_without_tensorboard_installed_the_protocol_is_refused(tmp_path, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "tensorboard" else real(name, *a)
    )
    path = write(tmp_path, FLAPPY_DQN)
    with pytest.raises(ProtocolError) as err:
        load_protocol(path)
    assert str(err.value) == (
        f"{path}:7: executor.tensorboard: tensorboard: true needs the optional package 'tensorboard', which "
        "is not installed; install it with: pip install 'es-bench[tensorboard]', or remove the key"
    )


def test_a_run_writes_event_files_under_its_run_id(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    result = run_protocol(write(tmp_path, FLAPPY_DQN), out=tmp_path / "run", progress=False)
    (outcome,) = result.outcomes
    assert outcome.status == "finished"
    files = sorted((tmp_path / "run" / "tensorboard").rglob("events.out.tfevents.*"))
    assert [f.relative_to(tmp_path / "run").parts[:3] for f in files] == [
        ("tensorboard", outcome.run_id, "DQN_1")
    ]
    events = EventAccumulator(str(files[0]))
    events.Reload()
    assert {"rollout/ep_rew_mean", "train/loss"} <= set(events.Tags()["scalars"])
