"""Mid-run checkpoints: a run killed halfway resumes from its last checkpoint (ES: bit for bit)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support import faulty_envs
from support.cli_process import finish, kill_9, start_run, wait_until
from support.protocol_helpers import write

from es_bench.algos import ESAlgo
from es_bench.protocols.execution import checkpoints
from es_bench.protocols.execution.checkpoints import Checkpoint, Phase
from es_bench.protocols.execution.clock import ClockReading
from es_bench.protocols.execution.runner import run_protocol
from es_bench.protocols.store import CurvePoint, RunRecord, Store

ES = """\
name: ckpt-es
env: {{id: {env_id}, kwargs: {kwargs}}}
seeds: {seeds}
budget: {{timesteps: 30000}}
eval: {{every_steps: 3000, episodes: 2}}
threshold: {{fraction: 0.25, reference: {{random: 20, optimal: 500}}}}
save_models: true
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {{population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}}
    policy_kwargs: {{net_arch: [16]}}
"""

SB3 = """\
name: ckpt-sb3
env: {{id: CartPole-v1}}
seeds: [0]
budget: {{timesteps: 4000}}
eval: {{every_steps: 1000, episodes: 2}}
threshold: {{fraction: 0.25, reference: {{random: 20, optimal: 500}}}}
algorithms:
  {entry}:
    algo: {algo}
    hyperparams: {hyperparams}
    policy_kwargs: {{net_arch: [16]}}
