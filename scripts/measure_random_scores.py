"""Measure the return of a uniformly random (or, with --trivial, a trivial) policy; write the JSON.

The ``random`` reference score of each env (``es_bench.envs.reference_scores(id).random``) is
the mean this script measures, read from ``es_bench/envs/data/random_scores.json``. Each env is
built with its registered defaults (``gym.make(id)``), reset once with ``--seed`` and then
without a seed between episodes (one reproducible stream; a seeded Atari reset reloads the ROM),
and played to the end of the episode (termination or the registered step cap) with actions from
``env.action_space.sample()`` (the action space seeded with ``--seed``).

With ``--trivial`` it plays each env's trivial policy instead, one that does not try to play,
and writes ``es_bench/envs/data/trivial_scores.json`` (``reference_scores(id).trivial``):

* ``FlappyBird-v0``: never flap (action 0); es_bench computes this one exactly too
  (``es_bench.envs.flappy.reference.never_flap_return``), the measurement checks it;
* ``es_bench/HalfCheetah-v0``: the zero action;
* ``es_bench/Hopper-v0``, ``es_bench/Walker2d-v0``: stand in place. Both candidates are played:
  the zero action, and a PD controller holding the joint angles of the reset pose
  (``clip(KP * (q0 - q) - KD * dq, -1, 1)`` on the actuated joints). The zero action is used
  when it already balances for every whole episode (every episode reaches the step cap),
  else the PD hold; the entry records both;
* Breakout: its trivial policy is the random one (``random_scores.json``), nothing to play.

Usage::

    python scripts/measure_random_scores.py                      # every env, 100 episodes
    python scripts/measure_random_scores.py --env FlappyBird-v0  # one env, merged into the file
    python scripts/measure_random_scores.py --trivial --episodes 10   # trivial policies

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
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import es_bench
from es_bench.envs.scores import ALIASES

DATA = Path(__file__).resolve().parents[1] / "es_bench" / "envs" / "data"
DEFAULT_OUTPUT = DATA / "random_scores.json"
DEFAULT_TRIVIAL_OUTPUT = DATA / "trivial_scores.json"
DEFAULT_EPISODES = 100
DEFAULT_SEED = 0
RANDOM_POLICY = "uniform random: env.action_space.sample(), registered env defaults"

# PD gains of the "hold the start pose" policy, in action units (the actuators' gear scales them
# to torques): per radian of joint-angle error and per radian/s of joint velocity. Chosen from a
# scan of KP 0.5-8 x KD 0.05-1 (10 episodes, seed 0) as gains with which both Hopper and
# Walker2d stand for every whole episode (KP 1-4 x KD 0.1 stand on most; 2 on every one).
KP = 2.0
KD = 0.1

#: A policy factory: given the env just reset, a function from observation to action.
PolicyFactory = Callable[[gym.Env], Callable[[Any], Any]]


def never_flap(env: gym.Env) -> Callable[[Any], Any]:
    """Flappy Bird's trivial policy: action 0 at every step."""
    return lambda obs: 0


def zero_action(env: gym.Env) -> Callable[[Any], Any]:
    """The zero action of a Box action space at every step."""
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    return lambda obs: action


def hold_start_pose(env: gym.Env) -> Callable[[Any], Any]:
    """A PD controller holding the actuated joints at their angles right after the reset.

    MuJoCo's planar walkers (Hopper, Walker2d) have the root's x, z and pitch first in
    ``qpos``/``qvel``; the actuated joints are the rest, in actuator order.
    """
    data = env.unwrapped.data
    n = env.action_space.shape[0]
    q0 = np.array(data.qpos[-n:], dtype=np.float64)
    low, high = env.action_space.low, env.action_space.high

    def act(obs: Any) -> Any:
        q, dq = np.asarray(data.qpos[-n:]), np.asarray(data.qvel[-n:])
        return np.clip(KP * (q0 - q) - KD * dq, low, high).astype(env.action_space.dtype)

    return act


#: Each env's trivial policy: one name and factory, or (for the walkers) the candidates in the
#: order of preference: the first that lasts every whole episode is used, else the last.
TRIVIAL_POLICIES: dict[str, tuple[tuple[str, PolicyFactory], ...]] = {
    "FlappyBird-v0": (("never flap (action 0)", never_flap),),
    "es_bench/HalfCheetah-v0": (("zero action", zero_action),),
    "es_bench/Hopper-v0": (
        ("zero action", zero_action),
        (f"PD hold of the start pose (KP {KP:g}, KD {KD:g})", hold_start_pose),
    ),
    "es_bench/Walker2d-v0": (
        ("zero action", zero_action),
        (f"PD hold of the start pose (KP {KP:g}, KD {KD:g})", hold_start_pose),
    ),
}


