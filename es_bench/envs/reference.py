"""Reference scores (``random``, ``optimal`` and ``trivial`` returns, with sources) for every env.

Protocols use them for "X% of optimal": ``threshold = random + X * (optimal - random)``
(``threshold.definition: random_offset``, the default) or ``X * optimal`` (``definition:
paper``); the tables mark a threshold at or below ``trivial``, the return of a policy that does
not try (never flap, stand still, zero action).

Each env module says what its reference scores are (a ``references()`` function); this module
collects them, so the imports go one way: here -> env modules -> :mod:`es_bench.envs.scores`.
The scores are built on first use (they read ``data/random_scores.json`` and
``data/trivial_scores.json`` and compute the Flappy Bird optimum and never-flap return), not on
import.
"""

from __future__ import annotations

from functools import lru_cache

from es_bench.envs import mujoco
from es_bench.envs.atari import reference as atari_reference
from es_bench.envs.flappy import reference as flappy_reference
from es_bench.envs.registration import is_es_bench_env, registered_entry_point, resolve_env_id
from es_bench.envs.scores import (
    RANDOM_SCORES_FILE,
    TRIVIAL_SCORES_FILE,
    ReferenceScores,
    canonical_id,
    measured_random,
    measured_trivial,
)
from es_bench.errors import ConfigError

__all__ = [
    "RANDOM_SCORES_FILE",
    "TRIVIAL_SCORES_FILE",
    "ReferenceScores",
    "all_reference_scores",
    "measured_random",
    "measured_trivial",
    "reference_scores",
    "threshold_return",
]

_PROVIDERS = (atari_reference.references, flappy_reference.references, mujoco.references)


@lru_cache(maxsize=1)
def _table() -> dict[str, ReferenceScores]:
    return {ref.env_id: ref for provider in _PROVIDERS for ref in provider()}


def _check_is_es_bench_env(env_id: str) -> None:
    """Refuse an id es_bench has references for that another package's env has taken."""
    entry_point = registered_entry_point(env_id)
    if entry_point is None or is_es_bench_env(env_id):
        return
    raise ConfigError(
        f"no reference scores for env {env_id!r}: it is registered by another package "
        f"(entry point {entry_point!r}) and es_bench's references are for its own env; "
        f"use {resolve_env_id(env_id)!r} for es_bench's env"
    )


def reference_scores(env_id: str) -> ReferenceScores:
    """Return the reference scores of a registered es_bench environment.

    References are es_bench's: an id that another package's entry point holds (e.g.
    flappy-bird-gymnasium's ``FlappyBird-v0``) is refused, not scored with es_bench's numbers.

    Args:
        env_id: A Gymnasium id such as ``"FlappyBird-v0"``, ``"es_bench/FlappyBird-v0"`` or
            ``"es_bench/Hopper-v0"``.

    Raises:
        ConfigError: If es_bench has no reference scores for ``env_id``, or ``env_id`` is
            registered by another package.
    """
    table = _table()
    key = canonical_id(env_id)
    if key not in table:
        known = ", ".join(sorted(table))
        raise ConfigError(
            f"no reference scores for env {env_id!r}; known envs: {known} "
            "(or give the reference return explicitly in the protocol threshold)"
        )
    _check_is_es_bench_env(env_id)
    return table[key]


def threshold_return(env_id: str, fraction: float) -> float:
    """Return ``random + fraction * (optimal - random)`` for ``env_id``."""
    ref = reference_scores(env_id)
    return ref.random + fraction * (ref.optimal - ref.random)


def all_reference_scores() -> list[ReferenceScores]:
    """Return the reference scores of every es_bench env, sorted by id."""
    table = _table()
    return [table[k] for k in sorted(table)]
