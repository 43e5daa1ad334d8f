"""The reference scores of es_bench/Breakout-v0 and es_bench/BreakoutRAM-v0."""

from __future__ import annotations

from es_bench.envs.atari.settings import BREAKOUT_ID, BREAKOUT_RAM_ID, GAME_MAX_SCORE, HUMAN_SCORE
from es_bench.envs.scores import ReferenceScores, measured_random

_HUMAN_SOURCE = (
    "human reference score 30.5 of the Atari-57 human-normalised-score tables (e.g. DeepMind's "
    "dqn_zoo atari_data.py, random 1.7); es_bench's Breakout optimum because the game maximum "
    f"{GAME_MAX_SCORE:g} would put 25% of optimal (~217) beyond every run of the study"
)


_TRIVIAL_SOURCE = (
    "the uniform random policy, as measured for `random` (Breakout's do-nothing policy never "
    "launches the ball and scores 0, below what pressing buttons at random earns)"
)


def references() -> tuple[ReferenceScores, ...]:
    """The reference scores of both Breakout envs (collected by :mod:`es_bench.envs.reference`).

    Breakout's trivial policy is the random one: its ``trivial`` is its ``random``.
    """
    out = []
    for env_id in (BREAKOUT_ID, BREAKOUT_RAM_ID):
        random, source = measured_random(env_id)
        out.append(
            ReferenceScores(env_id, random, source, HUMAN_SCORE, _HUMAN_SOURCE, random, _TRIVIAL_SOURCE)
        )
    return tuple(out)
