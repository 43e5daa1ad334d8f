"""A perfect Flappy Bird player: exact search over every reachable bird state.

Pipes move independently of the bird, so for a given seed the whole pipe schedule is fixed,
and the bird's state after an agent step is a few integers (y, velocity, thrust flags). The
planner keeps the set of all distinct live states reachable after each step (breadth first,
both actions from every state) until the step limit. If any state survives, replaying its
action sequence survives every step and passes every pipe that reaches the bird: the optimal
return of that episode. If none survives, no policy survives that seed (some gap sequences
cannot be flown with PLE's climb rate of 16 px per 4-frame step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium.utils import seeding

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.engine import FlappyEngine


@dataclass(frozen=True)
class Plan:
    """Result of :func:`plan_episode`.

    Attributes:
        seed: The seed passed to ``env.reset(seed=...)``.
        actions: The action sequence of a longest-surviving bird.
        survived: Whether the bird survives all ``max_steps`` steps.
        max_states: The largest number of distinct live states held at one step.
    """

    seed: int
    actions: list[int]
    survived: bool
    max_states: int


def plan_episode(
    seed: int, max_steps: int = C.MAX_EPISODE_STEPS, frame_skip: int = C.FRAME_SKIP
) -> Plan:
    """Find an action sequence that survives ``max_steps`` steps of the game ``seed`` gives.

    Args:
        seed: The seed the env is reset with (``env.reset(seed=seed)``).
        max_steps: Agent steps to survive.
        frame_skip: Frames per agent step.

    Returns:
        A :class:`Plan`; when no bird survives, ``actions`` is a sequence that survives longest
        (the last action kills it).
    """
    frames = max_steps * frame_skip
    blocks = frames // (4 * C.GAP_BUFFER) + 2  # > one pipe per 36 frames, plus margin
    template = FlappyEngine(1, frame_skip=frame_skip, gap_blocks=blocks)
    template.reset([0], [seeding.np_random(seed)[0]])
    state = np.array([[template.y[0], template.vel[0], template.thrust[0], template.flapped[0]]])
    parents: list[np.ndarray] = []
    actions: list[np.ndarray] = []
    max_states = 1
    for _ in range(max_steps):
        k = len(state)
        batch = FlappyEngine(2 * k, frame_skip=frame_skip, gap_blocks=blocks)
        batch.copy_pipes(template, 0, slice(None))
        both = np.concatenate([state, state])
        batch.set_bird_state(both[:, 0], both[:, 1], both[:, 2], both[:, 3])
        flap = np.repeat([False, True], k)
        batch.step(flap)
        alive = np.flatnonzero(batch.alive)
        if alive.size == 0:
            actions.append(np.array([0]))
            parents.append(np.array([0]))
            return Plan(seed, _backtrack(parents, actions), False, max_states)
        cand = np.stack([batch.y, batch.vel, batch.thrust, batch.flapped], axis=1)[alive]
        state, first = np.unique(cand, axis=0, return_index=True)
        parents.append(alive[first] % k)
        actions.append((alive[first] >= k).astype(np.int64))
        max_states = max(max_states, len(state))
        # pipes are the same in every live row (dead rows stop updating), so copy a live one
        template.copy_pipes(batch, int(alive[0]), 0)
    return Plan(seed, _backtrack(parents, actions), True, max_states)


def _backtrack(parents: list[np.ndarray], actions: list[np.ndarray]) -> list[int]:
    out: list[int] = []
    node = 0
    for par, act in zip(reversed(parents), reversed(actions), strict=True):
        out.append(int(act[node]))
        node = int(par[node])
    return out[::-1]
