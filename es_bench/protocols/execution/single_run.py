"""Execute one run: build env and model, train with scheduled evaluations, record the results.

The flow of a run (``execute_run``):

1. claim the run in the store (a new attempt; partial rows of an interrupted attempt go);
2. start the training clock (wall and CPU seconds; evaluation is paused out of both);
3. for a pretrained run, train the ES source entry for the pretrain budget (evaluations in
   phase ``pretrain``), build the target model with transfer-compatible policy kwargs, copy the
   ES network in, and evaluate it: its curve goes on from the ES cost, not from t=0;
4. train (``model.learn``) for what is left of the budget, evaluating on schedule;
5. evaluate at the end, compute the metrics (with the conditions the run had: its CPU/wall
   ratio and the machine's load average, and for each crossing the evaluation before it) and
   write final row + thresholds + ``finished`` in one transaction.

A failure marks the run ``failed`` (with the error) and the next ``es-bench run`` retries it;
the executor may also try it again at once (:mod:`~es_bench.protocols.execution.faults`: bounded
attempts, not for es_bench's own errors, which would come back the same).

Faults are contained (:class:`~es_bench.protocols.execution.faults.FaultSettings`): training and
evaluation run under a :class:`~es_bench.protocols.execution.faults.Watchdog` that fails a run
whose heartbeat stops (a hung env) or that overruns its time limit, and DQN/PPO training envs
refuse NaN/inf observations (:mod:`~es_bench.protocols.execution.obs_guard`; ESAlgo's rollouts
refuse them themselves). With checkpoints on, the run saves a checkpoint every
``checkpoint_every_seconds`` and a run claimed again goes on from its last one
(:mod:`~es_bench.protocols.execution.checkpoints`).
"""

from __future__ import annotations

import os
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

from es_bench.protocols.execution import checkpoints
from es_bench.protocols.execution.checkpoints import Checkpoint, Checkpointer, Phase
from es_bench.protocols.execution.clock import TrainingClock
from es_bench.protocols.execution.faults import FaultSettings, Heartbeat, RunTimeout, Watchdog, retryable
from es_bench.protocols.execution.policy_evaluation import EvalTimer, PolicyEvaluator, eval_seed
from es_bench.protocols.results import metrics
from es_bench.protocols.store import (
    CurvePoint,
    FinalMetrics,
    StaleAttemptError,
    Store,
    StoreError,
    ThresholdRecord,
)
from es_bench.protocols.study import algorithm_names as algos
from es_bench.protocols.study import model_build
from es_bench.protocols.study.model_build import model_kwargs, pretrained_kwargs
from es_bench.protocols.study.plan import PretrainSpec, RunSpec

#: ``learn(total_timesteps=...)`` when a phase has only a seconds budget.
UNBOUNDED_STEPS = 2**62

ProgressFn = Callable[[dict[str, Any]], None]


class BudgetExhausted(Exception):
    """Raised from the callback when an algorithm ignores ``on_step() -> False`` (e.g. ARS)."""


@dataclass(frozen=True)
class RunOutcome:
    """What the executor reports back about one run.

    Attributes:
        run_id: The run.
        label: Its label.
        status: ``"finished"``, ``"failed"`` or ``"skipped"`` (finished meanwhile).
        final_return: The last evaluation's mean return (finished runs).
        seconds: Training seconds (finished runs).
        timesteps: Env steps (finished runs).
        error: One line (failed runs).
        attempt: The store's attempt number of this try, when it was claimed.
        retryable: Whether trying again may help (not for es_bench's own errors).
        resumed_from: Env steps of the checkpoint this try resumed from, or None.
    """

    run_id: str
    label: str
    status: str  # "finished" | "failed" | "skipped"
    final_return: float | None = None
    seconds: float | None = None
    timesteps: int | None = None
    error: str | None = None
    attempt: int | None = None
    retryable: bool = False
    resumed_from: int | None = None


