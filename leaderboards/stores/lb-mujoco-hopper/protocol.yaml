# Leaderboard run of protocols/paper/mujoco.yaml at a budget a 2-core machine can finish.
#
# Generated from the paper protocol by changing only: name, description, seeds, budget,
# eval, executor (and entry-level budgets, which are replaced by the run budget), so every
# hyperparameter and its sourcing comment stay in the paper file. 120 s of training per run.
# Reproduce: es-bench run protocols/leaderboard/mujoco.yaml
name: lb-mujoco-hopper
description: Leaderboard budget (120 s of training per run) of protocols/paper/mujoco.yaml.
env: {id: es_bench/Hopper-v0}
seeds: [0, 1, 2]
budget: {timesteps: 6_553_600, seconds: 120}
eval: {every_seconds: 12, episodes: 5, deterministic: true}
threshold: {fractions: [0.1, 0.25, 0.5]}   # reference: env (optimal = the paper's max, 2500)
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    hyperparams:
      population_size: 40
      sigma: 0.02
      learning_rate: 0.01
      optimizer: adam
      backend: serial
    policy_kwargs: {net_arch: [32, 32, 32, 32], activation_fn: Tanh}

  ppo:
    algo: PPO
    vec_normalize: {norm_obs: true, norm_reward: false}
    policy_kwargs: {net_arch: [32, 32, 32, 32], activation_fn: Tanh}

  es_ppo:
    label: es->ppo
    algo: PPO
    vec_normalize: {norm_obs: true, norm_reward: false}
    pretrain:
      from: es
      seconds: 40                  # leaderboard budget: 40 s of ES, charged to the run
      counts_toward_budget: true
      transfer: {log_std_init: -1.0, update_obs_stats: true}
