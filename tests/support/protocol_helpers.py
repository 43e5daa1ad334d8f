"""Small protocol files for the protocols tests (CartPole: no ES needed, seconds to run)."""

from __future__ import annotations

import textwrap
from pathlib import Path

BASE = """\
name: tiny
env: {id: CartPole-v1}
seeds: [0, 1]
budget: {timesteps: 600}
eval: {every_steps: 300, episodes: 2}
threshold: {fractions: [0.05, 0.25], reference: {random: 20, optimal: 500}}
executor: {jobs: 1}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 1000}
    policy_kwargs: {net_arch: [16], activation_fn: Tanh}
  ppo:
    algo: PPO
    hyperparams: {n_steps: 128, batch_size: 64, n_epochs: 2}
    policy_kwargs: {net_arch: [16]}
    grid: {learning_rate: [3.0e-4, 1.0e-3]}
"""

ES_BASE = """\
name: tiny-es
env: {id: CartPole-v1}
seeds: [0]
budget: {timesteps: 3000}
eval: {every_steps: 1000, episodes: 2}
threshold: {fraction: 0.25, reference: {random: 20, optimal: 500}}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}
    policy_kwargs: {net_arch: [16]}
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 1000}
  es_dqn:
    algo: DQN
    pretrain: {from: es, timesteps: 1000}
    hyperparams: {buffer_size: 1000}
"""


def write(tmp_path: Path, text: str, name: str = "p.yaml") -> Path:
    """Write a protocol file (dedented) and return its path."""
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path
