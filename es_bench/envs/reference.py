"""Reference scores (``random`` and ``optimal`` returns, with sources) for every registered env.

Protocols use them for "X% of optimal": ``threshold = random + X * (optimal - random)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from es_bench.errors import ConfigError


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
    import es_bench.envs.flappy.reference  # noqa: F401
