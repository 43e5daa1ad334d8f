"""Frames per second of FlappyBird-v0 (scalar and vector) against flappy-bird-gymnasium.

Each measurement runs in its own process pinned to one core (the peer registers the same id
``FlappyBird-v0``, so it must not share a process with es_bench). Each is repeated and the
median is reported, with ratios against the peer measured in the same run.

Usage::

    pip install -e '.[benchmark]'
    python benchmarks/env_throughput.py [--repeats 5] [--seconds 3] [--core 0]

A "frame" is one game frame at 30 fps: es_bench plays 4 frames per agent step (frame_skip=4),
flappy-bird-gymnasium plays 1 frame per step.

The workers run in this script's folder, so ``PYTHONPATH`` (or the installed package) decides
which es_bench is measured, whatever the current directory; the table says which one it was.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

WORKER = r"""
import json, os, sys, time
os.environ["SDL_VIDEODRIVER"] = "dummy"
import numpy as np
kind, seconds, core = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
os.sched_setaffinity(0, {core})
import gymnasium as gym
rng = np.random.default_rng(0)
if kind == "peer":
    import flappy_bird_gymnasium  # noqa: F401  registers FlappyBird-v0
    env = gym.make("FlappyBird-v0", use_lidar=False)
    frames_per_step, n = 1, 1
elif kind == "scalar":
    import es_bench  # noqa: F401
    env = gym.make("FlappyBird-v0")
    frames_per_step, n = 4, 1
else:
    import es_bench  # noqa: F401
    n = int(kind.split("=")[1])
    env = gym.make_vec("FlappyBird-v0", num_envs=n)
    frames_per_step = 4
env.reset(seed=0)
if n == 1:
    actions = (rng.random(100_000) < 0.1).astype(int).tolist()
    steps, t0, i = 0, time.perf_counter(), 0
    while True:
        for _ in range(1000):
            _, _, term, trunc, _ = env.step(actions[i % 100_000]); i += 1
            if term or trunc:
                env.reset()
        steps += 1000
        if time.perf_counter() - t0 > seconds:
            break
else:
    actions = (rng.random((64, n)) < 0.1).astype(np.int64)
    steps, t0, i = 0, time.perf_counter(), 0
    while True:
        for _ in range(50):
            env.step(actions[i % 64]); i += 1
        steps += 50 * n
        if time.perf_counter() - t0 > seconds:
            break
elapsed = time.perf_counter() - t0
where = None if kind == "peer" else os.path.dirname(os.path.dirname(es_bench.__file__))
print(json.dumps({"kind": kind, "frames_per_s": steps * frames_per_step / elapsed, "es_bench": where}))
"""


def measure(kind: str, seconds: float, core: int) -> tuple[float, str | None]:
    """Run one measurement in a fresh process pinned to ``core``.

    Returns frames per second and the folder es_bench was imported from (``None`` for the peer).
    """
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    # `python -c` puts the current directory first on sys.path: run where no es_bench is
    out = subprocess.run([sys.executable, "-c", WORKER, kind, str(seconds), str(core)],
                         capture_output=True, text=True, env=env, check=True,
                         cwd=os.path.dirname(os.path.abspath(__file__)))
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return result["frames_per_s"], result["es_bench"]


def main() -> None:
    """Measure every env kind ``--repeats`` times, interleaved, and print a markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--core", type=int, default=0)
    parser.add_argument("--num-envs", type=int, default=1024)
    args = parser.parse_args()
    kinds = ["peer", "scalar", f"vector={args.num_envs}"]
    results: dict[str, list[float]] = {k: [] for k in kinds}
    trees: set[str] = set()
    for _ in range(args.repeats):  # interleaved, so machine noise hits every kind alike
        for kind in kinds:
            frames_per_s, tree = measure(kind, args.seconds, args.core)
            results[kind].append(frames_per_s)
            trees.update([tree] if tree else [])
    peer = statistics.median(results["peer"])
    labels = {"peer": "flappy-bird-gymnasium (peer, 1 frame/step)",
              "scalar": "es_bench FlappyBird-v0, gym.make (4 frames/step)",
              kinds[2]: f"es_bench FlappyBird-v0, gym.make_vec num_envs={args.num_envs}"}
    print(f"one core (core {args.core}), {args.repeats} runs of {args.seconds:.0f} s each, median; "
          f"es_bench from {', '.join(sorted(trees))}\n")
    print("| env | frames/s (median) | min - max | vs peer |")
    print("|---|---:|---:|---:|")
    for kind in kinds:
        vals = results[kind]
        med = statistics.median(vals)
        print(f"| {labels[kind]} | {med:,.0f} | {min(vals):,.0f} - {max(vals):,.0f} | {med / peer:.1f}x |")


if __name__ == "__main__":
    main()
