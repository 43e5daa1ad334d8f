# Tuning store of the Flappy Bird comparison: a DQN grid and an ES grid of the same size, each
# run at the same env-step budget, on tuning seeds that the 10-seed comparison does not use.
#
#   es-bench run protocols/campaign/flappy_tuning.yaml --out campaign/stores/flappy-tuning
#
# Why: the paper's DQN (protocols/paper/flappy.yaml, dqn_paper) and SB3's defaults never left
# the no-flap policy in 1M steps here, so a comparison with them grades the baseline, not DQN.
# dqn_tuned's starting point is rl-baselines3-zoo's tuned DQN for the closest zoo tasks
# (Acrobot-v1 / LunarLander-v2: a small observation vector, 2-4 discrete actions); this grid
# picks its learning rate and update rate. Selection rule (written before the runs): the grid
# point with the fewest median env steps to 25% of optimal over the tuning seeds, ties broken
# by the higher final-return IQM. ES gets a grid of the same size (sigma x learning rate) at
# the same budget: 9 points x 2 seeds x 300,000 steps each side, so DQN's tuning budget is
# not smaller than ES's (the ES hyperparameters of the comparison are the paper's, untuned).
#
# Every learning argument is written out (`es-bench validate` lists them); sources as in
# protocols/paper/flappy.yaml: paper, code (the original code), zoo, ours.
# Cost measured on the 2-core VM: see campaign/README.md.
name: campaign-flappy-tuning
description: Tuning grids for Flappy Bird, DQN (learning rate x gradient steps) and ES (sigma x learning rate), 300k steps, tuning seeds 100-101.
env: {id: FlappyBird-v0}
seeds: [100, 101]
budget: {timesteps: 300_000}
eval: {first_steps: 1000, ratio: 1.15, max_gap_steps: 50_000, episodes: 10, deterministic: true}
threshold: {definition: paper, fractions: [0.25, 0.5]}
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    policy: MlpPolicy                    # source: paper
    hyperparams:
      population_size: 16                # source: paper
      sigma: 0.05                        # source: paper (grid below)
      learning_rate: 0.005               # source: paper (grid below)
      episodes_per_candidate: 1          # source: code
      antithetic: true                   # source: ours (OpenAI-ES)
      fitness_shaping: centered_rank     # source: ours (OpenAI-ES)
      optimizer: adam                    # source: ours (OpenAI-ES)
      momentum: 0.9                      # source: ours (unused with adam)
      beta1: 0.9                         # source: ours
      beta2: 0.999                       # source: ours
      weight_decay: 0.0                  # source: code
      normalize_observations: true       # source: ours
      clip_obs: 10.0                     # source: ours
      max_episode_steps: null            # source: ours (the env's 1000-step cap)
      backend: serial                    # no effect on results
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}   # source: paper
    grid:
      sigma: [0.01, 0.05, 0.1]
      learning_rate: [0.0025, 0.005, 0.01]

  dqn:
    algo: DQN
    policy: MlpPolicy                    # source: paper
    n_envs: 8                            # source: paper
    hyperparams:
      learning_rate: 5.0e-4              # grid below (zoo: 6.3e-4)
      buffer_size: 50_000                # source: zoo
      learning_starts: 1000              # source: ours (zoo: 0)
      batch_size: 64                     # source: ours (zoo: 128)
      tau: 1.0                           # source: zoo (SB3's default)
      gamma: 0.99                        # source: zoo
      train_freq: 1                      # source: ours (one vector step of 8 envs)
      gradient_steps: 2                  # grid below: 1, 2, 4 updates per 8 transitions
      replay_buffer_class: null          # source: zoo
      replay_buffer_kwargs: null         # source: zoo
      optimize_memory_usage: false       # source: zoo
      n_steps: 1                         # source: zoo
      target_update_interval: 1000       # source: ours (zoo: 250)
      exploration_fraction: 0.1666667    # source: ours: 50,000 of the 300,000 steps, the same
                                         #   schedule as dqn_tuned over 1M (zoo: 0.12)
      exploration_initial_eps: 1.0       # source: zoo
      exploration_final_eps: 0.05        # source: ours (zoo: 0.1)
      max_grad_norm: 10                  # source: zoo (SB3's default)
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}   # source: paper (transferable)
    grid:
      learning_rate: [2.5e-4, 5.0e-4, 1.0e-3]
      gradient_steps: [1, 2, 4]
