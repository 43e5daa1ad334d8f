"""SB3 callbacks see ESAlgo's training in env steps: one ``on_step`` per lockstep step, before the update."""

from __future__ import annotations

import hashlib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import stable_baselines3.common.callbacks as sb3_callbacks
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CheckpointCallback,
    EvalCallback,
    ProgressBarCallback,
    StopTrainingOnMaxEpisodes,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnvWrapper
from support.protocol_helpers import write

from es_bench.algos import ESAlgo
from es_bench.algos import rollouts as rollouts_module
from es_bench.algos.backends import SerialBackend, register_backend
from es_bench.algos.callbacks import StepLayout, per_generation
from es_bench.errors import ConfigError
from es_bench.protocols.execution.runner import run_protocol
from es_bench.protocols.store import Store

# Reference run: CartPole-v1, population 4, 2 episodes per candidate, sigma 0.5, lr 0.2, net [8],
# seed 3, learn(2000). Values computed with the per-generation loop before this change (commit
# bd71bf7); a callback must not change them.
REF_TIMESTEPS, REF_UPDATES, REF_PARAMS_SHA = 2151, 7, "782797030df3051b"
REFERENCE = (REF_TIMESTEPS, REF_UPDATES, REF_PARAMS_SHA)


def _model(backend: str = "serial", **kw) -> ESAlgo:
    args = dict(population_size=4, sigma=0.5, learning_rate=0.2, episodes_per_candidate=2,
                policy_kwargs={"net_arch": [8]}, seed=3, backend=backend, n_workers=2)
    args.update(kw)
    return ESAlgo("MlpPolicy", "CartPole-v1", **args)


def _sha(model: ESAlgo) -> str:
    return hashlib.sha256(model.get_flat_params().tobytes()).hexdigest()[:16]


class Recorder(BaseCallback):
    """Records what each per-step ``on_step`` sees; stops at call ``stop_at`` if given."""

    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.stop_at = stop_at
        # generation, num_timesteps, lanes stepped, episodes ended, parameters
        self.rows: list[tuple[int, int, int, int, str]] = []
        self.episodes: list[tuple[int, float, int]] = []  # generation, r, l

    def _on_step(self) -> bool:
        gen = self.locals["iteration"]
        dones, infos = self.locals["dones"], self.locals["infos"]
        assert len(dones) == len(infos)
        assert [bool(d) for d in dones] == ["episode" in i for i in infos]
        self.episodes += [(gen, i["episode"]["r"], i["episode"]["l"]) for i in infos if "episode" in i]
        self.rows.append((gen, self.model.num_timesteps, self.locals["lanes_stepped"], int(dones.sum()),
                          _sha(self.model)))
        return self.stop_at is None or self.n_calls < self.stop_at


class AfterUpdate(BaseCallback):
    """A per-generation callback: records num_timesteps and the parameters after each update."""

    es_bench_per_generation = True

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[tuple[int, str]] = []

    def _on_step(self) -> bool:
        self.rows.append((self.model.num_timesteps, _sha(self.model)))
        return True


class DuringRollouts(BaseCallback):
    """Records the rollout-progress reports of each generation, and where each generation began and ended."""

    def __init__(self) -> None:
        super().__init__()
        self.reports: list[list[int]] = []
        self.spans: list[tuple[int, int]] = []

    def _on_rollout_start(self) -> None:
        self._start = self.model.num_timesteps
        self.reports.append([])

    def _on_rollout_end(self) -> None:
        self.spans.append((self._start, self.model.num_timesteps))

    def _on_step(self) -> bool:
        return True

    def es_bench_on_rollout_progress(self, num_timesteps: int) -> None:
        assert self.model.num_timesteps == self._start  # the count moves only in the replay
        self.reports[-1].append(num_timesteps)


# ---------------------------------------------------------------------- the step layout


def test_lockstep_layout_counts_the_lanes_still_running_at_each_step():
    layout = StepLayout.lockstep(np.array([[3, 1], [2, 5]]))
    assert layout.counts.tolist() == [4, 3, 2, 1, 1]
    assert layout.end.tolist() == [2, 0, 1, 4] and layout.lane.tolist() == [0, 1, 2, 3]
    assert [f.tolist() for f in layout.finished()] == [[1], [2], [0], [], [3]]


def test_slot_layout_deals_the_next_episode_to_the_freed_slots_in_slot_order():
    # slot 0: episode 0 (steps 0-2), then 3 (3-7); slot 1: episode 1 (0), 2 (1-2), then 4 (3)
    layout = StepLayout.slots(np.array([3, 1, 2, 5, 1]), num_slots=2)
    assert layout.counts.tolist() == [2, 2, 2, 2, 1, 1, 1, 1]
    assert layout.lane.tolist() == [0, 1, 1, 0, 1]
    assert layout.end.tolist() == [2, 0, 2, 7, 3]