@dataclass
class _Recorder:
    """Evaluates on schedule and commits each evaluation to the store."""

    spec: RunSpec
    store: RunRecorder
    attempt: int
    clock: TrainingClock
    evaluator: PolicyEvaluator
    schedule: EvalTimer
    progress: ProgressFn | None
    heartbeat: Heartbeat | None = None
    points: list[CurvePoint] = field(default_factory=list)
    last_progress: float = 0.0
    load_readings: list[float] = field(default_factory=list)

    def resume_from(self, ckpt: Checkpoint) -> None:
        """Take the curve, load readings and evaluation schedule position of a checkpoint.

        The schedule's next due point depends only on the last evaluation, so marking it again
        puts the timer where it was.
        """
        self.points = list(ckpt.points)
        self.load_readings = list(ckpt.load_readings)
        if self.points:
            last = self.points[-1]
            self.schedule.mark(last.timesteps, last.seconds)

    def beat(self, steps: int | None = None) -> None:
        """Beat the run's heartbeat (if it has one)."""
        if self.heartbeat is not None:
            self.heartbeat.beat(steps)

    def _beating(self, obs_transform: Any) -> Any:
        """``obs_transform`` that also beats the heartbeat at every evaluation step."""
        if self.heartbeat is None:
            return obs_transform
        beat = self.heartbeat.beat

        def transform(obs: Any) -> Any:
            beat()
            return obs if obs_transform is None else obs_transform(obs)

        return transform

    def read_load(self) -> None:
        """Note the machine's 1-minute load average (at the start, each evaluation, the end)."""
        load = load_average()
        if load is not None:
            self.load_readings.append(load)

    def evaluate(self, model: Any, phase: str, steps: int, obs_transform: Any = None) -> None:
        seconds, cpu = self.clock.seconds(), self.clock.cpu_seconds()
        self.read_load()
        with self.clock.paused():
            result = self.evaluator.evaluate(model, self._beating(obs_transform))
        point = CurvePoint(
            run_id=self.spec.run_id,
            eval_index=len(self.points),
            phase=phase,
            timesteps=int(steps),
            seconds=seconds,
            cpu_seconds=cpu,
            wall_seconds=self.clock.wall_seconds(),
            return_mean=result.mean,
            return_std=result.std,
            n_episodes=len(result.returns),
            length_mean=result.length_mean,
            returns=result.returns,
        )
        self.store.add_eval(self.spec.run_id, self.attempt, point)
        self.points.append(point)
        self.schedule.mark(steps, seconds)
        self.report(phase, steps, force=True)

    def report(self, phase: str, steps: int, force: bool = False) -> None:
        if self.progress is None:
            return
        now = time.monotonic()
        if not force and now - self.last_progress < 0.5:
            return
        self.last_progress = now
        self.progress(
            {
                "event": "progress",
                "run_id": self.spec.run_id,
                "label": self.spec.label,
                "phase": phase,
                "steps": int(steps),
                "seconds": self.clock.seconds(),
                "budget_steps": self.spec.budget_timesteps,
                "budget_seconds": self.spec.budget_seconds,
                "last_return": self.points[-1].return_mean if self.points else None,
            }
        )


def _make_callback(
    recorder: _Recorder,
    phase: Phase,
    max_steps: int | None,
    max_seconds: float | None,
    obs_transform: Callable[[], Any],
    checkpointer: Checkpointer | None = None,
):
    """An SB3 callback: evaluations on schedule, the budget, progress, heartbeat, checkpoints.

    Built lazily (imports SB3). Checkpoints are taken at the start of a rollout (between two
    generations of ES, two ``train_freq`` cycles of DQN, two rollouts of PPO), where the model
    holds no half-collected data.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class ProtocolCallback(BaseCallback):
        """Evaluate on schedule, stop at the budget, report progress, take checkpoints."""

        # ESAlgo calls it once per generation, after the update (es_bench.algos.callbacks.per_generation):
        # ES evaluations stay at generation ends, and a budget stop keeps the last update.
        es_bench_per_generation = True

        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.stop_reason: str | None = None

        def _on_rollout_start(self) -> None:
            if checkpointer is not None and checkpointer.due():
                checkpointer.save(self.model, phase)

        def _on_step(self) -> bool:
            if self.stop_reason is not None:  # the algorithm ignored our False
                raise BudgetExhausted(self.stop_reason)
            steps = phase.offset + self.model.num_timesteps
            recorder.beat(steps)
            seconds = recorder.clock.seconds()
            if recorder.schedule.due(steps, seconds):
                recorder.evaluate(self.model, phase.name, steps, obs_transform())
                seconds = recorder.clock.seconds()
            if max_steps is not None and self.model.num_timesteps >= max_steps:
                self.stop_reason = "timesteps"
            elif max_seconds is not None and seconds >= max_seconds:
                self.stop_reason = "seconds"
            if self.stop_reason is not None:
                return False
            recorder.report(phase.name, steps)
            return True

        def es_bench_on_rollout_progress(self, num_timesteps: int) -> None:
            # ESAlgo, while a generation plays: a long generation is not a hang (nor a frozen bar).
            steps = phase.offset + num_timesteps
            recorder.beat(steps)
            recorder.report(phase.name, steps)

    return ProtocolCallback()


def load_average() -> float | None:
    """The machine's 1-minute load average (``os.getloadavg``), None where unavailable."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None