"""

SB3_HYPERPARAMS = {
    "DQN": "{learning_starts: 100, buffer_size: 2000}",
    "PPO": "{n_steps: 128, batch_size: 64, n_epochs: 2}",
}
EVERY_GENERATION = {"ES_BENCH_CHECKPOINT_EVERY_SECONDS": "0"}
# what an evaluation measured, besides the clocks
SAME = ("eval_index", "phase", "timesteps", "return_mean", "return_std", "n_episodes", "length_mean",
        "returns")


def _es_protocol(tmp_path: Path, env_id: str = "CartPole-v1", kwargs: str = "{}", seeds: str = "[0]") -> Path:
    return write(tmp_path, ES.format(env_id=env_id, kwargs=kwargs, seeds=seeds))


def _checkpoint(out: Path) -> Checkpoint | None:
    """The newest checkpoint in the run directory, read as another process would (None if none)."""
    for state in sorted(out.glob("checkpoints/*/state.json")):
        ckpt = checkpoints.read(out, state.parent.name)
        if ckpt is not None:
            return ckpt
    return None


def _kill_after(path: Path, out: Path, ready) -> Checkpoint:
    """Run with a checkpoint at every chance; ``kill -9`` it once ``ready(checkpoint)``; return the last."""
    proc = start_run(path, out, env=EVERY_GENERATION)
    wait_until(proc, lambda: (ckpt := _checkpoint(out)) is not None and ready(ckpt))
    kill_9(proc)
    ckpt = _checkpoint(out)
    assert ckpt is not None
    return ckpt


def _measured(curve: list[CurvePoint]) -> list[tuple]:
    return [tuple(getattr(p, k) for k in SAME) for p in curve]


def _es_state(model: ESAlgo) -> dict:
    state = model.es.state_dict()
    return {
        "theta": state["theta"],
        "m": state["m"],
        "v": state["v"],
        "counters": (state["generation"], state["step_count"], model.num_timesteps),
        "rng": json.dumps(state["rng_state"], sort_keys=True, default=str),
        "episode_rng": json.dumps(model._episode_rng.bit_generator.state, sort_keys=True, default=str),
        "obs_mean": model.obs_rms.mean,
        "obs_var": model.obs_rms.var,
    }


def _assert_same_es_model(a: Path, b: Path) -> None:
    sa, sb = _es_state(ESAlgo.load(a)), _es_state(ESAlgo.load(b))
    assert sa.keys() == sb.keys()
    for key in sa:
        np.testing.assert_array_equal(sa[key], sb[key], err_msg=key)


# ---------------------------------------------------------------------- kill -9, then resume


def test_es_killed_halfway_resumes_from_its_checkpoint_bit_for_bit(tmp_path, monkeypatch):
    path = _es_protocol(tmp_path)
    monkeypatch.setenv("ES_BENCH_CHECKPOINT_EVERY_SECONDS", "off")
    whole = run_protocol(path, out=tmp_path / "whole", progress=False)
    assert [o.status for o in whole.outcomes] == ["finished"]

    out = tmp_path / "killed"
    ckpt = _kill_after(path, out, lambda c: c.number >= 3 and len(c.points) >= 2)
    with Store(out) as store:
        [run] = store.runs()
        kept = store.curve(run.run_id)
    assert (run.status, run.attempts) == ("running", 1)
    assert 0 < ckpt.run_steps < 30000 and tuple(kept[: len(ckpt.points)]) == ckpt.points

    monkeypatch.setenv("ES_BENCH_CHECKPOINT_EVERY_SECONDS", "0")
    [outcome] = run_protocol(path, out=out, progress=False).outcomes
    assert (outcome.status, outcome.resumed_from, outcome.attempt) == ("finished", ckpt.run_steps, 2)

    model = f"models/{run.run_id}.zip"
    _assert_same_es_model(tmp_path / "whole" / model, out / model)
    with Store(tmp_path / "whole") as a, Store(out) as b:
        curve = b.curve(run.run_id)
        assert _measured(curve) == _measured(a.curve(run.run_id))  # no point lost, none twice
        assert curve[: len(ckpt.points)] == list(ckpt.points)  # kept as the first attempt wrote them
        assert [p.eval_index for p in curve] == list(range(len(curve)))
        assert all(p.seconds >= ckpt.clock.seconds for p in curve[len(ckpt.points) :])  # clocks go on
        assert b.final_metrics()[run.run_id].timesteps == a.final_metrics()[run.run_id].timesteps
        assert b.run(run.run_id).attempts == 2
    assert not (out / "checkpoints").exists()  # a finished run keeps no checkpoint


@pytest.mark.parametrize("algo", ["DQN", "PPO"])
def test_sb3_killed_halfway_resumes_from_its_checkpoint(tmp_path, algo):
    """Not bit for bit (SB3 rebuilds and resets the env), but no step, point or budget is lost or doubled."""
    path = write(tmp_path, SB3.format(entry=algo.lower(), algo=algo, hyperparams=SB3_HYPERPARAMS[algo]))
    out = tmp_path / "run"
    ckpt = _kill_after(path, out, lambda c: c.run_steps >= 1500)
    if algo == "DQN":
        assert set(ckpt.files) == {"model", "replay_buffer"}
    else:
        assert set(ckpt.files) == {"model"}

    code, _, err = finish(start_run(path, out, env=EVERY_GENERATION, quiet=False))
    assert code == 0, err[-2000:]
    assert f"resuming from its checkpoint at {ckpt.run_steps:,} env steps" in err
    with Store(out) as store:
        [run] = store.runs()
        curve = store.curve(run.run_id)
        final = store.final_metrics()[run.run_id]
    assert (run.status, run.attempts) == ("finished", 2)
    assert [p.timesteps for p in curve] == [0, 1000, 2000, 3000, 4000]
    assert [p.eval_index for p in curve] == list(range(5))
    assert curve[: len(ckpt.points)] == list(ckpt.points)
    assert final.timesteps == 4000


def test_a_worker_killed_mid_run_is_retried_from_its_checkpoint(tmp_path, monkeypatch):
    """jobs 2: a worker is SIGKILLed once, halfway; its run goes on from its checkpoint, bit for bit."""
    marker = tmp_path / "killed"
    kill_once = f"{{fault: kill, at_total_step: 2000, once_file: '{marker}'}}"
    path = _es_protocol(tmp_path, faulty_envs.ENV_ID, kill_once, seeds="[0, 1]")
    proc = start_run(path, tmp_path / "run", "--jobs", "2", env=EVERY_GENERATION, quiet=False)
    code, _, err = finish(proc, timeout=600)
    assert code == 0, err[-2000:]
    assert marker.exists() and "try 1 of 2 failed: its worker process died (killed by SIGKILL" in err
    assert "resuming from its checkpoint at" in err

    monkeypatch.setenv("ES_BENCH_CHECKPOINT_EVERY_SECONDS", "off")
    run_protocol(path, out=tmp_path / "whole", progress=False)  # the marker exists: nobody is killed
    with Store(tmp_path / "run") as store:
        runs = store.runs()
    assert sorted(r.attempts for r in runs) == [1, 2] and {r.status for r in runs} == {"finished"}
    for run in runs:
        name = f"models/{run.run_id}.zip"
        _assert_same_es_model(tmp_path / "whole" / name, tmp_path / "run" / name)


# ---------------------------------------------------------------------- the checkpoint files


class _Model:
    """Just what ``checkpoints.save`` reads from a model."""

    num_timesteps = 1234

    def save(self, path: Path) -> None:
        Path(path).write_bytes(b"model")

    def get_vec_normalize_env(self) -> None:
        return None


def _store_with_a_run(tmp_path: Path, points: int = 2) -> tuple[Store, list[CurvePoint]]:
    store = Store(tmp_path, create=True)
    store.init_protocol(name="t", protocol_hash="h", yaml_text="", resolved={}, source_path="p.yaml")
    store.register_runs([RunRecord("r1", "es seed=0", "es", "ESAlgo", 0, 0, {}, None, {})])
    attempt = store.claim_run("r1", None)
    curve = [CurvePoint("r1", i, "train", 100 * i, 0.5 * i, 0.4 * i, 0.6 * i, 9.5, 0.5, 2, 9.5, (9.0, 10.0))
             for i in range(points)]
    for p in curve:
        store.add_eval("r1", attempt, p)
    return store, curve


def _save(tmp_path: Path, curve: list[CurvePoint], number: int = 1, attempt: int = 1) -> Checkpoint:
    clock = ClockReading(1.0, 0.9, 1.2)
    directory = checkpoints.checkpoint_dir(tmp_path, "r1")
    ckpt = Checkpoint("r1", attempt, number, Phase("train", 10, 1.5), 1234, clock, tuple(curve), (0.5,),
                      directory=directory)
    return checkpoints.save(ckpt, _Model())


def test_a_checkpoint_round_trips_and_replaces_the_one_before(tmp_path):
    store, curve = _store_with_a_run(tmp_path)
    first = _save(tmp_path, curve)
    stale = first.directory / "model-9.zip.tmp"  # what a kill during a save leaves
    stale.write_bytes(b"half")
    second = _save(tmp_path, curve, number=2)
    assert sorted(p.name for p in second.directory.iterdir()) == ["model-2.zip", "state.json"]
    got = checkpoints.resumable(tmp_path, "r1", store)
    assert got == second and got.run_steps == 1244 and got.phase == Phase("train", 10, 1.5)
    checkpoints.discard(tmp_path, "r1")
    assert checkpoints.read(tmp_path, "r1") is None and not (tmp_path / "checkpoints").exists()
    store.close()


def test_a_checkpoint_the_store_does_not_match_is_not_used(tmp_path):
    store, curve = _store_with_a_run(tmp_path)
    _save(tmp_path, curve, attempt=1)
    assert checkpoints.resumable(tmp_path, "r1", store) is not None
    _save(tmp_path, [curve[0], replace(curve[1], return_mean=1.0)], number=2)
    assert checkpoints.resumable(tmp_path, "r1", store) is None  # another curve: not this store's
    _save(tmp_path, curve, number=3, attempt=2)
    assert checkpoints.resumable(tmp_path, "r1", store) is None  # by a later attempt: a --fresh store's
    state = checkpoints.checkpoint_dir(tmp_path, "r1") / "state.json"
    state.write_text("{not json", encoding="utf-8")
    assert checkpoints.read(tmp_path, "r1") is None  # unreadable: ignored, the run starts from zero
    store.close()
