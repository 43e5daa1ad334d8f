"""Measure the return of a uniformly random policy on every es_bench env; write the JSON.

The ``random`` reference score of each env (``es_bench.envs.reference_scores(id).random``) is
the mean this script measures, read from ``es_bench/envs/data/random_scores.json``. Each env is
built with its registered defaults (``gym.make(id)``), reset once with ``--seed`` and then
without a seed between episodes (one reproducible stream; a seeded Atari reset reloads the ROM),
and played to the end of the episode (termination or the registered step cap) with actions from
``env.action_space.sample()`` (the action space seeded with ``--seed``).

Usage::

    python scripts/measure_random_scores.py                      # every env, 100 episodes
    python scripts/measure_random_scores.py --env FlappyBird-v0  # one env, merged into the file

Entries of envs that are not measured (not chosen, or their optional dependency is missing)
are kept from the existing file.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import es_bench

DEFAULT_OUTPUT = Path(__file__).resolve().parents[1] / "es_bench" / "envs" / "data" / "random_scores.json"
DEFAULT_EPISODES = 100
DEFAULT_SEED = 0


def es_bench_env_ids() -> list[str]:
    """Return the ids of every env es_bench registers, sorted."""
    return sorted(
        env_id
        for env_id, spec in gym.registry.items()
        if isinstance(spec.entry_point, str) and spec.entry_point.startswith("es_bench.")
    )


def measure(env_id: str, episodes: int, seed: int) -> dict:
    """Play ``episodes`` episodes of a uniformly random policy on ``gym.make(env_id)``.

    Args:
        env_id: A registered id.
        episodes: Number of complete episodes.
        seed: Seeds the first reset and the action space.

    Returns:
        The JSON entry: mean, std, sem, min, max of the returns, mean episode length, and the
        provenance (episodes, seed, es_bench version, date, policy).
    """
    env = gym.make(env_id)
    env.action_space.seed(seed)
    returns, lengths = [], []
    for episode in range(episodes):
        env.reset(seed=seed if episode == 0 else None)
        total, length, done = 0.0, 0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total += float(reward)
            length += 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(length)
    env.close()
    r = np.asarray(returns)
    std = float(r.std(ddof=1)) if episodes > 1 else 0.0
    return {
        "mean": float(r.mean()),
        "std": std,
        "sem": std / math.sqrt(episodes),
        "min": float(r.min()),
        "max": float(r.max()),
        "mean_length": float(np.mean(lengths)),
        "episodes": episodes,
        "seed": seed,
        "es_bench_version": es_bench.__version__,
        "measured_on": dt.date.today().isoformat(),
        "policy": "uniform random: env.action_space.sample(), registered env defaults",
    }


def main(argv: list[str] | None = None) -> int:
    """Measure the chosen envs and merge the results into the JSON file; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", action="append", help="env id (repeatable; default: all)")
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    known = es_bench_env_ids()
    chosen = args.env or known
    unknown = sorted(set(chosen) - set(known))
    if unknown:
        parser.error(f"unknown env id(s) {unknown}; es_bench registers {known}")

    data = json.loads(args.output.read_text()) if args.output.exists() else {}
    entries = data.get("envs", {})
    for env_id in chosen:
        start = time.perf_counter()
        try:
            entries[env_id] = measure(env_id, args.episodes, args.seed)
        except ImportError as e:  # MissingDependencyError is an ImportError too
            print(f"{env_id}: skipped ({e})", file=sys.stderr)
            continue
        e = entries[env_id]
        print(
            f"{env_id}: {e['mean']:.3f} +- {e['sem']:.3f} (std {e['std']:.3f}, "
            f"{e['episodes']} episodes, mean length {e['mean_length']:.1f}, "
            f"{time.perf_counter() - start:.1f} s)"
        )
    data = {
        "description": "Mean return of a uniformly random policy per es_bench env "
        "(the 'random' reference score).",
        "generated_by": "scripts/measure_random_scores.py",
        "es_bench_version": es_bench.__version__,
        "envs": dict(sorted(entries.items())),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