def cpu_wall_ratio(cpu_seconds: float, seconds: float) -> float | None:
    """Training CPU seconds per training wall-clock second (None for a zero-length run).

    With one thread, below 0.9 means the run did not get a core to itself (other runs, other
    programs); with worker processes it can be above 1.
    """
    return cpu_seconds / seconds if seconds > 0 else None


def crossing_records(
    records: Sequence[ThresholdRecord], curve: Sequence[CurvePoint], trivial_return: float | None
) -> list[ThresholdRecord]:
    """Threshold records with where each crossing was bracketed and the trivial return.

    Args:
        records: The run's time-to-threshold records (``metrics.thresholds_from_curve``).
        curve: The run's evaluations, in order (``eval_index`` = position).
        trivial_return: The env's trivial-policy return, or None.

    Returns:
        The records with ``prev_steps`` (env steps of the evaluation before the crossing; None
        if censored or reached at the first evaluation) and ``trivial_return`` filled in.
    """
    out = []
    for t in records:
        prev = None
        if t.reached and t.eval_index is not None and t.eval_index > 0:
            prev = int(curve[t.eval_index - 1].timesteps)
        out.append(replace(t, prev_steps=prev, trivial_return=trivial_return))
    return out


def _obs_transform_of(model: Any) -> Any:
    """``VecNormalize.normalize_obs`` of an SB3 model's training env, if it has one."""
    get = getattr(model, "get_vec_normalize_env", None)
    venv = get() if callable(get) else None
    return None if venv is None else venv.normalize_obs


def _guard_observations(venv: Any) -> Any:
    """``venv`` under :class:`~es_bench.protocols.execution.obs_guard.FiniteObservations` (NaN/inf refused).

    The ``env_wrapper`` of every SB3 training VecEnv of a run, applied under VecNormalize; it
    passes everything else through unchanged.
    """
    from es_bench.protocols.execution.obs_guard import FiniteObservations  # imports SB3: lazily

    return FiniteObservations(venv)


def build_model(
    algo: str,
    policy: str,
    env_id: str,
    env_kwargs: dict[str, Any],
    kwargs: dict[str, Any],
    *,
    seed: int,
    n_envs: int = 1,
    vec_normalize: dict[str, Any] | None = None,
) -> Any:
    """Build an (untrained) model as a run does: :func:`es_bench.protocols.study.model_build.build_model`.

    ESAlgo gets the env id (or its ``EnvSpec`` with the env kwargs) and builds its
    population's vector env itself; SB3 algorithms get a seeded VecEnv
    (:func:`es_bench.envs.sb3_vec_env.make_sb3_vec_env`: the env's native vector env in one NumPy
    call where it matches the scalar env bit for bit, else ``make_vec_env``'s DummyVecEnv),
    observations guarded against NaN/inf (:func:`_guard_observations`), wrapped in VecNormalize
    if asked. ``validate`` builds the same model with the same function.

    Args:
        algo: Algorithm name.
        policy: Policy name.
        env_id: Gymnasium id.
        env_kwargs: ``gym.make`` kwargs.
        kwargs: Constructor kwargs, already resolved (see ``algorithms.resolve_kwargs``),
            ``policy_kwargs`` included.
        seed: The seed of the model and its env.
        n_envs: SB3 VecEnv size.
        vec_normalize: VecNormalize kwargs, or None.
    """
    return model_build.build_model(
        algo,
        policy,
        env_id,
        env_kwargs,
        kwargs,
        seed=seed,
        n_envs=n_envs,
        vec_normalize=vec_normalize,
        env_wrapper=_guard_observations,
    )


