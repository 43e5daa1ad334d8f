"""Reference scores of FlappyBird-v0 (filled in by the engine module)."""
