# Leaderboard run of protocols/paper/halfcheetah.yaml at a budget a 2-core machine can finish.
#
# Generated from the paper protocol by changing only: name, description, seeds, budget,
# eval, executor (and entry-level budgets, which are replaced by the run budget), so every
# hyperparameter and its sourcing comment stay in the paper file. 120 s of training per run.
# Reproduce: es-bench run protocols/leaderboard/halfcheetah.yaml
name: lb-mujoco-halfcheetah
description: Leaderboard budget (120 s of training per run) of protocols/paper/halfcheetah.yaml.
env: {id: es_bench/HalfCheetah-v0}
seeds: [0, 1, 2]
budget: {timesteps: 6_553_600, seconds: 120}
eval: {every_seconds: 12, episodes: 5, deterministic: true}
threshold: {fractions: [0.1, 0.25, 0.5]}   # reference: env (optimal = the paper's max, 8000)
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

# es_ppo dropped at this budget: the paper shows ES-pretrained PPO curves for Hopper only.