# ---------------------------------------------------------------------- num_timesteps


@pytest.mark.parametrize("backend", ["serial", "processes"])
def test_per_step_calls_add_the_lanes_stepped_and_end_each_generation_where_it_ends_today(backend):
    model, steps, after = _model(backend), Recorder(), AfterUpdate()
    model.learn(2000, callback=[steps, after])
    model.close()
    # same training as without callbacks (the reference numbers)
    assert (model.num_timesteps, model._n_updates, _sha(model)) == REFERENCE
    gens = [r[0] for r in steps.rows]
    assert gens == sorted(gens) and set(gens) == set(range(REF_UPDATES))
    previous, params = 0, _sha(_model())
    for g, (end, params_after) in enumerate(after.rows):
        rows = [r for r in steps.rows if r[0] == g]
        deltas = np.diff([previous] + [r[1] for r in rows])
        assert deltas.tolist() == [r[2] for r in rows]  # num_timesteps += lanes stepped
        assert rows[0][2] == 8 and sorted(deltas.tolist(), reverse=True) == deltas.tolist()
        assert rows[-1][1] == end  # the generation's last step: today's count
        assert sum(r[3] for r in rows) == 8  # every episode ends once
        assert {r[4] for r in rows} == {params}  # the parameters before the update, at every step
        previous, params = end, params_after
    assert len(steps.episodes) == 8 * REF_UPDATES
    assert sum(ep[2] for ep in steps.episodes) == REF_TIMESTEPS


@pytest.mark.parametrize("backend", ["serial", "processes"])
def test_rollout_progress_falls_inside_its_generation_and_changes_nothing(backend, monkeypatch):
    monkeypatch.setattr(rollouts_module, "PULSE_SECONDS", 0.0)  # a report at every look
    model, rec = _model(backend), DuringRollouts()
    model.learn(2000, callback=rec)
    model.close()
    assert (model.num_timesteps, model._n_updates, _sha(model)) == REFERENCE
    assert len(rec.spans) == len(rec.reports) == REF_UPDATES
    assert sum(map(len, rec.reports)) >= REF_UPDATES
    for (start, end), reports in zip(rec.spans, rec.reports, strict=True):
        assert reports == sorted(reports)
        assert all(start < r < end for r in reports), (start, end, reports)


def test_a_backend_written_before_pulses_gets_none_and_trains_the_same(monkeypatch):
    class OldSerial(SerialBackend):
        name = "old-serial"

        def evaluate(self, ask, task):  # no pulse parameter
            return super().evaluate(ask, task)

    register_backend("old-serial", OldSerial)
    monkeypatch.setattr(rollouts_module, "PULSE_SECONDS", 0.0)
    model, rec = _model("old-serial"), DuringRollouts()
    model.learn(2000, callback=rec)
    assert (model.num_timesteps, model._n_updates, _sha(model)) == REFERENCE
    assert rec.reports == [[]] * REF_UPDATES


def test_serial_and_processes_backends_call_back_identically():
    runs = []
    for backend in ("serial", "processes"):
        model, rec = _model(backend), Recorder()
        model.learn(2000, callback=rec)
        model.close()
        runs.append((rec.rows, rec.episodes))
    assert runs[0] == runs[1]