def _model_env(
    algo: str, env_id: str, env_kwargs: dict[str, Any], n_envs: int, seed: int, vec_normalize: Any
) -> Any:
    """What a run builds a model of ``algo`` on (``model_build.model_env``, observations guarded)."""
    return model_build.model_env(
        algo, env_id, env_kwargs, n_envs, seed, vec_normalize, env_wrapper=_guard_observations
    )


def _restore(spec: RunSpec, ckpt: Checkpoint) -> Any:
    """The model of a checkpoint, on an env built as the run built it (VecNormalize from the checkpoint)."""
    pre = spec.pretrain
    if ckpt.phase.name == "pretrain" and pre is not None:
        algo, env_kwargs = pre.algo, pre.env_kwargs
    else:
        algo, env_kwargs = spec.algo, spec.env_kwargs
    env = _model_env(algo, spec.env_id, env_kwargs, spec.n_envs, spec.seed, None)
    return checkpoints.load_model(ckpt, algos.resolve_algorithm(algo), env)


def _learn(model: Any, max_steps: int | None, callback: Any, resumed: bool = False) -> str:
    """``model.learn`` up to ``max_steps`` (None: unbounded), BudgetExhausted a normal stop.

    A model resumed from a checkpoint goes on (``reset_num_timesteps=False``) for what is left,
    so its learning-rate and exploration schedules see the same total as an uninterrupted run.
    On a failure, an ES model's worker processes are stopped. Returns the stop reason.
    """
    total = max_steps or UNBOUNDED_STEPS
    try:
        if resumed:
            total = max(total - int(model.num_timesteps), 0)
        model.learn(
            total_timesteps=total, callback=callback, progress_bar=False, reset_num_timesteps=not resumed
        )
    except BudgetExhausted:
        pass
    except BaseException:
        close_model(model)
        raise
    return callback.stop_reason or "timesteps"


def close_model(model: Any) -> None:
    """Stop an ES model's worker processes (a no-op for models without ``close``).

    A run closes every ES model it made as soon as it is done with it: a worker process left to
    the garbage collector would hold the CPU, memory and the run directory's lock (which it
    inherited when it was forked) after the run ended.
    """
    close = getattr(model, "close", None)
    if callable(close):
        close()


def _pretrain(
    spec: RunSpec,
    pre: PretrainSpec,
    recorder: _Recorder,
    checkpointer: Checkpointer | None = None,
    resume: Checkpoint | None = None,
) -> Any:
    """Train the ES phase (evaluations in phase ``pretrain``) and return the ES model.

    With ``resume`` (a checkpoint of this phase), the ES model goes on from it.
    """
    if resume is not None:
        es = _restore(spec, resume)
    else:
        es = build_model(
            pre.algo,
            pre.policy,
            spec.env_id,
            pre.env_kwargs,
            model_kwargs(pre.hyperparams, pre.policy_kwargs),
            seed=spec.seed,
        )
        if spec.eval["at_start"]:
            recorder.evaluate(es, "pretrain", 0, _obs_transform_of(es))
    cb = _make_callback(
        recorder, Phase("pretrain"), pre.timesteps, pre.seconds, lambda: _obs_transform_of(es), checkpointer
    )
    _learn(es, pre.timesteps, cb, resumed=resume is not None)
    return es


def _transfer(spec: RunSpec, pre: PretrainSpec, es: Any) -> tuple[Any, int]:
    """Build the target model compatible with the ES network, copy the network in, prefill.

    Returns:
        The model and the env steps its replay-buffer prefill took (charged to the run).
    """
    from es_bench.algos import transfer

    kwargs = pretrained_kwargs(
        es, spec.algo, spec.hyperparams, spec.policy_kwargs, fine_tune_defaults=pre.fine_tune_defaults
    )
    model = build_model(
        spec.algo,
        spec.policy,
        spec.env_id,
        spec.env_kwargs,
        kwargs,
        seed=spec.seed,
        n_envs=spec.n_envs,
        vec_normalize=spec.vec_normalize,
    )
    func = {"DQN": transfer.es_to_dqn, "PPO": transfer.es_to_ppo}[spec.algo]
    func(es, model, **pre.transfer)
    prefill = 0
    if pre.prefill_steps:
        prefill = int(
            transfer.prefill_replay_buffer(
                model, pre.prefill_steps, epsilon=pre.prefill_epsilon, seed=spec.seed
            )
        )
    return model, prefill


