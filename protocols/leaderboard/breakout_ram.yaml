# Leaderboard run of protocols/paper/breakout_ram.yaml at a budget a 2-core machine can finish.
#
# Generated from the paper protocol by changing only: name, description, seeds, budget,
# eval, executor (and entry-level budgets, which are replaced by the run budget), so every
# hyperparameter and its sourcing comment stay in the paper file. 180 s of training per run.
# Reproduce: es-bench run protocols/leaderboard/breakout_ram.yaml
name: lb-breakout-ram
description: Leaderboard budget (180 s of training per run) of protocols/paper/breakout_ram.yaml.
env: {id: es_bench/BreakoutRAM-v0}
seeds: [0, 1]
budget: {timesteps: 10_000_000, seconds: 180}
eval: {every_seconds: 30, episodes: 5, deterministic: true, max_episode_steps: 10_000}
threshold: {fractions: [0.1, 0.25]}   # reference: env (random 1.1, human 30.5)
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  dqn:
    algo: DQN
    policy: MlpPolicy
    policy_kwargs: {net_arch: [256, 256], activation_fn: ReLU}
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

  es:
    algo: ESAlgo
    policy: MlpPolicy
    policy_kwargs: {net_arch: [256, 256], activation_fn: ReLU}
    hyperparams:
      population_size: 50
      episodes_per_candidate: 5
      max_episode_steps: 10_000      # see the "Stalling" note in breakout.yaml
      sigma: 0.2
      learning_rate: 0.01
      antithetic: true
      fitness_shaping: zscore
      optimizer: sgd
      momentum: 0.0

# es_dqn dropped at this budget: ES on Breakout does not leave random play within 180 s here,
# so there is nothing to transfer. (The paper does claim that ES pretraining gives minimal or
# no improvement on Breakout; protocols/paper/breakout_ram.yaml keeps its es_dqn entry.)
