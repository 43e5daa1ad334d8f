"""ESAlgo against its peers, measured side by side in one run.

Sections (each can be selected with ``--only``):

* ``cheetah``: HalfCheetah-v5, MLP 4x32, population 16, one core (one process, one thread):
  env steps per second of ESAlgo vs sb3-contrib ARS (same network and population) vs EvoTorch
  GymNE + PGPE vs a bare ``env.step`` loop with a fixed action;
* ``flappy``: the paper's Flappy Bird ES budget (population 16, sigma 0.05, lr 0.005, 64x64
  Tanh, 1000 generations) on one core: wall time, and the time / env steps until the
  unperturbed policy reaches 25% of the optimal return (evaluated every 10 generations on 5
  fixed seeds; the evaluation is not charged to the clock);
* ``scaling``: the processes backend on 2 workers vs the serial backend, HalfCheetah.

Every contender is timed ``--repeats`` times, interleaved, and the table reports medians and
ratios measured in the same run. Run from the repository root::

    python benchmarks/es_peers.py --repeats 3 --out benchmarks/results/es_peers.json
"""

# ruff: noqa: E402  (thread-count variables must be set before numpy and torch load)
from __future__ import annotations

import os

# One core: single-threaded BLAS / OpenMP for every contender (set before numpy/torch load).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import es_bench
from es_bench.algos import ESAlgo
from es_bench.algos.callbacks import per_generation

CHEETAH = "HalfCheetah-v5"
NET = [32, 32, 32, 32]
POP = 16


def load_average() -> float:
    return os.getloadavg()[0]


# --------------------------------------------------------------------------- HalfCheetah
def bare_env_steps(steps: int) -> float:
    """Env steps/s of a bare ``env.step`` loop with a fixed (zero) action."""
    env = gym.make(CHEETAH)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def esalgo_profile(generations: int, backend: str = "serial", n_workers: int | None = 1) -> dict:
    """Time ``ESAlgo.learn`` on HalfCheetah (whole generations, update included).

    Returns env steps/s plus CPU seconds: of the master process, summed over evaluators, and
    of the slowest evaluator per generation (the critical path of a parallel generation).
    """
    model = ESAlgo("MlpPolicy", CHEETAH, population_size=POP, sigma=0.05, learning_rate=0.01,
                   seed=0, backend=backend, n_workers=n_workers, policy_kwargs={"net_arch": NET})
    model.learn(POP * 1000)  # warm-up generation (starts workers, first-step checks)
    stop = model._n_updates + generations
    steps0 = model.num_timesteps
    cpu = {"eval": 0.0, "critical": 0.0}
    finish_generation = model._finish_generation

    def timed(pending):
        result = finish_generation(pending)
        cpu["eval"] += result.cpu_seconds
        cpu["critical"] += result.critical_cpu_seconds
        return result

    model._finish_generation = timed
    c0, t0 = time.process_time(), time.perf_counter()
    model.learn(10**9, callback=per_generation(lambda _l, _g: model._n_updates < stop),
                reset_num_timesteps=False)
    dt, master_cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = model.num_timesteps - steps0
    model.close()
    return {"steps_per_s": steps / dt, "env_steps": steps, "wall_s": dt, "master_cpu_s": master_cpu,
            "eval_cpu_s": cpu["eval"], "critical_eval_cpu_s": cpu["critical"]}


def esalgo_steps(generations: int, backend: str = "serial", n_workers: int | None = 1) -> float:
    """Env steps/s of ``ESAlgo.learn`` (see :func:`esalgo_profile`)."""
    return esalgo_profile(generations, backend, n_workers)["steps_per_s"]


def ars_steps(generations: int) -> float:
    """Env steps/s of sb3-contrib ARS with the same network and population (8 deltas x 2)."""
    from sb3_contrib import ARS

    model = ARS("MlpPolicy", CHEETAH, n_delta=POP // 2, seed=0,
                policy_kwargs={"net_arch": NET, "activation_fn": nn.Tanh})
    model.learn(POP * 1000)  # warm-up
    steps0 = model.num_timesteps
    t0 = time.perf_counter()
    model.learn(generations * POP * 1000, reset_num_timesteps=False)
    dt = time.perf_counter() - t0
    return (model.num_timesteps - steps0) / dt


