# Quick Flappy Bird study: ES vs DQN vs ES-pretrained DQN, 2 seeds, about 4 minutes on 2 cores.
#
# ES with the paper's hyperparameters; DQN with the tuned configuration of
# protocols/paper/flappy.yaml (`dqn_tuned`, chosen by the tuning store
# campaign/stores/flappy-tuning; the sources of every value are in that file). Budgets are in
# env steps, so the results (curves, returns, steps to the threshold) are the same on any
# machine and under any load; only the seconds move. ES gets 1M env steps (about 15-20 s on
# one core), DQN 60,000 (about a minute), ES->DQN 270,000 (200,000 of ES, 10,000 of buffer
# prefill, 60,000 of DQN). DQN's epsilon decays over its first 50,000 steps, as over 5% of the
# 1M-step horizon the paper gives DQN (exploration_fraction 50,000 / 60,000). Two runs execute
# at a time, each on one core.
#
#   es-bench run protocols/quick/flappy.yaml      # -> runs/quick-flappy/
name: quick-flappy
description: ES vs DQN vs ES->DQN on FlappyBird-v0, 2 seeds, budgets in env steps (ES 1M, DQN 60k, ES->DQN 270k).
env: {id: FlappyBird-v0}
seeds: [0, 1]
budget: {timesteps: 1_000_000}
# evaluations at 1000 env steps, then every 15% more (gaps at most 50,000 steps)
eval: {first_steps: 1000, ratio: 1.15, max_gap_steps: 50_000, episodes: 10, deterministic: true}
threshold: {definition: paper, fractions: [0.1, 0.25]}   # 25% x optimal 205 = 51.25
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    policy: MlpPolicy
    hyperparams:
      population_size: 16
      sigma: 0.05
      learning_rate: 0.005
      backend: serial        # one core per run; the executor runs two runs side by side
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}

  dqn:
    algo: DQN
    n_envs: 8
    budget: {timesteps: 60_000}
    hyperparams:
      learning_rate: 1.0e-3
      buffer_size: 50_000
      learning_starts: 1000
      batch_size: 64
      gamma: 0.99
      train_freq: 1
      gradient_steps: 4
      target_update_interval: 1000
      exploration_fraction: 0.8333333333333334   # 50,000 of 60,000 steps
      exploration_initial_eps: 1.0
      exploration_final_eps: 0.05
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}

  es_dqn:
    label: es->dqn
    algo: DQN
    n_envs: 8
    # 200k env steps of the `es` entry first (a few seconds here), charged to this run: its
    # curve starts with the ES phase and the 60 s budget includes it. The whole ES network
    # (output layer too) goes into q_net and q_net_target; its observation statistics into a
    # frozen VecNormalize. Epsilon 0.05 from the start, learning_starts 0; the replay buffer
    # is prefilled with 10k steps of the pretrained policy (charged too).
    budget: {timesteps: 270_000}   # ES 200,000 + prefill 10,000 + DQN 60,000
    pretrain: {from: es, timesteps: 200_000, prefill_steps: 10_000, fine_tune_defaults: false}
    hyperparams:
      learning_rate: 1.0e-3
      buffer_size: 50_000
      learning_starts: 0
      batch_size: 64
      gamma: 0.99
      train_freq: 1
      gradient_steps: 4
      target_update_interval: 1000
      exploration_fraction: 0.1
      exploration_initial_eps: 0.05
      exploration_final_eps: 0.05
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}
