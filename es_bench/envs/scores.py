"""The record of an env's reference scores, and the measured random- and trivial-policy returns.

A leaf module: the env modules (:mod:`es_bench.envs.flappy.reference`,
:mod:`es_bench.envs.atari.reference`, :mod:`es_bench.envs.mujoco`) build their
:class:`ReferenceScores` with it, and :mod:`es_bench.envs.reference` collects them.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources

from es_bench.envs.flappy.constants import ENV_ID as FLAPPY_ID
from es_bench.envs.flappy.constants import NAMESPACED_ENV_ID as FLAPPY_NAMESPACED_ID

#: Ids registered for the same env as another id: their references are the other id's.
ALIASES: dict[str, str] = {FLAPPY_NAMESPACED_ID: FLAPPY_ID}

# Measured random-policy returns, inside es_bench/envs; scripts/measure_random_scores.py writes it.
RANDOM_SCORES_FILE = ("data", "random_scores.json")
# Measured trivial-policy returns; scripts/measure_random_scores.py --trivial writes it.
TRIVIAL_SCORES_FILE = ("data", "trivial_scores.json")


@dataclass(frozen=True)
class ReferenceScores:
    """Reference returns of one environment.

    Attributes:
        env_id: The registered Gymnasium id.
        random: Mean return of a uniformly random policy.
        random_source: Where ``random`` comes from (script, episodes).
        optimal: The optimal (or reference "max") return.
        optimal_source: Where ``optimal`` comes from.
        trivial: Mean return of the env's trivial policy, one that does not try to play:
            never flap (Flappy Bird), zero action (HalfCheetah), hold the start pose
            (Hopper, Walker2d: their alive bonus pays for merely not falling), uniform random
            (Breakout). A threshold at or below it is met without learning the task; the
            tables mark such thresholds. NaN when not measured.
        trivial_source: What the trivial policy is and where ``trivial`` comes from.
    """

    env_id: str
    random: float
    random_source: str
    optimal: float
    optimal_source: str
    trivial: float = math.nan
    trivial_source: str = "not measured yet: run scripts/measure_random_scores.py --trivial"


def canonical_id(env_id: str) -> str:
    """The id ``env_id``'s references are stored under.

    That is ``env_id`` without Gymnasium's ``"es_bench:"`` module prefix, and with an alias of
    :data:`ALIASES` (``es_bench/FlappyBird-v0``) replaced by the id it stands for.
    """
    env_id = env_id.removeprefix("es_bench:")
    return ALIASES.get(env_id, env_id)


def _entry(file: tuple[str, str], env_id: str) -> dict | None:
    """The JSON entry of ``env_id`` in one of the data files (None if absent)."""
    try:
        folder, name = file
        text = (resources.files("es_bench.envs") / folder / name).read_text()
        return json.loads(text)["envs"][canonical_id(env_id)]
    except (FileNotFoundError, KeyError, json.JSONDecodeError):
        return None


def measured_trivial(env_id: str) -> tuple[float, str]:
    """Return the measured trivial-policy return of ``env_id`` and its source line.

    Reads ``es_bench/envs/data/trivial_scores.json``, which
    ``scripts/measure_random_scores.py --trivial`` writes (mean over its episodes, with the
    policy, the episode count, seed and es_bench version).

    Args:
        env_id: A registered id such as ``"es_bench/Hopper-v0"``.

    Returns:
        ``(mean, source)``; ``(nan, "not measured yet: ...")`` if the file has no entry.
    """
    entry = _entry(TRIVIAL_SCORES_FILE, env_id)
    if entry is None:
        return math.nan, "not measured yet: run scripts/measure_random_scores.py --trivial"
    return float(entry["mean"]), (
        f"{entry['policy']}, mean of {entry['episodes']} episodes (seed {entry['seed']}), "
        f"scripts/measure_random_scores.py --trivial (es_bench {entry['es_bench_version']})"
    )


def measured_random(env_id: str) -> tuple[float, str]:
    """Return the measured random-policy return of ``env_id`` and its source line.

    Reads ``es_bench/envs/data/random_scores.json``, which ``scripts/measure_random_scores.py``
    writes (mean over its episodes, with the episode count, seed and es_bench version).

    Args:
        env_id: A registered id such as ``"es_bench/Hopper-v0"``.

    Returns:
        ``(mean, source)``; ``(nan, "not measured yet: ...")`` if the file has no entry.
    """
    entry = _entry(RANDOM_SCORES_FILE, env_id)
    if entry is None:
        return math.nan, "not measured yet: run scripts/measure_random_scores.py"
    return float(entry["mean"]), (
        f"uniform random policy, mean of {entry['episodes']} episodes (seed {entry['seed']}), "
        f"scripts/measure_random_scores.py (es_bench {entry['es_bench_version']})"
    )
