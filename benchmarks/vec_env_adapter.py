"""SB3 VecEnv throughput on FlappyBird-v0: the native adapter against make_vec_env's DummyVecEnv.

Measures, on one core:

1. ``VecEnv.step`` alone (a seeded random policy, 10% flaps, actions precomputed) at 64 and 256
   envs for SB3's ``make_vec_env`` (a DummyVecEnv of Monitor-wrapped scalar envs), for
   :class:`es_bench.envs.sb3_vec_env.NativeVecEnv` (what ``make_sb3_vec_env`` and the protocols
   use) and, for reference, for the native Gymnasium vector env alone (``gym.make_vec``, same-step
   autoreset, no SB3 infos);
2. SB3 PPO ``learn`` at 256 envs on each VecEnv (MLP 64x64 Tanh, ``n_steps=32`` so 8192 steps a
   rollout, ``batch_size=2048``, ``n_epochs=4``, CPU, one torch thread), with the share of the
   time spent in ``VecEnv.step``.

Each number is the median of ``--repeats`` runs; the two VecEnvs give the same PPO model (see
tests/envs/test_sb3_vec_env.py), so only the time differs. Usage::

    taskset -c 1 python benchmarks/vec_env_adapter.py [--repeats 5] [--seconds 2] [--ppo-steps 98304]

Prints a markdown table (and the command and versions above it).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

import es_bench  # noqa: F401  registers FlappyBird-v0
from es_bench.envs.sb3_vec_env import NativeVecEnv, make_sb3_vec_env

ENV_ID = "FlappyBird-v0"
SIZES = (64, 256)
PPO_ENVS = 256
PPO_KWARGS: dict[str, Any] = {
    "n_steps": 32,
    "batch_size": 2048,
    "n_epochs": 4,
    "policy_kwargs": {"net_arch": [64, 64], "activation_fn": th.nn.Tanh},
    "device": "cpu",
}


class _StepTimer(VecEnvWrapper):
    """Adds up the seconds spent in the wrapped VecEnv's ``step_wait`` and ``reset``."""

    def __init__(self, venv: VecEnv):
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self) -> Any:
        t0 = time.perf_counter()
        obs = self.venv.reset()
        self.seconds += time.perf_counter() - t0
        return obs

    def step_wait(self) -> Any:
        t0 = time.perf_counter()
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - t0
        return out


def _sb3(native: bool) -> Callable[[int], VecEnv]:
    if native:
        return lambda n: make_sb3_vec_env(ENV_ID, n_envs=n, seed=0)
    return lambda n: make_vec_env(ENV_ID, n_envs=n, seed=0)


def step_rate(kind: str, n: int, seconds: float) -> float:
    """Env steps per second of ``kind``'s ``step`` with ``n`` envs (random actions)."""
    rng = np.random.default_rng(0)
    actions = (rng.random((64, n)) < 0.1).astype(np.int64)
    if kind == "vector":
        venv = gym.make_vec(
            ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode="SameStep"
        )
        venv.reset(seed=0)
        step = venv.step
    else:
        venv = _sb3(kind == "native")(n)
        assert isinstance(venv, NativeVecEnv) == (kind == "native")
        venv.reset()
        step = venv.step
    for i in range(20):  # warm up
        step(actions[i % 64])
    steps, i, t0 = 0, 0, time.perf_counter()
    while True:
        for _ in range(20):
            step(actions[i % 64])
            i += 1
        steps += 20 * n
        elapsed = time.perf_counter() - t0
        if elapsed > seconds:
            break
    venv.close()
    return steps / elapsed


def ppo_rate(native: bool, total: int) -> tuple[float, float]:
    """PPO ``learn`` env steps per second at 256 envs, and the share of it in the VecEnv."""
    venv = _StepTimer(_sb3(native)(PPO_ENVS))
    model = PPO("MlpPolicy", venv, seed=0, verbose=0, **PPO_KWARGS)
    model.learn(PPO_ENVS * PPO_KWARGS["n_steps"])  # warm up (torch's first optimizer step)
    venv.seconds = 0.0
    t0 = time.perf_counter()
    model.learn(total)
    elapsed = time.perf_counter() - t0
    steps = model.num_timesteps
    venv.close()
    return steps / elapsed, venv.seconds / elapsed


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):,.0f} ({min(values):,.0f} - {max(values):,.0f})"


def main(argv: list[str] | None = None) -> None:
    """Run the measurements and print the markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=2.0, help="seconds per step measurement")
    parser.add_argument("--ppo-steps", type=int, default=12 * PPO_ENVS * PPO_KWARGS["n_steps"])
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    cores = sorted(os.sched_getaffinity(0))
    print(f"command: {' '.join(['python', *sys.argv])}")
    print(
        f"cores {cores} of {os.cpu_count()}; {platform.processor() or platform.machine()}; Python "
        f"{platform.python_version()}, NumPy {np.__version__}, Gymnasium {gym.__version__}, "
        f"SB3 {stable_baselines3.__version__}, torch {th.__version__}; {args.repeats} repeats"
    )

    rates: dict[tuple[str, int], list[float]] = {}
    for _ in range(args.repeats):  # interleaved, so that drifts in machine load hit all alike
        for n in SIZES:
            for kind in ("dummy", "native", "vector"):
                rates.setdefault((kind, n), []).append(step_rate(kind, n, args.seconds))
    ppo: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
    for _ in range(args.repeats):
        for native in (False, True):
            ppo[native].append(ppo_rate(native, args.ppo_steps))

    print()
    print(
        "| measurement | envs | DummyVecEnv (make_vec_env) | NativeVecEnv (adapter) | ratio | "
        "native vector env alone |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for n in SIZES:
        d, a, v = rates["dummy", n], rates["native", n], rates["vector", n]
        print(
            f"| `VecEnv.step`, env steps/s | {n} | {_median(d)} | {_median(a)} | "
            f"{statistics.median(a) / statistics.median(d):.1f}x | {_median(v)} |"
        )
    d = [r for r, _ in ppo[False]]
    a = [r for r, _ in ppo[True]]
    share_d = statistics.median(s for _, s in ppo[False])
    share_a = statistics.median(s for _, s in ppo[True])
    print(
        f"| PPO `learn`, env steps/s | {PPO_ENVS} | {_median(d)} | {_median(a)} | "
        f"{statistics.median(a) / statistics.median(d):.2f}x | |"
    )
    print(f"| PPO `learn`, share in `VecEnv.step` | {PPO_ENVS} | {share_d:.0%} | {share_a:.0%} | | |")


if __name__ == "__main__":
    main()
