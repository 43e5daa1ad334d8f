"""Flappy Bird constants, read from PLE's ``ple/games/flappybird/__init__.py``."""

from __future__ import annotations

SCREEN_WIDTH = 288
SCREEN_HEIGHT = 512
FPS = 30
GROUND_Y = 0.79 * SCREEN_HEIGHT  # 404.48: top of the ground strip

BIRD_X = 57.0
BIRD_START_Y = 256.0
BIRD_WIDTH = 34
BIRD_HEIGHT = 24

GRAVITY = 1.0  # px / frame^2, applied while the vertical velocity is below MAX_DROP_SPEED
MAX_DROP_SPEED = 10.0
FLAP_POWER = 9.0  # a flap sets velocity to -FLAP_POWER, then gravity adds +1 -> -8

PIPE_WIDTH = 52
PIPE_GAP = 100
PIPE_SPEED = 4.0  # px / frame
PIPE_GAP_TOP_MIN = 25
PIPE_GAP_TOP_MAX = 192  # inclusive
PIPE_INITIAL_X = (340.0, 484.0, 628.0)  # pipe centres? see engine docstring
PIPE_RECYCLE_X = 397.6
N_PIPES = 3

FRAME_SKIP = 4
MAX_EPISODE_STEPS = 1000  # agent steps (4000 frames at frame_skip=4), registered on the id
