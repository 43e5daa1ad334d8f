"""es_bench environments: Flappy Bird (own engine), wrapped Breakout and MuJoCo tasks.

This package knows nothing of algorithms or protocols.
"""

from __future__ import annotations

from es_bench.envs.reference import ReferenceScores, reference_scores, threshold_return

__all__ = ["ReferenceScores", "reference_scores", "threshold_return"]
