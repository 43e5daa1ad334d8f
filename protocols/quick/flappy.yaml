# Quick Flappy Bird study: ES vs DQN vs ES-pretrained DQN, 2 seeds, about 4 minutes on 2 cores.
#
# The paper's Flappy Bird hyperparameters (see protocols/paper/flappy.yaml for the sources),
# with every run cut at 60 s of training wall-clock time (evaluation excluded) on the 1M-step
# horizon the paper gives DQN (its epsilon schedule is relative to that horizon). Two runs
# execute at a time, each on one core. Times depend on the machine; the run directory records
# it (es-bench report shows it).
#
#   es-bench run protocols/quick/flappy.yaml      # -> runs/quick-flappy/
name: quick-flappy
description: ES vs DQN vs ES->DQN on FlappyBird-v0, 60 s of training per run, 2 seeds.
env: {id: FlappyBird-v0}
seeds: [0, 1]
budget: {timesteps: 1_000_000, seconds: 60}
eval: {every_seconds: 5, episodes: 10, deterministic: true}
threshold: {fractions: [0.1, 0.25]}   # reference: env (random 0.78, optimal 205 -> 25% = 51.8)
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
      learning_rate: 5.0e-5
      buffer_size: 10_000
      batch_size: 32
      gamma: 0.9
      exploration_initial_eps: 0.2
      exploration_final_eps: 0.0001
      exploration_fraction: 0.1
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}

  es_dqn:
    label: es->dqn
    algo: DQN
    n_envs: 8
    # 200k env steps of the `es` entry first (about 20 s here), charged to this run: its curve
    # starts with the ES phase and the 60 s budget includes it. The whole ES network (output
    # layer too) goes into q_net and q_net_target; its observation statistics into a frozen
    # VecNormalize. fine_tune_defaults: epsilon 0.05 from the start, learning_starts 0; the
    # replay buffer is prefilled with 10k steps of the pretrained policy (charged too).
    pretrain: {from: es, timesteps: 200_000, prefill_steps: 10_000}
    hyperparams:
      learning_rate: 5.0e-5
      buffer_size: 10_000
      batch_size: 32
      gamma: 0.9
