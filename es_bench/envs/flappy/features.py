"""The observation of FlappyBird-v0: PLE's 8 ``getGameState`` features and their scaling.

Columns: bird y, bird velocity, next pipe centre x minus bird x, next pipe gap top y, next pipe
gap bottom y, then the same three for the pipe after it (the next pipe is the first, in cyclic
order, where :func:`es_bench.envs.flappy.rules.pipe_ahead` holds). Both engines give exactly the
same float32 values: the scalar engine computes them from its state, the batched engine looks
them up in tables built with :func:`normalize_features`.
"""

from __future__ import annotations

import numpy as np

N_FEATURES = 8

# Raw feature bounds (used for the observation space and the [-1, 1] scaling).
RAW_LOW = np.array([-64.0, -9.0, -60.0, 25.0, 125.0, -60.0, 25.0, 125.0])
RAW_HIGH = np.array([448.0, 10.0, 700.0, 192.0, 292.0, 700.0, 192.0, 292.0])
# Scaling: (raw - centre) / half-range over the range the features take in play.
_SCALE_LOW = np.array([0.0, -9.0, -26.0, 25.0, 125.0, -26.0, 25.0, 125.0])
_SCALE_HIGH = np.array([404.48, 10.0, 571.0, 192.0, 292.0, 571.0, 192.0, 292.0])
OBS_CENTRE = (_SCALE_LOW + _SCALE_HIGH) / 2
OBS_HALF_RANGE = (_SCALE_HIGH - _SCALE_LOW) / 2


def normalize_features(raw: np.ndarray) -> np.ndarray:
    """Scale raw pixel-unit features to about ``[-1, 1]`` (exactly so over the play range)."""
    return (raw - OBS_CENTRE) / OBS_HALF_RANGE


def feature_bounds(normalize: bool) -> tuple[np.ndarray, np.ndarray]:
    """Low/high bounds of the observation space (float32), raw or normalized."""
    if normalize:
        return (normalize_features(RAW_LOW).astype(np.float32),
                normalize_features(RAW_HIGH).astype(np.float32))
    return RAW_LOW.astype(np.float32), RAW_HIGH.astype(np.float32)
