"""The hyperparameter presets es_bench ships for rl-baselines3-zoo (``es_bench/zoo/hyperparams/``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from es_bench.errors import ConfigError

ALGO = "es"  # the name of ESAlgo in rl_zoo3's algorithm table (``--algo es``)
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"


def hyperparams_file(algo: str) -> Path | None:
    """es_bench's preset file for ``algo`` (``es``, ``dqn``, ``ppo``), or ``None`` if it ships none."""
    path = HYPERPARAMS_DIR / f"{algo}.yml"
    return path if path.is_file() else None


def load_presets(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a zoo hyperparameter file: env id (or ``atari`` / ``default``) -> hyperparameters.

    Raises:
        ConfigError: If the file is not a YAML mapping of mappings.
    """
    data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ConfigError(
            f"invalid zoo hyperparameter file {str(path)!r}: expected a mapping of env id -> mapping"
        )
    return data


def conf_file_for(algo: str, env_id: str) -> Path | None:
    """The preset file rl_zoo3 should read for ``algo`` on ``env_id``, or ``None`` for rl_zoo3's own.

    ``es`` always gets ``es.yml`` (rl_zoo3 has no ES presets; ``es.yml`` has ``atari`` and
    ``default`` entries for other envs). ``dqn`` and ``ppo`` get es_bench's file only when it
    lists ``env_id``, so that rl_zoo3's own tuned presets stay in charge of every other env.

    Args:
        algo: The ``--algo`` argument.
        env_id: The ``--env`` argument.
    """
    path = hyperparams_file(algo)
    if path is None:
        return None
    if algo == ALGO or env_id in load_presets(path):
        return path
    return None
