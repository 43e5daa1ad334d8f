"""What SB3 callbacks cost ``ESAlgo.learn`` on FlappyBird-v0: per-step vs per-generation dispatch.

Three ways to run the same generations (same seed, same work):

* ``none``: no callback but the generation counter that stops ``learn`` (marked per generation);
* ``per_step``: plus an ``EvalCallback`` and a ``CheckpointCallback`` (frequencies too large to
  fire, so only the dispatch is timed), called once per lockstep step before the update;
* ``per_generation``: the same two callbacks marked ``per_generation``, called once per generation;
* ``progress``: ``none`` plus a per-generation callback with a rollout-progress hook
  (``es_bench_on_rollout_progress``, what the protocol runner's callback has): the rollouts look
  at the clock every 8 lockstep steps and report about once a second.

Runs are interleaved (the order rotates every repeat), in one process; prints the median seconds,
the ratios to ``none`` and, for ``per_step``, the share of ``learn`` spent dispatching (timed
inside ``learn``: the per-step calls and the snapshot that lets a ``False`` undo a generation),
which a loaded machine disturbs less than the ratio::

    python benchmarks/callback_dispatch.py --repeats 5 --generations 30 --populations 16 256 1024
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

import es_bench  # noqa: F401  (registers FlappyBird-v0)
from es_bench.algos import ESAlgo
from es_bench.algos.callbacks import per_generation

NEVER = 10**12


class Generations(BaseCallback):
    """Stops ``learn`` after ``n`` generations and counts the per-step calls it would have had."""

    es_bench_per_generation = True

    def __init__(self, n: int) -> None:
        super().__init__()
        self.n = n
        self.lockstep_steps = 0

    def _on_step(self) -> bool:
        self.lockstep_steps += int(self.locals["result"].lengths.max())
        return self.model._n_updates < self.n


class Progress(BaseCallback):
    """A per-generation callback that only hears of each generation while it plays."""

    es_bench_per_generation = True

    def __init__(self) -> None:
        super().__init__()
        self.reports = 0

    def _on_step(self) -> bool:
        return True

    def es_bench_on_rollout_progress(self, num_timesteps: int) -> None:
        self.reports += 1


def run(mode: str, population: int, generations: int, tmp: str) -> tuple[float, float, int, int]:
    """``learn`` for ``generations`` generations: (seconds, dispatch seconds, env steps, lockstep steps)."""
    model = ESAlgo("MlpPolicy", "FlappyBird-v0", population_size=population, sigma=0.05,
                   learning_rate=0.005, seed=0, backend="serial")
    stop = Generations(generations)
    callbacks: list[BaseCallback] = [stop]
    if mode == "progress":
        callbacks.append(Progress())
    elif mode != "none":
        watch = [EvalCallback(gym.make("FlappyBird-v0"), eval_freq=NEVER, verbose=0),
                 CheckpointCallback(save_freq=NEVER, save_path=tmp)]
        callbacks += [per_generation(c) for c in watch] if mode == "per_generation" else watch
    model._get_backend()  # the lanes are built before the clock starts
    dispatch = [0.0]
    for name in ("_replay_steps", "_rewind_point"):
        setattr(model, name, _timed(getattr(model, name), dispatch))
    t0 = time.perf_counter()
    model.learn(10**12, callback=callbacks, log_interval=None)
    seconds = time.perf_counter() - t0
    model.close()
    return seconds, dispatch[0], model.num_timesteps, stop.lockstep_steps


def _timed(method, total: list[float]):
    def timed(*args):
        t0 = time.perf_counter()
        try:
            return method(*args)
        finally:
            total[0] += time.perf_counter() - t0

    return timed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--populations", type=int, nargs="+", default=[16, 256, 1024])
    parser.add_argument("--tmp", default="/tmp/es_bench_callback_dispatch")
    args = parser.parse_args()
    modes = ("none", "per_step", "per_generation", "progress")
    print(f"{'population':>10} {'mode':>15} {'median s':>9} {'ratio':>6} {'dispatch':>8} "
          f"{'us/step':>7} {'env steps':>9} {'lockstep':>8}")
    for pop in args.populations:
        times: dict[str, list[float]] = {m: [] for m in modes}
        shares: list[float] = []
        per_step_us: list[float] = []
        info: dict[str, tuple[int, int]] = {}
        run("none", pop, 2, args.tmp)  # warm-up (imports, first-call costs)
        for r in range(args.repeats):
            for mode in modes[r % len(modes):] + modes[: r % len(modes)]:
                seconds, dispatch, steps, lockstep = run(mode, pop, args.generations, args.tmp)
                times[mode].append(seconds)
                info[mode] = (steps, lockstep)
                if mode == "per_step":
                    shares.append(dispatch / seconds)
                    per_step_us.append(1e6 * dispatch / lockstep)
        base = statistics.median(times["none"])
        for mode in modes:
            med = statistics.median(times[mode])
            steps, lockstep = info[mode]
            share = f"{100 * statistics.median(shares):.2f}%" if mode == "per_step" else ""
            us = f"{statistics.median(per_step_us):.1f}" if mode == "per_step" else ""
            print(f"{pop:>10} {mode:>15} {med:>9.3f} {med / base:>6.3f} {share:>8} {us:>7} "
                  f"{steps:>9} {lockstep:>8}")


if __name__ == "__main__":
    main()
