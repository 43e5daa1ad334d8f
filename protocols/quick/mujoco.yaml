# Quick MuJoCo study on Hopper: ES vs PPO vs ES-pretrained PPO with the choices of
# protocols/paper/mujoco.yaml (read its comments), every run cut at 60 s of training.
# About 4 minutes on 2 cores.
name: quick-mujoco-hopper
description: ES vs PPO vs ES->PPO on es_bench/Hopper-v0, 60 s of training per run, 2 seeds.
env: {id: es_bench/Hopper-v0}
seeds: [0, 1]
budget: {timesteps: 6_553_600, seconds: 60}
eval: {every_seconds: 6, episodes: 5, deterministic: true}
threshold: {fractions: [0.1, 0.25]}
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    hyperparams:
      population_size: 40
      sigma: 0.02
      learning_rate: 0.01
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
      seconds: 20
      transfer: {log_std_init: -1.0, update_obs_stats: true}