def _train_budget(spec: RunSpec, phase: Phase) -> tuple[int | None, float | None]:
    """The train phase's step budget (of the model's own steps) and its limit on the run's seconds."""
    budget_steps, max_seconds = spec.budget_timesteps, spec.budget_seconds
    pre = spec.pretrain
    if pre is not None and pre.counts_toward_budget and budget_steps is not None:
        budget_steps = max(budget_steps - phase.offset, 1)
    if max_seconds is not None and pre is not None and not pre.counts_toward_budget:
        max_seconds += phase.pretrain_seconds
    return budget_steps, max_seconds


def _start_training(
    spec: RunSpec,
    recorder: _Recorder,
    checkpointer: Checkpointer | None,
    resume: Checkpoint | None,
) -> tuple[Any, Phase]:
    """The model to train in phase ``train`` and where the run stands (ES phase done, if any)."""
    if resume is not None and resume.phase.name == "train":
        return _restore(spec, resume), resume.phase
    pre = spec.pretrain
    if pre is not None:
        es = _pretrain(spec, pre, recorder, checkpointer, resume)
        model, prefill = _transfer(spec, pre, es)
        # ES phase + transfer + prefill
        phase = Phase("train", int(es.num_timesteps) + prefill, recorder.clock.seconds())
        close_model(es)  # its network now lives in the fine-tuned model
        recorder.evaluate(model, "train", phase.offset, _obs_transform_of(model))
        return model, phase
    model = build_model(
        spec.algo,
        spec.policy,
        spec.env_id,
        spec.env_kwargs,
        model_kwargs(spec.hyperparams, spec.policy_kwargs),
        seed=spec.seed,
        n_envs=spec.n_envs,
        vec_normalize=spec.vec_normalize,
    )
    if spec.eval["at_start"]:
        recorder.evaluate(model, "train", 0, _obs_transform_of(model))
    return model, Phase("train")


def train_run(
    spec: RunSpec,
    recorder: _Recorder,
    checkpointer: Checkpointer | None = None,
    resume: Checkpoint | None = None,
) -> tuple[Any, FinalMetrics]:
    """Train one run (with its ES phase, if any), evaluating on schedule.

    Args:
        spec: The run.
        recorder: Its recorder (with the curve of ``resume`` already in it).
        checkpointer: Takes the run's checkpoints, or None for none.
        resume: The checkpoint to go on from, or None to start from zero.
    """
    clock = recorder.clock
    model, phase = _start_training(spec, recorder, checkpointer, resume)
    offset, pretrain_seconds = phase.offset, phase.pretrain_seconds
    budget_steps, max_seconds = _train_budget(spec, phase)
    cb = _make_callback(
        recorder, phase, budget_steps, max_seconds, lambda: _obs_transform_of(model), checkpointer
    )
    resumed = resume is not None and resume.phase.name == "train"
    reason = _learn(model, budget_steps, cb, resumed=resumed)
    steps = offset + int(model.num_timesteps)
    if not recorder.points or recorder.points[-1].timesteps != steps:
        recorder.evaluate(model, "train", steps, _obs_transform_of(model))
    last = recorder.points[-1]
    curve = recorder.points
    recorder.read_load()
    final = FinalMetrics(
        run_id=spec.run_id,
        final_return_mean=last.return_mean,
        final_return_std=last.return_std,
        timesteps=steps,
        seconds=last.seconds,
        cpu_seconds=last.cpu_seconds,
        wall_seconds=clock.wall_seconds(),
        pretrain_timesteps=offset,
        pretrain_seconds=pretrain_seconds,
        auc_steps=metrics.normalized_auc([p.timesteps for p in curve], [p.return_mean for p in curve]),
        auc_seconds=metrics.normalized_auc([p.seconds for p in curve], [p.return_mean for p in curve]),
        n_evals=len(curve),
        stop_reason=reason,
        cpu_wall_ratio=cpu_wall_ratio(last.cpu_seconds, last.seconds),
        load_average=max(recorder.load_readings, default=None),
    )
    return model, final