def evotorch_steps(generations: int) -> float:
    """Env steps/s of EvoTorch GymNE + PGPE (same network, population 16, one process)."""
    from evotorch.algorithms import PGPE
    from evotorch.neuroevolution import GymNE

    net = " >> ".join(
        ["Linear(obs_length, 32)", "Tanh()"]
        + ["Linear(32, 32)", "Tanh()"] * 3
        + ["Linear(32, act_length)"]
    )
    problem = GymNE(env=CHEETAH, network=net, observation_normalization=True, num_actors=0)
    searcher = PGPE(problem, popsize=POP, center_learning_rate=0.01, stdev_learning_rate=0.1,
                    stdev_init=0.05, optimizer="adam")
    searcher.step()  # warm-up
    steps0 = problem.interaction_count
    t0 = time.perf_counter()
    for _ in range(generations):
        searcher.step()
    dt = time.perf_counter() - t0
    return (problem.interaction_count - steps0) / dt


def run_cheetah(repeats: int, generations: int) -> dict[str, Any]:
    torch.set_num_threads(1)
    contenders: dict[str, Callable[[], float]] = {
        "bare env.step (fixed action)": lambda: bare_env_steps(generations * POP * 1000 // 4),
        "ESAlgo (serial)": lambda: esalgo_steps(generations),
        "sb3-contrib ARS": lambda: ars_steps(max(1, generations // 2)),
        "EvoTorch GymNE+PGPE": lambda: evotorch_steps(max(1, generations // 2)),
    }
    samples: dict[str, list[float]] = {k: [] for k in contenders}
    loads = []
    for r in range(repeats):
        for name, fn in contenders.items():
            loads.append(load_average())
            samples[name].append(fn())
            print(f"  cheetah repeat {r}: {name}: {samples[name][-1]:,.0f} steps/s", flush=True)
    med = {k: statistics.median(v) for k, v in samples.items()}
    es = med["ESAlgo (serial)"]
    return {
        "samples": samples,
        "median": med,
        "ratios": {
            "ESAlgo / ARS": es / med["sb3-contrib ARS"],
            "ESAlgo / EvoTorch": es / med["EvoTorch GymNE+PGPE"],
            "ESAlgo / bare env.step": es / med["bare env.step (fixed action)"],
        },
        "load_average": loads,
    }


# --------------------------------------------------------------------------- Flappy
def center_return(model: ESAlgo, seeds: range) -> float:
    env = gym.make("FlappyBird-v0")
    total = 0.0
    for s in seeds:
        obs, _ = env.reset(seed=s)
        done = False
        while not done:
            action, _ = model.predict(obs)
            obs, r, term, trunc, _ = env.step(action)
            total += r
            done = term or trunc
    return total / len(seeds)


def run_flappy_once(seed: int, generations: int, eval_every: int) -> dict[str, Any]:
    from stable_baselines3.common.callbacks import BaseCallback

    from es_bench.envs.reference import threshold_return

    threshold = threshold_return("FlappyBird-v0", 0.25)

    class Clock(BaseCallback):
        es_bench_per_generation = True  # once per generation, after the update

        def __init__(self) -> None:
            super().__init__()
            self.paused = 0.0
            self.reached: dict[str, float] | None = None
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            g = self.model._n_updates
            if self.reached is None and g % eval_every == 0:
                t_pause = time.perf_counter()
                ret = center_return(self.model, range(10_000, 10_005))
                if ret >= threshold:
                    self.reached = {
                        "generation": g,
                        "seconds": t_pause - self.t0 - self.paused,
                        "env_steps": self.model.num_timesteps,
                        "center_return": ret,
                    }
                self.paused += time.perf_counter() - t_pause
            return g < generations

    model = ESAlgo("MlpPolicy", "FlappyBird-v0", population_size=16, sigma=0.05,
                   learning_rate=0.005, seed=seed, backend="serial")
    idle = [0]
    finish_generation = model._finish_generation

    def counted(pending):
        result = finish_generation(pending)
        idle[0] += result.idle_steps
        return result

    model._finish_generation = counted
    clock = Clock()
    model.learn(10**10, callback=clock, log_interval=None)
    wall = time.perf_counter() - clock.t0 - clock.paused
    lockstep = (model.num_timesteps + idle[0]) // 16
    return {
        "seed": seed,
        "generations": model._n_updates,
        "wall_seconds": wall,
        "env_steps": model.num_timesteps,
        "lockstep_steps": lockstep,
        "us_per_lockstep_step": 1e6 * wall / lockstep,
        "threshold": threshold,
        "reached": clock.reached,
        "final_center_return": center_return(model, range(10_000, 10_010)),
    }


def flappy_vector_step_us(steps: int = 20_000) -> float:
    """Microseconds per ``step`` of the bare native 16-lane Flappy vector env (fixed action)."""
    from es_bench.algos.lanes import make_native

    env = make_native(gym.spec("FlappyBird-v0"), 16)
    env.reset(seed=list(range(16)))
    flap = np.zeros(16, dtype=np.int64)
    t0 = time.perf_counter()
    for i in range(steps):
        flap[:] = i % 6 == 0  # flap every 6th step: birds stay alive for a while
        env.step(flap)
    return 1e6 * (time.perf_counter() - t0) / steps


def run_flappy(seeds: list[int], generations: int, eval_every: int) -> dict[str, Any]:
    torch.set_num_threads(1)
    bare_us = [flappy_vector_step_us() for _ in range(3)]
    runs = []
    for s in seeds:
        runs.append(run_flappy_once(s, generations, eval_every))
        print(f"  flappy seed {s}: {runs[-1]}", flush=True)
    reached = [r["reached"] for r in runs if r["reached"] is not None]
    return {
        "bare_vector_step_us": statistics.median(bare_us),
        "runs": runs,
        "median_wall_seconds": statistics.median(r["wall_seconds"] for r in runs),
        "median_seconds_to_25pct": statistics.median(r["seconds"] for r in reached) if reached else None,
        "median_steps_to_25pct": statistics.median(r["env_steps"] for r in reached) if reached else None,
        "runs_reaching_25pct": f"{len(reached)}/{len(runs)}",
    }


# --------------------------------------------------------------------------- scaling
def run_scaling(repeats: int, generations: int) -> dict[str, Any]:
    """Processes backend (2 workers) vs serial on HalfCheetah.

    Besides the wall-clock ratio (which needs two otherwise idle cores to mean anything), the
    CPU-time ratio ``serial CPU / (slowest worker CPU + master CPU)`` per run is the speed-up
    the same work gives when both cores are free: it shows whether splitting the population
    adds work (it should not) and how much the master's serial part costs.
    """
    torch.set_num_threads(1)
    serial, procs, loads = [], [], []
    for r in range(repeats):
        loads.append(load_average())
        serial.append(esalgo_profile(generations, "serial"))
        procs.append(esalgo_profile(generations, "processes", n_workers=2))
        print(f"  scaling repeat {r}: serial {serial[-1]}, 2 workers {procs[-1]}", flush=True)
    wall_ratio = statistics.median(p["steps_per_s"] for p in procs) / statistics.median(
        s["steps_per_s"] for s in serial)
    cpu_ratios = [
        (s["master_cpu_s"] / s["env_steps"])
        / ((p["critical_eval_cpu_s"] + p["master_cpu_s"]) / p["env_steps"])
        for s, p in zip(serial, procs, strict=True)
    ]
    return {
        "serial": serial,
        "processes_2": procs,
        "median_wall_ratio": wall_ratio,
        "median_cpu_critical_path_ratio": statistics.median(cpu_ratios),
        "load_average": loads,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--generations", type=int, default=4, help="HalfCheetah generations per timing")
    parser.add_argument("--flappy-seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--flappy-generations", type=int, default=1000)
    parser.add_argument("--eval-every", type=int, default=10)
    parser.add_argument("--only", choices=["cheetah", "flappy", "scaling"], nargs="+",
                        default=["cheetah", "flappy", "scaling"])
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    args = parser.parse_args()

    result: dict[str, Any] = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpus": os.cpu_count(), "python": platform.python_version(),
                    "es_bench": es_bench.__version__, "torch": torch.__version__},
        "command": "python benchmarks/es_peers.py " + " ".join(
            f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
            for k, v in vars(args).items() if v is not None),
    }
    if "cheetah" in args.only:
        result["cheetah"] = run_cheetah(args.repeats, args.generations)
    if "flappy" in args.only:
        result["flappy"] = run_flappy(args.flappy_seeds, args.flappy_generations, args.eval_every)
    if "scaling" in args.only:
        result["scaling"] = run_scaling(args.repeats, args.generations)
    text = json.dumps(result, indent=2, default=float)
    print(text)
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
