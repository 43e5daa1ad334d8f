# The paper's Flappy Bird study ("Evolution Strategies for Deep RL pretraining", appendix
# "Parameters" > "Flappy Bird Training Parameters"): ES vs DQN vs ES-pretrained DQN.
#
# Where the paper (or its public code) is silent or disagrees, the choice is stated here:
# - Budget: the paper trains DQN for 1,000,000 env steps and ES for 1000 generations (a step
#   count that depends on episode lengths: about 1-2M steps here). Every entry gets the same
#   1,000,000 env steps, so time-to-threshold compares equal data budgets.
# - ES update: the paper's Algorithm 1 is plain gradient ascent on raw returns; its code (like
#   OpenAI-ES) used centered ranks and Adam. We keep ESAlgo's OpenAI-ES defaults (antithetic,
#   centered ranks, Adam) with the paper's population 16, sigma 0.05, learning rate 0.005.
# - ES fitness: the paper's code scored each candidate on one episode of a shared env, without
#   seeds; here each candidate plays its own seeded episode (episodes_per_candidate: 1).
# - Observation normalization: the paper's code had none; ESAlgo normalizes observations with
#   running statistics, and the transfer hands them to DQN in a frozen VecNormalize.
# - Transfer: the paper copied only the hidden layers into DQN (random output head, target net
#   not synced); es_bench copies the whole network into q_net and q_net_target.
# - ES pretraining length: not stated ("after training"); 200,000 ES env steps, charged to the
#   pretrained run's clock, with DQN then getting its full 1M steps as in the paper
#   (counts_toward_budget: false). Grid `pretrain.timesteps` to study other lengths.
# - Episode cap: the paper's env had none; FlappyBird-v0 stops at 1000 agent steps.
# - Seeds: not stated; 5. ES is trained "sequentially" in the paper: backend serial.
# - sigma grid: the paper discusses robustness to hyperparameters; ES runs are cheap, so ES is
#   also run at sigma 0.01 and 0.1 (DQN stays at the paper's values).
#
# Cost on a 2-core machine (2 runs at a time): roughly 30-40 minutes.
name: paper-flappy
description: The paper's Flappy Bird protocol, ES vs DQN vs ES->DQN, 1M env steps, 5 seeds.
env: {id: FlappyBird-v0}
seeds: [0, 1, 2, 3, 4]
budget: {timesteps: 1_000_000}
eval: {every_seconds: 10, episodes: 10, deterministic: true}
threshold: {fractions: [0.1, 0.25, 0.5]}
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    hyperparams:
      population_size: 16
      sigma: 0.05
      learning_rate: 0.005
      episodes_per_candidate: 1
      backend: serial
    # "two hidden layers of 64 units each and Tanh activation functions", argmax actions
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}
    grid: {sigma: [0.01, 0.05, 0.1]}

  dqn:
    algo: DQN
    n_envs: 8                      # "parallelized across 8 synchronous environments"
    hyperparams:
      learning_rate: 5.0e-5
      buffer_size: 10_000
      batch_size: 32
      gamma: 0.9
      exploration_initial_eps: 0.2   # "annealed linearly from 0.2 to 0.0001
      exploration_final_eps: 0.0001  #  over the first 10% of training"
      exploration_fraction: 0.1
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}

  es_dqn:
    label: es->dqn
    algo: DQN
    n_envs: 8
    pretrain:
      from: es                     # the es entry's base hyperparameters (sigma 0.05)
      timesteps: 200_000
      counts_toward_budget: false
      # fine_tune_defaults (default true): epsilon 0.05 from the first step and
      # learning_starts 0, so the pretrained policy drives the early data; the paper's fresh
      # DQN would act at random first. Set false for the paper's literal schedule.
      prefill_steps: 10_000        # fill the 10k replay buffer with the pretrained policy
    hyperparams:
      learning_rate: 5.0e-5
      buffer_size: 10_000
      batch_size: 32
      gamma: 0.9
