# Leaderboard run of protocols/paper/breakout.yaml at a budget a 2-core machine can finish.
#
# Generated from the paper protocol by changing only: name, description, seeds, budget,
# eval, executor (and entry-level budgets, which are replaced by the run budget), so every
# hyperparameter and its sourcing comment stay in the paper file. 180 s of training per run.
# ES deviates from the paper here (1 episode of at most 2000 steps per candidate, see the es entry)
# so that a generation fits the budget several times. Reproduce: es-bench run protocols/leaderboard/breakout.yaml
name: lb-breakout
description: Leaderboard budget (180 s of training per run) of protocols/paper/breakout.yaml.
env: {id: es_bench/Breakout-v0}
seeds: [0, 1]
budget: {timesteps: 10_000_000, seconds: 180}
eval: {every_seconds: 30, episodes: 5, deterministic: true, max_episode_steps: 10_000}
threshold: {fractions: [0.1, 0.25]}   # reference: env (random 1.1, human 30.5)
executor: {kind: local, jobs: 2, threads_per_run: 1}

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
    hyperparams:
      population_size: 50
      episodes_per_candidate: 1      # leaderboard budget: the paper's 5 episodes x 10k steps x 50
      max_episode_steps: 2_000       # candidates is one 2.5M-step generation, longer than the budget
      sigma: 0.2
      learning_rate: 0.01
      antithetic: true
      fitness_shaping: zscore
      optimizer: sgd
      momentum: 0.0

# es_dqn dropped at this budget: ES on Breakout does not leave random play within 180 s here,
# so there is nothing to transfer. (The paper does claim that ES pretraining gives minimal or
# no improvement on Breakout; protocols/paper/breakout.yaml keeps its es_dqn entry.)