def test_per_step_calls_on_an_sb3_vec_env_follow_its_slots():
    class Counting(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.steps = 0

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            self.steps += 1
            return self.venv.step_wait()

    venv = Counting(make_vec_env("CartPole-v1", n_envs=3, seed=0))
    model = ESAlgo("MlpPolicy", venv, population_size=4, episodes_per_candidate=2, seed=0)
    idle = []

    class Idle(BaseCallback):
        es_bench_per_generation = True

        def _on_step(self) -> bool:
            idle.append(self.model.logger.name_to_value["rollout/idle_lane_steps"])
            return len(idle) < 3

    rec = Recorder()
    model.learn(10**9, callback=[rec, Idle()])
    assert len(rec.rows) == venv.steps  # one on_step per VecEnv step
    for g in range(3):
        lanes = [r[2] for r in rec.rows if r[0] == g]
        assert sum(3 - n for n in lanes) == idle[g]  # the busy slots of each step
    assert sum(r[2] for r in rec.rows) == model.num_timesteps


# ---------------------------------------------------------------------- SB3's callbacks


def test_eval_callback_fires_every_eval_freq_steps_on_the_parameters_of_that_moment(tmp_path):
    class Seen(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.params: list[str] = []

        def _on_step(self) -> bool:
            self.params.append(_sha(self.model))
            return True

    model, rec, seen = _model(), Recorder(), Seen()
    eval_cb = EvalCallback(Monitor(gym.make("CartPole-v1")), eval_freq=40, n_eval_episodes=1,
                           log_path=str(tmp_path), callback_after_eval=seen, verbose=0)
    model.learn(2000, callback=[rec, eval_cb])
    due = range(39, len(rec.rows), 40)
    assert len(due) >= 3
    assert eval_cb.evaluations_timesteps == [rec.rows[i][1] for i in due]
    # each evaluation scored the parameters of its generation's start (rec: checked per step)
    assert seen.params == [rec.rows[i][4] for i in due]
    assert len(set(seen.params)) > 1


def test_checkpoint_callback_saves_every_save_freq_steps_with_the_parameters_of_that_moment(tmp_path):
    model, rec = _model(), Recorder()
    model.learn(2000, callback=[rec, CheckpointCallback(save_freq=100, save_path=str(tmp_path))])
    saved = sorted(int(p.stem.split("_")[2]) for p in tmp_path.glob("rl_model_*_steps.zip"))
    expected = [rec.rows[i][1] for i in range(99, len(rec.rows), 100)]
    assert saved == expected and len(saved) >= 2
    for i in range(99, len(rec.rows), 100):
        loaded = ESAlgo.load(tmp_path / f"rl_model_{rec.rows[i][1]}_steps.zip")
        assert _sha(loaded) == rec.rows[i][4]
        assert loaded._n_updates == rec.rows[i][0]


def test_stop_training_on_max_episodes_stops_inside_the_generation():
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=8, seed=0, backend="serial")
    rec, stop = Recorder(), StopTrainingOnMaxEpisodes(max_episodes=10)
    model.learn(10**9, callback=[rec, stop])
    assert stop.n_episodes >= 10 and stop.n_episodes - int(rec.rows[-1][3]) < 10  # the first step at 10
    assert rec.rows[-1][0] == 1  # in the second generation (8 episodes each)
    assert sum(r[3] for r in rec.rows) == stop.n_episodes
    # the stopped generation is discarded: the model is where generation 1 left it
    assert model._n_updates == 1
    assert model.num_timesteps == max(r[1] for r in rec.rows if r[0] == 0)


def test_a_false_discards_the_generation_and_learning_again_continues_bit_for_bit(tmp_path):
    straight = _model()
    straight.learn(2000)
    stopped, rec = _model(), Recorder(stop_at=200)
    stopped.learn(2000, callback=rec)
    assert rec.n_calls == 200 and rec.rows[-1][0] == stopped._n_updates  # stopped mid-generation
    assert stopped.num_timesteps == max(r[1] for r in rec.rows if r[0] < rec.rows[-1][0])
    stopped.save(tmp_path / "stopped.zip")
    resumed = ESAlgo.load(tmp_path / "stopped.zip", env="CartPole-v1")
    resumed.learn(2000 - resumed.num_timesteps, reset_num_timesteps=False)
    assert (resumed.num_timesteps, resumed._n_updates, _sha(resumed)) == REFERENCE
    np.testing.assert_array_equal(resumed.get_flat_params(), straight.get_flat_params())
    assert resumed.es.fingerprint() == straight.es.fingerprint()
    np.testing.assert_array_equal(resumed.obs_rms.mean, straight.obs_rms.mean)


def test_a_callback_that_raises_mid_generation_leaves_the_generation_undone():
    class Boom(BaseCallback):
        def _on_step(self) -> bool:
            if self.n_calls == 150:
                raise RuntimeError("eval env crashed")
            return True

    model = _model()
    with pytest.raises(RuntimeError, match="eval env crashed"):
        model.learn(2000, callback=Boom())
    model.learn(2000 - model.num_timesteps, reset_num_timesteps=False)
    assert (model.num_timesteps, model._n_updates, _sha(model)) == REFERENCE


def test_the_infos_of_running_lanes_are_shared_and_read_only():
    class Write(BaseCallback):
        def _on_step(self) -> bool:
            running = [i for i, d in zip(self.locals["infos"], self.locals["dones"], strict=True) if not d]
            assert running and running[0] == {} and all(i is running[0] for i in running)
            running[0]["mine"] = 1
            return True

    with pytest.raises(TypeError, match=r"shared and read-only: copy it first \(dict\(info\)\)"):
        _model().learn(2000, callback=Write())


def test_per_generation_refuses_what_is_not_a_callback():
    with pytest.raises(ConfigError) as info:
        per_generation(3)
    assert str(info.value) == "invalid callback: got 'int'; give an SB3 callback or a function"


def test_a_per_generation_callback_runs_after_the_update_and_its_false_keeps_it():
    class TwoGenerations(BaseCallback):
        def _on_step(self) -> bool:
            assert self.locals["dones"].all() and len(self.locals["infos"]) == 8
            return self.n_calls < 2

    model, rec = _model(), Recorder()
    cb = per_generation(TwoGenerations())
    model.learn(10**9, callback=[rec, cb])
    assert cb.n_calls == 2 == model._n_updates
    assert model.num_timesteps == rec.rows[-1][1]  # every step of both generations went by


# ---------------------------------------------------------------------- progress bars


class FakeBar:
    bars: list[FakeBar] = []

    def __init__(self, total: int) -> None:
        self.total, self.n = total, 0
        FakeBar.bars.append(self)

    def update(self, n: int) -> None:
        self.n += n

    def refresh(self) -> None:
        pass

    def close(self) -> None:
        pass


@pytest.mark.parametrize("pulse_seconds", [1.0, 0.0], ids=["default-pulse", "pulse-every-look"])
@pytest.mark.parametrize("how", ["progress_bar=True", "ProgressBarCallback()"])
def test_progress_bars_end_at_total_timesteps(how, pulse_seconds, monkeypatch):
    """Moved while a generation plays (rollout progress) and by its replay, never past the total."""
    monkeypatch.setattr(rollouts_module, "PULSE_SECONDS", pulse_seconds)
    monkeypatch.setattr(sb3_callbacks, "tqdm", FakeBar)
    FakeBar.bars = []
    model = _model()

    def learn(total: int, **kw) -> None:
        if how == "progress_bar=True":
            model.learn(total, progress_bar=True, **kw)
        else:
            model.learn(total, callback=[ProgressBarCallback()], **kw)

    learn(1000)
    assert model.num_timesteps > 1000  # the last generation ran past the budget
    learn(500, reset_num_timesteps=False)
    assert [(b.total, b.n) for b in FakeBar.bars] == [(1000, 1000), (500, 500)]


def test_documented_example_runs(tmp_path):
    """docs/callbacks.md's example, shortened."""
    doc = (Path(__file__).parents[2] / "docs" / "callbacks.md").read_text()
    code = doc.split("```python\n", 1)[1].split("```", 1)[0]
    code = code.replace("200_000", "3000").replace("./logs/", str(tmp_path) + "/")
    code = code.replace("eval_freq=1000", "eval_freq=50").replace("save_freq=5000", "save_freq=50")
    code = code.replace("progress_bar=True", "progress_bar=False")
    namespace: dict = {}
    exec(compile(code, "docs/callbacks.md", "exec"), namespace)
    assert namespace["model"].num_timesteps >= 3000
    assert len(list(tmp_path.glob("rl_model_*_steps.zip"))) >= 2
    assert len(list(tmp_path.glob("evaluations.npz"))) == 1


# ---------------------------------------------------------------------- the protocol runner

PROTOCOL = """\
name: pin-es
env: {id: CartPole-v1}
seeds: [0]
budget: {timesteps: 3000}
eval: {every_steps: 700, episodes: 2}
threshold: {fraction: 0.25, reference: {random: 20, optimal: 500}}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {population_size: 4, sigma: 0.5, learning_rate: 0.2, backend: serial}
    policy_kwargs: {net_arch: [8]}
  es_dqn:
    algo: DQN
    pretrain: {from: es, timesteps: 1000}
    budget: {timesteps: 1500}
    hyperparams: {buffer_size: 1000, learning_starts: 100}
    policy_kwargs: {net_arch: [8]}
"""

# What this protocol stored before ESAlgo's callbacks went per step (commit bd71bf7): ES evaluates
# at generation ends, after the update, and its budget stop keeps the last generation.
PINNED = {
    "es": ([("train", 0, [9.0, 10.0]), ("train", 920, [33.0, 56.0]), ("train", 1437, [54.0, 67.0]),
            ("train", 2236, [85.0, 146.0]), ("train", 2861, [92.0, 157.0]), ("train", 3091, [105.0, 172.0])],
           3091, 0),
    "es_dqn": ([("pretrain", 0, [9.0, 10.0]), ("pretrain", 920, [33.0, 56.0]), ("train", 1153, [37.0, 59.0]),
                ("train", 1400, [37.0, 59.0]), ("train", 1500, [37.0, 59.0])],
               1500, 1153),
}


def test_protocol_runs_of_es_keep_their_generation_end_evaluations(tmp_path, monkeypatch):
    monkeypatch.setenv("ES_BENCH_CHECKPOINT_EVERY_SECONDS", "off")
    result = run_protocol(write(tmp_path, PROTOCOL), out=tmp_path / "out", progress=False)
    assert [o.status for o in result.outcomes] == ["finished", "finished"]
    with Store(tmp_path / "out") as store:
        got = {}
        for run in store.runs():
            final = store.final_metrics(run.run_id)[run.run_id]
            curve = [(p.phase, p.timesteps, list(p.returns)) for p in store.curve(run.run_id)]
            got[run.entry] = (curve, final.timesteps, final.pretrain_timesteps)
    assert got == PINNED