def es_bench_env_ids() -> list[str]:
    """Return the ids of every env es_bench registers, sorted."""
    return sorted(
        env_id
        for env_id, spec in gym.registry.items()
        if isinstance(spec.entry_point, str)
        and spec.entry_point.startswith("es_bench.")
        and env_id not in ALIASES  # es_bench/FlappyBird-v0 shares FlappyBird-v0's scores
    )


def measure(env_id: str, episodes: int, seed: int, policy: PolicyFactory | None = None) -> dict:
    """Play ``episodes`` episodes of a policy (default: uniformly random) on ``gym.make(env_id)``.

    Args:
        env_id: A registered id.
        episodes: Number of complete episodes.
        seed: Seeds the first reset and the action space.
        policy: Builds the policy after each reset (None: ``env.action_space.sample()``).

    Returns:
        The JSON entry: mean, std, sem, min, max of the returns, mean episode length, the share
        of episodes that ran to the step cap, and the provenance (episodes, seed, es_bench
        version, date, policy).
    """
    env = gym.make(env_id)
    env.action_space.seed(seed)
    returns, lengths, capped = [], [], 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        act = (lambda o: env.action_space.sample()) if policy is None else policy(env)
        total, length, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            length += 1
            done = terminated or truncated
        capped += bool(truncated and not terminated)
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
        "full_episodes": capped / episodes,
        "episodes": episodes,
        "seed": seed,
        "es_bench_version": es_bench.__version__,
        "measured_on": dt.date.today().isoformat(),
        "policy": RANDOM_POLICY,
    }


def measure_trivial(env_id: str, episodes: int, seed: int) -> dict:
    """Play an env's trivial policy (see :data:`TRIVIAL_POLICIES`) and return its JSON entry.

    With several candidates, each is played; the first whose every episode runs to the step cap
    is used (else the last), and the entry's ``candidates`` keeps every candidate's mean,
    mean length and share of whole episodes.
    """
    candidates = TRIVIAL_POLICIES[env_id]
    played = []
    for name, factory in candidates:
        entry = measure(env_id, episodes, seed, factory)
        entry["policy"] = name
        played.append(entry)
    chosen = next((e for e in played if e["full_episodes"] == 1.0), played[-1])
    if len(played) > 1:
        last = chosen is played[-1]
        chosen = dict(chosen)
        chosen["candidates"] = {
            e["policy"]: {k: e[k] for k in ("mean", "std", "mean_length", "full_episodes")} for e in played
        }
        if not last:
            chosen["policy"] += ", which stands for every whole episode"
        else:
            chosen["policy"] += f" ({played[0]['policy']} falls before the step cap)"
    return chosen


def main(argv: list[str] | None = None) -> int:
    """Measure the chosen envs and merge the results into the JSON file; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", action="append", help="env id (repeatable; default: all)")
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument(
        "--trivial", action="store_true", help="play each env's trivial policy (trivial_scores.json)"
    )
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    known = sorted(TRIVIAL_POLICIES) if args.trivial else es_bench_env_ids()
    chosen = args.env or known
    unknown = sorted(set(chosen) - set(known))
    if unknown:
        what = "has a trivial policy to play for" if args.trivial else "registers"
        parser.error(f"unknown env id(s) {unknown}; es_bench {what} {known}")
    output = args.output or (DEFAULT_TRIVIAL_OUTPUT if args.trivial else DEFAULT_OUTPUT)

    data = json.loads(output.read_text()) if output.exists() else {}
    entries = data.get("envs", {})
    for env_id in chosen:
        start = time.perf_counter()
        try:
            if args.trivial:
                entries[env_id] = measure_trivial(env_id, args.episodes, args.seed)
            else:
                entries[env_id] = measure(env_id, args.episodes, args.seed)
        except ImportError as e:  # MissingDependencyError is an ImportError too
            print(f"{env_id}: skipped ({e})", file=sys.stderr)
            continue
        e = entries[env_id]
        print(
            f"{env_id}: {e['mean']:.3f} +- {e['sem']:.3f} (std {e['std']:.3f}, "
            f"{e['episodes']} episodes, mean length {e['mean_length']:.1f}, "
            f"{e['full_episodes']:.0%} whole, {time.perf_counter() - start:.1f} s) {e['policy']}"
        )
        for name, c in e.get("candidates", {}).items():
            whole = f"{c['full_episodes']:.0%} whole"
            print(f"    {name}: {c['mean']:.3f}, mean length {c['mean_length']:.1f}, {whole}")
    if args.trivial:
        description = (
            "Mean return of a trivial policy per es_bench env (the 'trivial' reference score): "
            "never flap, zero action, stand in place."
        )
        generated_by = "scripts/measure_random_scores.py --trivial"
    else:
        description = (
            "Mean return of a uniformly random policy per es_bench env (the 'random' reference score)."
        )
        generated_by = "scripts/measure_random_scores.py"
    data = {
        "description": description,
        "generated_by": generated_by,
        "es_bench_version": es_bench.__version__,
        "envs": dict(sorted(entries.items())),
    }
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
