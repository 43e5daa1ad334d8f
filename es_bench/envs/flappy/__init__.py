"""Flappy Bird: PLE physics in NumPy (batched) and pure Python (one bird)."""