def _warm_imports(spec: RunSpec) -> None:
    """Import everything a run needs before its clock starts.

    torch optimizers import ``torch._dynamo`` on first construction (2-3 s): without this, the
    first run of each process would be charged for it.
    """
    import stable_baselines3.common.env_util
    import stable_baselines3.common.vec_env  # noqa: F401
    import torch._dynamo  # noqa: F401

    import es_bench.envs.sb3_vec_env

    algos.resolve_algorithm(spec.algo)
    if spec.pretrain is not None:
        algos.resolve_algorithm(spec.pretrain.algo)
        import es_bench.algos.transfer  # noqa: F401


class RunRecorder(Protocol):
    """Where a run's rows go: the run directory's :class:`Store`, or a stand-in that relays them.

    The Ray executor's tasks record through a relay to the driver, which alone writes the
    store (:class:`~es_bench.protocols.execution.ray_executor.RelayStore`).
    """

    def claim_run(self, run_id: str, session_id: int | None) -> int:
        """Start a new attempt of the run; return its number."""

    def add_eval(self, run_id: str, attempt: int, point: CurvePoint) -> None:
        """Record one evaluation of the attempt."""

    def finish_run(
        self, run_id: str, attempt: int, final: FinalMetrics, thresholds: Sequence[ThresholdRecord]
    ) -> None:
        """Record the final row and the thresholds, and mark the run finished."""

    def fail_run(self, run_id: str, attempt: int, error: str) -> None:
        """Mark the attempt failed with its error."""

    def close(self) -> None:
        """Release what the recorder holds."""


def execute_run(
    spec: RunSpec,
    run_dir: str | Path,
    session_id: int | None,
    progress: ProgressFn | None = None,
    store: RunRecorder | None = None,
    faults: FaultSettings | None = None,
    on_stuck: Callable[[str], None] | None = None,
) -> RunOutcome:
    """Execute one run and record it in the run directory's store.

    Never raises for a failure inside the run: the run is marked ``failed`` instead (a hang
    or an overrun caught by the watchdog included). A :class:`StoreError` (the store cannot be
    written: a full disk, ...) is raised, the run left ``running``: it stops the whole
    ``es-bench run``, whose next invocation resumes the run.

    Args:
        spec: The run.
        run_dir: The run directory (models are saved under ``run_dir/models``, checkpoints
            under ``run_dir/checkpoints``).
        session_id: The ``es-bench run`` session claiming the run.
        progress: Receives progress events (and heartbeats, ``"event": "heartbeat"``), if given.
        store: Where the rows go (default: the store of ``run_dir``, opened here). It is
            closed when the run ends. Checkpoints are taken only with a :class:`Store` (a
            relay's scratch directory would not outlive the task).
        faults: Timeouts and checkpoints (default: :meth:`FaultSettings.from_env`).
        on_stuck: Called by the run's watchdog when the run ignores it (see
            :class:`~es_bench.protocols.execution.faults.Watchdog`), or None.
    """
    faults = FaultSettings.from_env() if faults is None else faults
    store = Store(run_dir) if store is None else store
    try:
        keep = faults.checkpoint_every_seconds is not None and isinstance(store, Store)
        resume = checkpoints.resumable(run_dir, spec.run_id, store) if keep else None
        try:
            attempt = store.claim_run(spec.run_id, session_id)
        except StaleAttemptError:
            return RunOutcome(spec.run_id, spec.label, "skipped")
        if resume is not None:
            checkpoints.rewrite_curve(store, resume, attempt)
        elif keep:
            checkpoints.discard(run_dir, spec.run_id)  # an unusable one: start from zero
        _start_event(spec, progress, resume)
        return _attempt(spec, run_dir, store, attempt, progress, faults, resume, keep, on_stuck)
    finally:
        store.close()


