"""Pygame rendering of one Flappy Bird game state (the scalar and the vector env's ``render``).

Shapes only (sky, pipes, ground, bird): no copyrighted sprites.

Only the pygame modules a mode needs are started: ``rgb_array`` draws on an off-screen surface
and starts the font module alone (no display, no audio: a headless machine prints no ALSA
errors); ``human`` starts the display as well. ``pygame.init()``, which also opens the audio
mixer, is never called.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from es_bench.envs.flappy import constants as C

WINDOW_CAPTION = "es_bench FlappyBird-v0"
SKY = (78, 192, 202)
PIPE = (84, 168, 56)
PIPE_EDGE = (40, 96, 24)
GROUND = (222, 216, 148)
BIRD = (240, 200, 40)
TEXT = (255, 255, 255)


def keys_to_action() -> dict[tuple[int, ...], int]:
    """The play keys (``gymnasium.utils.play``): space or up (or both) flaps; no key is a no-op."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame  # the key codes; play() needs pygame anyway

    space, up = pygame.K_SPACE, pygame.K_UP
    return {(space,): 1, (up,): 1, tuple(sorted((space, up))): 1}


class FlappyRenderer:
    """Draws frames with pygame, to an array (``rgb_array``) or a window (``human``)."""

    def __init__(self, render_mode: str, fps: float):
        """Create the renderer and start the pygame modules ``render_mode`` needs.

        Args:
            render_mode: ``"rgb_array"`` (off-screen) or ``"human"`` (a window).
            fps: Frames per second of the window (``human``); the env's ``render_fps``.
        """
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # no banner on stdout
        import pygame  # heavy: imported only when an env renders

        self._pg = pygame
        self.render_mode = render_mode
        self.fps = fps
        size = (C.SCREEN_WIDTH, C.SCREEN_HEIGHT)
        pygame.font.init()  # the score label; the only module rgb_array needs
        if render_mode == "human":
            pygame.display.init()
            self.window = pygame.display.set_mode(size)
            pygame.display.set_caption(WINDOW_CAPTION)
            self.clock = pygame.time.Clock()
        else:
            self.window = None
            self.clock = None
        self.canvas = pygame.Surface(size)
        self.font = pygame.font.Font(None, 36)

    def draw(
        self, y: float, pipe_x: Sequence[float], pipe_gap_top: Sequence[int], score: int
    ) -> np.ndarray | None:
        """Draw one game state; return an HxWx3 uint8 array in ``rgb_array`` mode."""
        pg = self._pg
        canvas = self.canvas
        canvas.fill(SKY)
        for x, gap_top in zip(pipe_x, pipe_gap_top, strict=True):
            left = int(x - C.PIPE_WIDTH / 2)
            bottom_top = int(gap_top + C.PIPE_GAP)
            for rect in ((left, 0, C.PIPE_WIDTH, int(gap_top)),
                         (left, bottom_top, C.PIPE_WIDTH, int(C.GROUND_Y) - bottom_top)):
                pg.draw.rect(canvas, PIPE, rect)
                pg.draw.rect(canvas, PIPE_EDGE, rect, width=2)
        pg.draw.rect(canvas, GROUND, (0, int(C.GROUND_Y), C.SCREEN_WIDTH,
                                      C.SCREEN_HEIGHT - int(C.GROUND_Y)))
        bird = pg.Rect(0, 0, C.BIRD_WIDTH, C.BIRD_HEIGHT)
        bird.center = (int(C.BIRD_X), int(y))
        pg.draw.ellipse(canvas, BIRD, bird)
        pg.draw.circle(canvas, (0, 0, 0), (bird.centerx + 8, bird.centery - 4), 3)
        label = self.font.render(str(int(score)), True, TEXT)
        canvas.blit(label, (C.SCREEN_WIDTH // 2 - label.get_width() // 2, 30))
        if self.render_mode == "human":
            assert self.window is not None and self.clock is not None
            self.window.blit(canvas, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(canvas), (1, 0, 2)).copy()

    def close(self) -> None:
        """Close the window (human mode)."""
        if self.window is not None:
            self._pg.display.quit()
            self.window = None
