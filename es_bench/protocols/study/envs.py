"""The id a protocol's envs are made with, as against the id the protocol is written with.

A protocol names its env as its author wrote it (``env: {id: FlappyBird-v0}``), and that
written id is what the run ids, the protocol hash and the stored configurations hold, so a
store keeps resuming under the same ids whichever packages are installed. Every env a run or
``es-bench validate`` makes (training envs, ESAlgo's env, the ES phase of a pretrained run,
evaluation envs) and the reference scores its thresholds come from are looked up under
:func:`make_id` of it instead: :func:`es_bench.envs.resolve_env_id`, which turns
``FlappyBird-v0`` into ``es_bench/FlappyBird-v0`` when another package (flappy-bird-gymnasium)
holds the bare id, so that es_bench's reference scores are only ever applied to es_bench's env.
"""

from __future__ import annotations


def make_id(env_id: str) -> str:
    """The id to make a protocol's env with (``gym.make``, ``gym.make_vec``, ``make_sb3_vec_env``).

    Args:
        env_id: The env id as the protocol writes it (``RunSpec.env_id``, ``protocol.env.id``).

    Returns:
        ``env_id`` itself, or ``es_bench/FlappyBird-v0`` for ``FlappyBird-v0`` while another
        package holds the bare id (warned about once, :class:`es_bench.envs.EnvIdClashWarning`).
        Never hash or store it: the written id is the run's identity.
    """
    from es_bench.envs import resolve_env_id  # registers es_bench's envs; imports Gymnasium

    return resolve_env_id(env_id)
