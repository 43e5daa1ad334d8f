"""Weight transfer from an :class:`~es_bench.algos.ESAlgo` policy into SB3 DQN and PPO.

The paper's own code copied only the hidden layers into DQN (leaving a random output head), never
synced DQN's target network and gave PPO's actor a different activation than ES trained with.
By default (``mode="exact"``) the transfer here is a copy of the *whole* function the ES policy
computes, so a freshly transferred model acts exactly like the ES policy:

* :func:`es_to_dqn` copies the ES features extractor and MLP into ``dqn.q_net`` **and**
  ``dqn.q_net_target``; the greedy DQN action (argmax of the Q-values) is the ES action.
* :func:`es_to_ppo` copies them into PPO's actor (``pi_features_extractor``,
  ``mlp_extractor.policy_net`` and ``action_net``) and sets ``log_std``; the critic
  (``mlp_extractor.value_net``, ``value_net`` and a separate ``vf_features_extractor``) keeps its
  fresh initialisation; the deterministic PPO action is the ES action.
* ``mode="paper"`` reproduces the paper's code instead (:data:`TRANSFER_MODES`): for DQN the
  hidden layers only go into ``q_net`` (fresh output layer from the DQN's own seed, target
  network not synced); for PPO the actor is copied as in exact mode but its activation may
  differ from the ES one.
* :func:`transfer_policy_kwargs` returns the ``policy_kwargs`` that build a DQN or PPO with the
  ES architecture, so nobody hand-matches layer sizes.

Observation normalisation. ES keeps running observation statistics (``es_model.obs_rms``) and
feeds ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` to its network. DQN and
PPO get the very same transform from an SB3 :class:`~stable_baselines3.common.vec_env.VecNormalize`
wrapped around their training env, with the ES statistics, ``epsilon`` and ``clip_obs``
(:func:`es_vec_normalize`). This is exact, clipping included (folding the affine map into the
first Linear layer would not be), it is the mechanism SB3 users already save and load
(``VecNormalize.save``), and SB3's replay buffer stores raw observations and normalises them
when sampling, so DQN stays consistent even when the statistics keep updating. The statistics are
frozen by default (``update_obs_stats=False``), which keeps the transferred function fixed;
``update_obs_stats=True`` lets them continue from the ES counts. Evaluation envs must be wrapped
the same way: ``es_vec_normalize(es_model, eval_env)`` (frozen), or SB3's
``sync_envs_normalization`` when the statistics are updating (``EvalCallback`` does this itself).

Fine-tuning DQN. A fresh SB3 DQN acts uniformly at random for ``learning_starts`` steps and then
with ``exploration_initial_eps=1.0``, so a pretrained policy would not drive a single action early
on. :func:`pretrained_dqn_kwargs` gives constructor arguments with a small constant epsilon and
``learning_starts=0``; :func:`prefill_replay_buffer` fills the replay buffer with transitions of
the pretrained (epsilon-greedy) policy instead of SB3's random warm-up. See
``docs/pretraining.md``.

Every check runs before anything is copied: a mismatch raises
:class:`~es_bench.errors.TransferError` naming the first mismatching layer with both shapes, and
the target model is left as it was.

Modules, one job each: :mod:`.source` (what the ES model exposes), :mod:`.checks` (checks of
the target model and env, the error messages), :mod:`.layers` (layer matching, copy with
rollback), :mod:`.normalization` (ES statistics in a VecNormalize), :mod:`.policy_kwargs`,
:mod:`.dqn` and :mod:`.ppo`. The public API is what this package exports.
"""

from __future__ import annotations

from es_bench.algos.transfer.checks import TRANSFER_MODES
from es_bench.algos.transfer.dqn import (
    PRETRAINED_DQN_EPS,
    es_to_dqn,
    fine_tune_dqn_defaults,
    prefill_replay_buffer,
    pretrained_dqn_kwargs,
)
from es_bench.algos.transfer.normalization import es_vec_normalize
from es_bench.algos.transfer.policy_kwargs import transfer_policy_kwargs
from es_bench.algos.transfer.ppo import es_to_ppo

__all__ = [
    "PRETRAINED_DQN_EPS",
    "TRANSFER_MODES",
    "es_to_dqn",
    "es_to_ppo",
    "es_vec_normalize",
    "fine_tune_dqn_defaults",
    "prefill_replay_buffer",
    "pretrained_dqn_kwargs",
    "transfer_policy_kwargs",
]