def with_tensorboard_log(spec: RunSpec, run_dir: str | Path) -> RunSpec:
    """``spec`` with ``tensorboard_log=RUN_DIR/tensorboard/<run_id>`` for its models, when it asks for it.

    With ``executor.tensorboard`` (``spec.tensorboard``), each model of the run (the ES phase
    and the fine-tuned model too) writes SB3's TensorBoard event files there, unless its
    hyperparameters name a ``tensorboard_log`` of their own. The run id is unchanged: it was
    computed from the protocol, and ``tensorboard`` is not part of it.
    """
    if not spec.tensorboard:
        return spec
    import torch.utils.tensorboard  # noqa: F401  (imported here, before the run's clock starts)

    log = {"tensorboard_log": str(Path(run_dir) / "tensorboard" / spec.run_id)}
    pre = spec.pretrain
    if pre is not None:
        pre = replace(pre, hyperparams={**log, **pre.hyperparams})
    return replace(spec, hyperparams={**log, **spec.hyperparams}, pretrain=pre)


def _start_event(spec: RunSpec, progress: ProgressFn | None, resume: Checkpoint | None) -> None:
    if progress is not None:
        progress(
            {
                "event": "start",
                "run_id": spec.run_id,
                "label": spec.label,
                "budget_steps": spec.budget_timesteps,
                "budget_seconds": spec.budget_seconds,
                "resumed_from": None if resume is None else resume.run_steps,
            }
        )


def _attempt(
    spec: RunSpec,
    run_dir: str | Path,
    store: RunRecorder,
    attempt: int,
    progress: ProgressFn | None,
    faults: FaultSettings,
    resume: Checkpoint | None,
    keep: bool,
    on_stuck: Callable[[str], None] | None = None,
) -> RunOutcome:
    """Train, evaluate and record one claimed attempt; a failure is recorded, not raised."""
    resumed_from = None if resume is None else resume.run_steps
    evaluator = model = None
    try:
        spec = with_tensorboard_log(spec, run_dir)
        _warm_imports(spec)  # imports are not training time
        heartbeat = Heartbeat(spec.run_id, progress)
        with Watchdog(heartbeat, faults, on_stuck):
            ev = spec.eval
            evaluator = PolicyEvaluator(
                spec.env_id,
                spec.eval_env_kwargs,
                episodes=ev["episodes"],
                deterministic=ev["deterministic"],
                max_episode_steps=ev["max_episode_steps"],
                seed=eval_seed(spec.seed),
            )
            clock = TrainingClock(None if resume is None else resume.clock)
            recorder = _Recorder(
                spec, store, attempt, clock, evaluator, EvalTimer.from_schedule(ev), progress, heartbeat
            )
            if resume is not None:
                recorder.resume_from(resume)
            recorder.read_load()
            checkpointer = None
            if keep:
                every = float(faults.checkpoint_every_seconds)  # type: ignore[arg-type]
                checkpointer = Checkpointer(run_dir, spec.run_id, attempt, every, recorder, resume)
            model, final = train_run(spec, recorder, checkpointer, resume)
        if spec.save_models:
            models = Path(run_dir) / "models"
            models.mkdir(parents=True, exist_ok=True)
            model.save(models / f"{spec.run_id}.zip")
        thresholds = crossing_records(
            metrics.thresholds_from_curve(spec.run_id, recorder.points, spec.thresholds),
            recorder.points,
            spec.trivial_return,
        )
        store.finish_run(spec.run_id, attempt, final, thresholds)
        if keep:
            checkpoints.discard(run_dir, spec.run_id)
        return RunOutcome(
            spec.run_id,
            spec.label,
            "finished",
            final.final_return_mean,
            final.seconds,
            final.timesteps,
            attempt=attempt,
            resumed_from=resumed_from,
        )
    except (StaleAttemptError, StoreError):
        # the store cannot be written (a full disk, ...): not this run's failure, and no other
        # run could record either; the run stays 'running' and es-bench run stops (exit 2)
        raise
    except (Exception, RunTimeout) as exc:  # any failure inside a run: record it, let the others go on
        again = retryable(exc)
        if keep and not again:  # a retry would fail the same way: the next one starts from zero
            checkpoints.discard(run_dir, spec.run_id)
        message = " ".join(f"{type(exc).__name__}: {exc}".split())
        store.fail_run(spec.run_id, attempt, message + "\n" + traceback.format_exc())
        return RunOutcome(
            spec.run_id,
            spec.label,
            "failed",
            error=message,
            attempt=attempt,
            retryable=again,
            resumed_from=resumed_from,
        )
    finally:
        close_model(model)
        if evaluator is not None:
            evaluator.close()
