# Quick Flappy Bird study: ES vs DQN vs ES-pretrained DQN, 2 seeds, about 4 minutes on 2 cores.
#
# ES with the paper's hyperparameters; DQN with the tuned configuration of
# protocols/paper/flappy.yaml (`dqn_tuned`, chosen by the tuning store
# campaign/stores/flappy-tuning; the sources of every value are in that file). Every run is
# cut at 60 s of training wall-clock time (evaluation excluded) on the 1M-step horizon the
# paper gives DQN (its epsilon schedule is relative to that horizon). Two runs execute at a
# time, each on one core. Seconds depend on the machine (the run directory records it; a
# loaded machine gives fewer steps in 60 s); env steps to the threshold do not.
#
#   es-bench run protocols/quick/flappy.yaml      # -> runs/quick-flappy/
name: quick-flappy
description: ES vs DQN vs ES->DQN on FlappyBird-v0, 60 s of training per run, 2 seeds.
env: {id: FlappyBird-v0}
seeds: [0, 1]
budget: {timesteps: 1_000_000, seconds: 60}
# evaluations at 1000 env steps, then every 15% more (gaps at most 50,000 steps)
eval: {first_steps: 1000, ratio: 1.15, max_gap_steps: 50_000, episodes: 10, deterministic: true}
threshold: {definition: paper, fractions: [0.1, 0.25]}   # 25% x optimal 205 = 51.25
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    policy: MlpPolicy
    hyperparams:
      population_size: 16
      sigma: 0.05
      learning_rate: 0.005
      backend: serial        # one core per run; the executor runs two runs side by side
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}

  dqn:
    algo: DQN
    n_envs: 8
    hyperparams:
      learning_rate: 1.0e-3
      buffer_size: 50_000
      learning_starts: 1000
      batch_size: 64
      gamma: 0.99
      train_freq: 1
      gradient_steps: 4
      target_update_interval: 1000
      exploration_fraction: 0.05
      exploration_initial_eps: 1.0
      exploration_final_eps: 0.05
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}

  es_dqn:
    label: es->dqn
    algo: DQN
    n_envs: 8
    # 200k env steps of the `es` entry first (a few seconds here), charged to this run: its
    # curve starts with the ES phase and the 60 s budget includes it. The whole ES network
    # (output layer too) goes into q_net and q_net_target; its observation statistics into a
    # frozen VecNormalize. Epsilon 0.05 from the start, learning_starts 0; the replay buffer
    # is prefilled with 10k steps of the pretrained policy (charged too).
    pretrain: {from: es, timesteps: 200_000, prefill_steps: 10_000, fine_tune_defaults: false}
    hyperparams:
      learning_rate: 1.0e-3
      buffer_size: 50_000
      learning_starts: 0
      batch_size: 64
      gamma: 0.99
      train_freq: 1
      gradient_steps: 4
      target_update_interval: 1000
      exploration_fraction: 0.1
      exploration_initial_eps: 0.05
      exploration_final_eps: 0.05
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}
