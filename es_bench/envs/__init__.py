"""es_bench environments: Flappy Bird (own engine), wrapped Breakout and MuJoCo tasks.

This package knows nothing of algorithms or protocols. :func:`resolve_env_id` gives the id that
builds es_bench's env for an id a protocol names (``FlappyBird-v0`` becomes
``es_bench/FlappyBird-v0`` when another package has taken the bare id).
"""

from __future__ import annotations

from es_bench.envs.reference import ReferenceScores, reference_scores, threshold_return
from es_bench.envs.registration import (
    FLAPPY_ID,
    FLAPPY_NAMESPACED_ID,
    EnvIdClashWarning,
    is_es_bench_env,
    resolve_env_id,
)

__all__ = [
    "FLAPPY_ID",
    "FLAPPY_NAMESPACED_ID",
    "EnvIdClashWarning",
    "ReferenceScores",
    "is_es_bench_env",
    "reference_scores",
    "resolve_env_id",
    "threshold_return",
]
