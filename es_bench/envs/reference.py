"""Reference scores (``random`` and ``optimal`` returns, with sources) for every registered env.

Protocols use them for "X% of optimal": ``threshold = random + X * (optimal - random)``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources

from es_bench.errors import ConfigError

# Measured random-policy returns, inside es_bench/envs; scripts/measure_random_scores.py writes it.
RANDOM_SCORES_FILE = ("data", "random_scores.json")


@dataclass(frozen=True)
class ReferenceScores:
    """Reference returns of one environment.

    Attributes:
        env_id: The registered Gymnasium id.
        random: Mean return of a uniformly random policy.
        random_source: Where ``random`` comes from (script, episodes).
        optimal: The optimal (or reference "max") return.
        optimal_source: Where ``optimal`` comes from.
    """

    env_id: str
    random: float
    random_source: str
    optimal: float
    optimal_source: str


_REFERENCES: dict[str, ReferenceScores] = {}


def add_reference(ref: ReferenceScores) -> None:
    """Register the reference scores of an environment (used by es_bench.envs modules)."""
    _REFERENCES[ref.env_id] = ref


def measured_random(env_id: str) -> tuple[float, str]:
    """Return the measured random-policy return of ``env_id`` and its source line.

    Reads ``es_bench/envs/data/random_scores.json``, which ``scripts/measure_random_scores.py``
    writes (mean over its episodes, with the episode count, seed and es_bench version).

    Args:
        env_id: A registered id such as ``"es_bench/Hopper-v0"``.

    Returns:
        ``(mean, source)``; ``(nan, "not measured yet: ...")`` if the file has no entry.
    """
    try:
        folder, name = RANDOM_SCORES_FILE
        text = (resources.files("es_bench.envs") / folder / name).read_text()
        entry = json.loads(text)["envs"][_canonical(env_id)]
    except (FileNotFoundError, KeyError, json.JSONDecodeError):
        return math.nan, "not measured yet: run scripts/measure_random_scores.py"
    return float(entry["mean"]), (
        f"uniform random policy, mean of {entry['episodes']} episodes (seed {entry['seed']}), "
        f"scripts/measure_random_scores.py (es_bench {entry['es_bench_version']})"
    )


def _canonical(env_id: str) -> str:
    return env_id.removeprefix("es_bench:")


def reference_scores(env_id: str) -> ReferenceScores:
    """Return the reference scores of a registered es_bench environment.

    Args:
        env_id: A Gymnasium id such as ``"FlappyBird-v0"`` or ``"es_bench/Hopper-v0"``.

    Raises:
        ConfigError: If es_bench has no reference scores for ``env_id``.
    """
    _load_all()
    key = _canonical(env_id)
    if key not in _REFERENCES:
        known = ", ".join(sorted(_REFERENCES))
        raise ConfigError(
            f"no reference scores for env {env_id!r}; known envs: {known} "
            "(or give the reference return explicitly in the protocol threshold)"
        )
    return _REFERENCES[key]


def threshold_return(env_id: str, fraction: float) -> float:
    """Return ``random + fraction * (optimal - random)`` for ``env_id``."""
    ref = reference_scores(env_id)
    return ref.random + fraction * (ref.optimal - ref.random)


def all_reference_scores() -> list[ReferenceScores]:
    """Return the reference scores of every es_bench env, sorted by id."""
    _load_all()
    return [_REFERENCES[k] for k in sorted(_REFERENCES)]


def _load_all() -> None:
    # Each env module registers its reference scores on import; importing them is cheap
    # (no ALE/MuJoCo import happens at module level).
    import es_bench.envs.atari
    import es_bench.envs.flappy.reference
    import es_bench.envs.mujoco  # noqa: F401
