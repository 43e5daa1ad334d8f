"""Flappy Bird constants, as in PLE's ``ple/games/flappybird/__init__.py``.

Values are in pixels and frames (PLE runs the game at 30 frames per second with ``dt = 1/30``).
"""

from __future__ import annotations

ENV_ID = "FlappyBird-v0"  # the documented id (another package may register it too)
NAMESPACED_ENV_ID = "es_bench/FlappyBird-v0"  # the same env under an id only es_bench registers

SCREEN_WIDTH = 288
SCREEN_HEIGHT = 512
FPS = 30
GROUND_Y = 0.79 * SCREEN_HEIGHT  # 404.48: top of the ground strip

BIRD_X = 57.0  # int(0.2 * SCREEN_WIDTH)
BIRD_START_Y = 256.0  # int(SCREEN_HEIGHT / 2)
BIRD_WIDTH = 34
BIRD_HEIGHT = 24
GROUND_DEATH_Y = GROUND_Y - BIRD_HEIGHT  # 380.48: PLE checks pos_y >= 0.79 * height - bird height
CEILING_DEATH_Y = 0.0  # PLE checks pos_y <= 0
FLAP_MIN_Y = -2.0 * BIRD_HEIGHT  # PLE ignores a flap when pos_y <= -48

GRAVITY = 1.0  # px / frame^2, applied while vel < MAX_DROP_SPEED and no thrust is active
MAX_DROP_SPEED = 10.0
FLAP_POWER = 9.0  # a flap sets vel to 0, gravity adds +1, thrust adds -9: vel -8

PIPE_WIDTH = 52
PIPE_GAP = 100
PIPE_SPEED = 4.0  # px / frame
PIPE_GAP_TOP_MIN = 25  # int(PIPE_GAP / 4)
PIPE_GAP_TOP_MAX = 192  # int(SCREEN_HEIGHT * 0.79 * 0.6 - PIPE_GAP / 2), inclusive
PIPE_INITIAL_X = (340.0, 484.0, 628.0)  # SCREEN_WIDTH + PIPE_WIDTH + offset, offsets 0, 144, 288
PIPE_RECYCLE_BELOW_X = -float(PIPE_WIDTH)  # a pipe with x < -52 is recycled ...
PIPE_RECYCLE_X = 397.6  # ... to SCREEN_WIDTH + PIPE_WIDTH + 0.2 * SCREEN_WIDTH
N_PIPES = 3

# Collision window, derived from PLE's rect test (bird rect x in [40, 74), pipe rect
# [int(x) - 26, int(x) + 26)) combined with its `is_in_pipe` test (x - 46 <= 57 < x + 26):
# a pipe can kill the bird while 31 < pipe_x < 100.
PIPE_HIT_MIN_X = BIRD_X - PIPE_WIDTH / 2  # 31 (exclusive)
PIPE_HIT_MAX_X = 100.0  # exclusive
# Inside that window the bird lives while gap_top < y <= gap_top + 76
# (PLE: y - 12 + 12 <= gap_top kills, y + 24 > gap_top + 100 kills).
GAP_SAFE_BOTTOM_OFFSET = PIPE_GAP - BIRD_HEIGHT  # 76
# Scoring: +1 when (x - 26) <= 57 < (x - 26 + 4), i.e. 83 <= pipe_x < 87 -- once per pipe.
SCORE_MIN_X = BIRD_X + PIPE_WIDTH / 2  # 83
SCORE_MAX_X = SCORE_MIN_X + PIPE_SPEED  # 87 (exclusive)

FRAME_SKIP = 4
MAX_EPISODE_STEPS = 1000  # agent steps (4000 frames at frame_skip=4), registered on the id
GAP_BUFFER = 256  # gaps are drawn from each sub-env's generator in blocks of this size
