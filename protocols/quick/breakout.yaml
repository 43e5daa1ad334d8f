# Quick Breakout study on the RAM observation (the pixel CNN is far too slow for minutes):
# DQN vs ES vs ES-pretrained DQN with the paper's RAM network (MLP 256x256) and its
# hyperparameters (see protocols/paper/breakout.yaml and breakout_ram.yaml), every run cut at
# 45 s of training (an ES run stops at the end of the generation that crosses it), episodes
# cut at 1000 agent steps (a deterministic policy that never presses FIRE after losing a life
# otherwise stalls until the 27k-step limit). About 5 minutes on 2 cores. Expect little
# learning at this budget: this checks the pipeline and gives the first part of the curves.
name: quick-breakout-ram
description: DQN vs ES vs ES->DQN on es_bench/BreakoutRAM-v0, 45 s of training per run, 2 seeds.
env: {id: es_bench/BreakoutRAM-v0}
seeds: [0, 1]
budget: {timesteps: 10_000_000, seconds: 45}
eval: {every_seconds: 15, episodes: 3, deterministic: true, max_episode_steps: 1000}
threshold: {fractions: [0.05, 0.25]}
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  dqn:
    algo: DQN
    env_kwargs: {clip_rewards: true}
    hyperparams:
      learning_rate: 2.0e-4
      buffer_size: 100_000
      batch_size: 32
      train_freq: 4
      target_update_interval: 1000
      exploration_initial_eps: 0.1
      exploration_final_eps: 0.01
      exploration_fraction: 0.01     # 10% of the ~1M steps that fit in 60 s... of a 10M horizon
      learning_starts: 5000
    policy_kwargs: {net_arch: [256, 256], activation_fn: ReLU}

  es:
    algo: ESAlgo
    hyperparams:
      population_size: 8             # the paper's 50 x 5 full games take minutes per generation here
      episodes_per_candidate: 1
      max_episode_steps: 1000        # training episodes too (see above)
      sigma: 0.2
      learning_rate: 0.01
      fitness_shaping: zscore
      optimizer: sgd
      momentum: 0.0
      backend: serial
    policy_kwargs: {net_arch: [256, 256], activation_fn: ReLU}

  es_dqn:
    label: es->dqn
    algo: DQN
    env_kwargs: {clip_rewards: true}
    pretrain: {from: es, seconds: 20}
    hyperparams:
      learning_rate: 2.0e-4
      buffer_size: 100_000
      batch_size: 32
      train_freq: 4
      target_update_interval: 1000
