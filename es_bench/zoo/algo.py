"""``ZooESAlgo``: :class:`~es_bench.algos.ESAlgo` as rl_zoo3 calls it (``--algo es``).

rl_zoo3's scripts load every model with ``ALGOS[algo].load(path, seed=args.seed, ...)``
(``enjoy``, ``record_video``, and ``train -i`` to continue training). ``ESAlgo.load`` refuses a
``seed`` (a loaded ES model continues its saved random generators), so this subclass drops it:
rl_zoo3's ``--seed`` still seeds the envs (and a new model). Nothing else differs; a zip saved
by ``ZooESAlgo`` is an ordinary ``ESAlgo`` zip (``ESAlgo.load`` reads it).
"""

from __future__ import annotations

import io
import pathlib
from typing import Any

import torch as th
from stable_baselines3.common.type_aliases import GymEnv

from es_bench.algos import ESAlgo


class ZooESAlgo(ESAlgo):
    """``ESAlgo`` whose :meth:`load` ignores rl_zoo3's ``seed`` keyword (see the module docstring)."""

    @classmethod
    def load(  # type: ignore[override]
        cls,
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> ZooESAlgo:
        """``ESAlgo.load`` without the ``seed`` rl_zoo3 always passes (the env is seeded instead).

        Args:
            path: The model zip.
            env: The env to continue training on or to predict in (``None``: none).
            device: Torch device of the policy.
            custom_objects: As in ``ESAlgo.load``.
            print_system_info: As in ``ESAlgo.load``.
            force_reset: As in ``ESAlgo.load``.
            **kwargs: ``ESAlgo.load``'s overrides, plus ``seed``, which is ignored.

        Returns:
            The loaded model.
        """
        kwargs.pop("seed", None)
        return super().load(
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )
