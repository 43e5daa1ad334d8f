"""Flappy Bird: PLE's rules (``rules.py``), played in pure Python (one bird) or from NumPy tables."""
