# The paper's Breakout study on pixels (appendix "Parameters" > "Breakout Training
# Parameters"): DQN with a CNN vs ES with the same CNN, and ES-pretrained DQN (the paper claims
# ES pretraining gives minimal or no improvement on Breakout). The CNN is SB3's NatureCNN, as
# in the original code: 1.69M parameters with the 4-action head (the paper says "approximately
# 850,000"). The RAM variant is protocols/paper/breakout_ram.yaml.
#
# Choices where the paper is silent or its code disagrees:
# - Env: es_bench/Breakout-v0 (ALE Breakout-v5 settings, sticky actions 0.25, frame skip 4
#   applied once: the paper's code skipped frames twice), full 5-life games for every
#   algorithm and for evaluation (the paper's code scored ES on one clipped life while DQN was
#   scored on full games). DQN trains on clipped rewards (entry env_kwargs), evaluation always
#   reports the raw game score.
# - Budget: not stated for DQN; ES ran 500 generations of 50 candidates x 5 episodes, about
#   25M env steps at the scores ES reaches (~200 agent steps per game). DQN gets 10M env steps
#   (the usual Atari budget), ES 25M.
# - DQN: epsilon "decayed from 0.1 to 0.01 over time" (the paper; the original code ran
#   1.0 -> 0.01): over the first 10% (SB3's default fraction). learning_starts is not stated: SB3's Atari value 100k would be 1% of the budget;
#   we use 50k. The 100k-frame replay buffer stores 84x84x4 uint8 observations
#   (optimize_memory_usage halves it to ~2.8 GB; it needs handle_timeout_termination: false).
# - ES update: "reward-weighted average of perturbations, normalized by the population standard
#   deviation" = z-scored fitness with plain gradient steps: fitness_shaping zscore,
#   optimizer sgd without momentum, as the original code ran it (population 50, sigma 0.2,
#   lr 0.01, 5 episodes per candidate). Antithetic ("symmetric") noise.
# - ES pretraining length: not stated; 2M ES env steps, charged, DQN then gets its 10M.
# - Stalling: a deterministic policy that never presses FIRE after losing a life waits for the
#   27,000-step time limit (no reward meanwhile). ES training episodes and evaluation episodes
#   are cut at 10,000 agent steps (40,000 frames); DQN's epsilon-greedy training presses FIRE
#   eventually and keeps the env's own limit.
# - Seeds: not stated; 5.
name: paper-breakout
description: The paper's Breakout (pixels) protocol, DQN vs ES vs ES->DQN.
env: {id: es_bench/Breakout-v0}
seeds: [0, 1, 2, 3, 4]
budget: {timesteps: 10_000_000}
eval: {every_seconds: 300, episodes: 10, deterministic: true, max_episode_steps: 10_000}
threshold: {fractions: [0.1, 0.25]}   # reference: env (random 1.1, human 30.5)
executor: {kind: local, jobs: 1, threads_per_run: 2}

algorithms:
  dqn:
    algo: DQN
    policy: CnnPolicy
    env_kwargs: {clip_rewards: true}
    hyperparams:
      learning_rate: 2.0e-4
      buffer_size: 100_000
      batch_size: 32
      train_freq: 4
      gradient_steps: 1
      target_update_interval: 1000
      exploration_initial_eps: 0.1
      exploration_final_eps: 0.01
      exploration_fraction: 0.1
      learning_starts: 50_000
      optimize_memory_usage: true
      replay_buffer_kwargs: {handle_timeout_termination: false}

  es:
    algo: ESAlgo
    policy: CnnPolicy
    budget: {timesteps: 25_000_000}   # ~ the paper's 500 generations
    hyperparams:
      population_size: 50
      episodes_per_candidate: 5
      max_episode_steps: 10_000      # see "Stalling" above
      sigma: 0.2
      learning_rate: 0.01
      antithetic: true
      fitness_shaping: zscore
      optimizer: sgd
      momentum: 0.0

  es_dqn:
    label: es->dqn
    algo: DQN
    policy: CnnPolicy
    env_kwargs: {clip_rewards: true}
    pretrain: {from: es, timesteps: 2_000_000, counts_toward_budget: false}
    hyperparams:
      learning_rate: 2.0e-4
      buffer_size: 100_000
      batch_size: 32
      train_freq: 4
      gradient_steps: 1
      target_update_interval: 1000
      optimize_memory_usage: true
      replay_buffer_kwargs: {handle_timeout_termination: false}
