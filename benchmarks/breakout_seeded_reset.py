"""What the kept seeded ROM loads (``SeededLoads``) save Breakout: per reset and per ES generation.

Two measurements, each with the cache off (``SeededLoads(max_states=0)``: every seeded reset
loads the ROM, as before) and on (the default), interleaved, in one process:

* ``reset``: seeded resets of one ``es_bench/BreakoutRAM-v0`` env cycling through 5 seeds (what
  a lane meets), and unseeded resets for scale; median milliseconds per reset;
* ``es``: ESAlgo generations on ``es_bench/BreakoutRAM-v0`` with ``auto_serve`` and the
  campaign's settings (population 50, 5 episodes each, sigma 0.2, a 256x256 MLP, serial
  backend): median seconds per generation, env steps per second, and whether both ways end
  with the same parameters (they must: the restored emulator plays as a loaded one).

::

    python benchmarks/breakout_seeded_reset.py --repeats 3 --generations 2
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.utils import set_random_seed

import es_bench  # noqa: F401  (registers the Breakout ids)
from es_bench.algos import ESAlgo
from es_bench.envs.atari import BREAKOUT_RAM_ID, SeededLoads
from es_bench.envs.atari import scalar as atari_scalar

MODES = {"loads": 0, "kept": 64}
#: Per mode, one (first column, second column) sample per repeat.
Samples = dict[str, list[tuple[float, float]]]


def use(mode: str) -> SeededLoads:
    """Install a fresh cache for ``mode`` (``loads``: off, ``kept``: on) and return it."""
    loads = SeededLoads(max_states=MODES[mode])
    atari_scalar.SEEDED_LOADS = loads
    return loads


def time_resets(mode: str, resets: int) -> tuple[float, float]:
    """Median ms of a seeded reset (5 seeds in turn) and of an unseeded one."""
    use(mode)
    env = gym.make(BREAKOUT_RAM_ID, auto_serve=True)
    seeded, unseeded = [], []
    for i in range(resets):
        t0 = time.perf_counter()
        env.reset(seed=i % 5)
        seeded.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        env.reset()
        unseeded.append(time.perf_counter() - t0)
    env.close()
    return statistics.median(seeded) * 1e3, statistics.median(unseeded) * 1e3


def time_es(mode: str, generations: int) -> tuple[float, float, np.ndarray]:
    """Seconds per generation, env steps per second and the final parameters."""
    use(mode)
    set_random_seed(0)
    model = ESAlgo(
        "MlpPolicy",
        gym.make(BREAKOUT_RAM_ID, auto_serve=True).spec,
        population_size=50,
        sigma=0.2,
        learning_rate=0.01,
        episodes_per_candidate=5,
        fitness_shaping="zscore",
        optimizer="sgd",
        momentum=0.0,
        normalize_observations=True,
        max_episode_steps=10_000,
        backend="serial",
        policy_kwargs={"net_arch": [256, 256], "activation_fn": th.nn.ReLU},
        seed=0,
    )
    model.learn(1)  # builds the lanes and plays one generation (not timed)
    steps0, t0 = model.num_timesteps, time.perf_counter()
    for _ in range(generations):
        model.learn(1, reset_num_timesteps=False)
    seconds = time.perf_counter() - t0
    params = th.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy().copy()
    return seconds / generations, (model.num_timesteps - steps0) / seconds, params


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--resets", type=int, default=40)
    parser.add_argument("--generations", type=int, default=2)
    args = parser.parse_args()
    if min(args.repeats, args.resets, args.generations) < 1:
        parser.error("--repeats, --resets and --generations must each be at least 1")
    th.set_num_threads(1)

    resets: Samples = {m: [] for m in MODES}
    for mode in interleaved(args.repeats):
        resets[mode].append(time_resets(mode, args.resets))
    show("reset (ms, median of repeats)", ("seeded", "unseeded"), resets, "seeded reset")

    es: Samples = {m: [] for m in MODES}
    final: dict[str, np.ndarray] = {}
    for mode in interleaved(args.repeats):
        seconds, rate, params = time_es(mode, args.generations)
        es[mode].append((seconds, rate))
        final.setdefault(mode, params)
        assert np.array_equal(final[mode], params), f"{mode}: repeats differ"
    show("ES generation (median of repeats)", ("s/generation", "env steps/s"), es, "generation time")
    same = np.array_equal(final["loads"], final["kept"])
    print(f"  same parameters after {1 + args.generations} generations: {same}")


def interleaved(repeats: int) -> list[str]:
    """The modes, ``repeats`` times, the order turning every repeat."""
    names = list(MODES)
    return [m for r in range(repeats) for m in names[r % 2 :] + names[: r % 2]]


def show(title: str, columns: tuple[str, str], samples: Samples, what: str) -> None:
    """Print the medians of both columns per mode and the first column's ratio, loads / kept."""
    print(f"{title:<36}{columns[0]:>14}{columns[1]:>14}")
    medians = {m: [statistics.median(col) for col in zip(*rows, strict=True)] for m, rows in samples.items()}
    for mode, (first, second) in medians.items():
        print(f"  {mode:<34}{first:14.2f}{second:14.2f}")
    print(f"  {what}, loads / kept: {medians['loads'][0] / medians['kept'][0]:.2f}x")

if __name__ == "__main__":
    main()
