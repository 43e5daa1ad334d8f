"""Area resize: a NumPy copy of OpenCV's ``cv::resize(..., INTER_AREA)`` for uint8 images.

It is the resize ALE's ``AtariVectorEnv`` uses. It repeats OpenCV's float32 arithmetic in
OpenCV's order, so the scalar env's observations equal the vector env's bit for bit (and opencv
is not a dependency).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from es_bench.envs.atari.settings import SCREEN_SIZE


def _area_table(src: int, dst: int) -> tuple[np.ndarray, np.ndarray]:
    """Source indices and float32 weights of each output pixel (OpenCV computeResizeAreaTab)."""
    scale = src / dst
    terms: list[list[tuple[int, float]]] = []
    for d in range(dst):
        f1 = d * scale
        f2 = f1 + scale
        cell = min(scale, src - f1)
        s1, s2 = math.ceil(f1), math.floor(f2)
        s2 = min(s2, src - 1)
        s1 = min(s1, s2)
        row: list[tuple[int, float]] = []
        if s1 - f1 > 1e-3:
            row.append((s1 - 1, (s1 - f1) / cell))
        row.extend((s, 1.0 / cell) for s in range(s1, s2))
        if f2 - s2 > 1e-3:
            row.append((s2, min(f2 - s2, 1.0, cell) / cell))
        terms.append(row)
    width = max(len(row) for row in terms)
    index = np.zeros((width, dst), dtype=np.intp)
    weight = np.zeros((width, dst), dtype=np.float32)  # padding terms have weight 0
    for d, row in enumerate(terms):
        for k, (s, w) in enumerate(row):
            index[k, d] = s
            weight[k, d] = np.float32(w)
    return index, weight


@functools.lru_cache(maxsize=8)
def _area_tables(
    src_hw: tuple[int, int], dst_hw: tuple[int, int]
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    return _area_table(src_hw[0], dst_hw[0]), _area_table(src_hw[1], dst_hw[1])


def resize_area(frame: np.ndarray, size: tuple[int, int] = (SCREEN_SIZE, SCREEN_SIZE)) -> np.ndarray:
    """Downscale a 2-D uint8 frame with area interpolation, exactly as OpenCV's ``INTER_AREA``.

    Args:
        frame: A ``(height, width)`` uint8 image (e.g. ALE's 210x160 grayscale screen).
        size: The output ``(height, width)``; each must not exceed the input's.

    Returns:
        The ``size`` uint8 image.
    """
    (yi, yw), (xi, xw) = _area_tables(frame.shape, size)  # type: ignore[arg-type]
    src = frame.astype(np.float32)
    rows = np.zeros((frame.shape[0], size[1]), dtype=np.float32)
    for k in range(xi.shape[0]):  # horizontal pass, terms added left to right
        rows = rows + src[:, xi[k]] * xw[k]
    out = np.zeros(size, dtype=np.float32)
    for k in range(yi.shape[0]):  # vertical pass, terms added top to bottom
        out = out + yw[k][:, None] * rows[yi[k]]
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
