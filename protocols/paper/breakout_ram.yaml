# The paper's Breakout study on the 128-byte RAM observation: "a multilayer perceptron with two
# hidden layers of 256 units each ... around 90,000 parameters" for DQN and ES alike (the
# original code never passed these kwargs and ran SB3's default 64x64; we follow the paper's
# text). The activation is not stated: ReLU (SB3 DQN's default). Everything else as in
# protocols/paper/breakout.yaml (read its comments); es_bench/BreakoutRAM-v0 scales the bytes
# to [0, 1] and ESAlgo additionally normalizes them with running statistics.
name: paper-breakout-ram
description: The paper's Breakout (RAM) protocol, DQN vs ES vs ES->DQN, MLP 256x256.
env: {id: es_bench/BreakoutRAM-v0}
seeds: [0, 1, 2, 3, 4]
budget: {timesteps: 10_000_000}
eval: {every_seconds: 300, episodes: 10, deterministic: true, max_episode_steps: 10_000}
threshold: {fractions: [0.1, 0.25]}   # reference: env (random 1.1, human 30.5)
executor: {kind: local, jobs: 1, threads_per_run: 2}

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
    budget: {timesteps: 25_000_000}   # ~ the paper's 500 generations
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

  es_dqn:
    label: es->dqn
    algo: DQN
    policy: MlpPolicy
    policy_kwargs: {net_arch: [256, 256], activation_fn: ReLU}
    env_kwargs: {clip_rewards: true}
    pretrain: {from: es, timesteps: 2_000_000, counts_toward_budget: false}
    hyperparams:
      learning_rate: 2.0e-4
      buffer_size: 100_000
      batch_size: 32
      train_freq: 4
      gradient_steps: 1
      target_update_interval: 1000
