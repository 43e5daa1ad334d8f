# The paper's Flappy Bird study ("Evolution Strategies for Deep RL pretraining", appendix
# "Parameters" > "Flappy Bird Training Parameters"): ES vs DQN vs ES-pretrained DQN, each DQN
# entry in two variants:
#   dqn_paper, es_dqn_paper  the paper's text; where it is silent, the original code's values,
#                            and the original code's transfer (transfer mode paper);
#   dqn_tuned, es_dqn        a competent DQN, starting from rl-baselines3-zoo's tuned DQN for
#                            Acrobot-v1 / LunarLander-v2 (the closest zoo tasks: two to four
#                            discrete actions, a small observation vector), and the exact transfer.
# Every argument that shapes learning is written out, each with its source: "paper" (the
# paper's text), "code" (the original code), "zoo" (rl-baselines3-zoo), "ours" (our choice).
# `es-bench validate protocols/paper/flappy.yaml` lists them: no entry leaves one to a default.
#
# Common to every entry:
# - Budget: the paper trains DQN for 1,000,000 env steps and ES for 1000 generations (a step
#   count that depends on episode lengths: about 1-2M steps here; the original code ran 3000).
#   Every entry gets 1,000,000 env steps, so time-to-threshold compares equal data budgets.
# - Env: FlappyBird-v0 with the paper's rewards (+0.1 per step alive, +1 per pipe, -1 on death;
#   the original code paid +0.1 per frame, i.e. +0.4 per agent step, and -5 on death) and a
#   1000-agent-step episode cap (the paper's env had none).
# - Network: "two hidden layers of 64 units each and Tanh activation functions" (paper) for ES
#   and every DQN, so that ES weights transfer (zoo's DQNs use 256x256 ReLU).
# - Seeds: not stated; 10. The sigma grid of ES: the paper discusses robustness to
#   hyperparameters and ES runs are cheap, so ES also runs at sigma 0.01 and 0.1.
#
# Cost of the original code's DQN update schedule (train_freq 1, gradient_steps 16): with the
# paper's 8 envs that is 2 gradient updates per env step, 2M updates in 1M steps (SB3's
# defaults, which an earlier version of this file left in place, make 31,250). Measured on the
# 2-core development VM (SB3 2.9.2, torch 1 thread, CPU seconds of `DQN.learn` on
# FlappyBird-v0, 64x64 Tanh, batch 32): 3.6 ms per env step, i.e. about 1 hour per 1M-step run
# (the code's own n_envs 1 makes it 16 updates per step: 26 ms per step, 7 hours per run).
# dqn_paper and es_dqn_paper therefore keep the literal schedule but stop after 900 s of
# training (budget.seconds: about 250,000 env steps on a free core); their epsilon schedule
# still runs over the paper's 1M steps, so it ends (at 100,000 steps) inside that budget.
# dqn_tuned's learning rate and update rate come from the tuning store
# (protocols/campaign/flappy_tuning.yaml: a 3 x 3 grid of learning rate x gradient steps, 2
# tuning seeds, 300k steps; `python scripts/select_tuned.py campaign/stores/flappy-tuning
# --entry dqn` applies its rule): learning rate 1e-3 with 4 updates per 8 transitions reached
# 25% after a median 19,004 env steps; every one of the 9 grid points reached it on both seeds.
# Its cost: 1.15 CPU ms per env step (about 19 CPU minutes per 1M-step run), measured there.
#
# Cost of the whole protocol on the 2-core VM: about 13 CPU hours (ES 30 runs: 10 minutes;
# dqn_tuned 10 x 19 min; es_dqn 20 x 20 min; dqn_paper and es_dqn_paper 30 x 15 min), run as
# the campaign's stages (`es-bench run --only ...`, campaign/README.md).
name: paper-flappy
description: The paper's Flappy Bird protocol, ES vs DQN vs ES->DQN (paper and tuned DQN), 1M steps, 10 seeds.
env: {id: FlappyBird-v0}
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
budget: {timesteps: 1_000_000}
# Evaluations on a geometric env-step schedule (1000, then x1.15, gaps at most 50,000 steps):
# every crossing is measured to within 15% of its step count (plus one ES generation).
eval: {first_steps: 1000, ratio: 1.15, max_gap_steps: 50_000, episodes: 10, deterministic: true}
# Thresholds as the paper defines them: a share of the optimal return (optimal x fraction).
threshold: {definition: paper, fractions: [0.25, 0.5, 0.75]}
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    policy: MlpPolicy                    # source: paper (argmax over the action scores)
    hyperparams:
      population_size: 16                # source: paper
      sigma: 0.05                        # source: paper (grid below)
      learning_rate: 0.005               # source: paper
      episodes_per_candidate: 1          # source: code (one episode per candidate; here each
                                         #   candidate plays its own seeded episode, the code
                                         #   shared one unseeded env)
      antithetic: true                   # source: ours (OpenAI-ES; the paper's Algorithm 1
                                         #   draws independent noise)
      fitness_shaping: centered_rank     # source: ours (OpenAI-ES); the code z-scored returns
      optimizer: adam                    # source: ours (OpenAI-ES); the code took plain SGD
                                         #   steps (Algorithm 1: theta += alpha * g)
      momentum: 0.9                      # source: ours (es_bench's value; unused with adam)
      beta1: 0.9                         # source: ours (Adam's usual value)
      beta2: 0.999                       # source: ours (Adam's usual value)
      weight_decay: 0.0                  # source: code (no L2)
      normalize_observations: true       # source: ours (the code had none); the statistics
                                         #   travel to DQN in a frozen VecNormalize
      clip_obs: 10.0                     # source: ours (VecNormalize's value)
      max_episode_steps: null            # source: ours (the env's 1000-step cap)
      backend: serial                    # source: paper ("trained sequentially"); no effect
                                         #   on results, every backend gives the same ones
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}   # source: paper
    grid: {sigma: [0.01, 0.05, 0.1]}     # source: ours (see above)

  dqn_paper:
    label: dqn (paper)
    algo: DQN
    policy: MlpPolicy                    # source: paper
    n_envs: 8                            # source: paper ("parallelized across 8 synchronous
                                         #   environments"); the code ran 1
    budget: {timesteps: 1_000_000, seconds: 900}   # source: paper (1M steps); ours: the
                                         #   seconds cap (cost above)
    hyperparams:
      learning_rate: 5.0e-5              # source: paper
      buffer_size: 10_000                # source: paper
      learning_starts: 1000              # source: code
      batch_size: 32                     # source: paper
      tau: 1.0                           # source: code (SB3's default: hard target updates)
      gamma: 0.9                         # source: paper
      train_freq: 1                      # source: code
      gradient_steps: 16                 # source: code
      replay_buffer_class: null          # source: code (SB3's ReplayBuffer)
      replay_buffer_kwargs: null         # source: code
      optimize_memory_usage: false       # source: code
      n_steps: 1                         # source: code (1-step TD targets)
      target_update_interval: 1000       # source: code
      exploration_fraction: 0.1          # source: paper ("annealed linearly from 0.2 to
      exploration_initial_eps: 0.2       #   0.0001 over the first 10% of training")
      exploration_final_eps: 0.0001      # source: paper
      max_grad_norm: 10                  # source: code (SB3's default); Adam and the Huber
                                         #   loss are SB3's too, as in the code
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}   # source: paper

  dqn_tuned:
    label: dqn (tuned)
    algo: DQN
    policy: MlpPolicy                    # source: paper
    n_envs: 8                            # source: paper (8 envs; zoo: 1)
    hyperparams:
      learning_rate: 1.0e-3              # source: tuning (campaign/stores/flappy-tuning; zoo: 6.3e-4)
      buffer_size: 50_000                # source: zoo
      learning_starts: 1000              # source: ours (zoo: 0)
      batch_size: 64                     # source: ours (zoo: 128)
      tau: 1.0                           # source: zoo (SB3's default)
      gamma: 0.99                        # source: zoo
      train_freq: 1                      # source: ours (one vector step of the 8 envs)
      gradient_steps: 4                  # source: tuning: 4 updates per 8 transitions (zoo: 1 per 4)
      replay_buffer_class: null          # source: zoo
      replay_buffer_kwargs: null         # source: zoo
      optimize_memory_usage: false       # source: zoo
      n_steps: 1                         # source: zoo
      target_update_interval: 1000       # source: ours (zoo: 250)
      exploration_fraction: 0.05         # source: ours: 50,000 steps (zoo: 12,000)
      exploration_initial_eps: 1.0       # source: zoo (SB3's default)
      exploration_final_eps: 0.05        # source: ours (zoo: 0.1)
      max_grad_norm: 10                  # source: zoo (SB3's default)
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}   # source: paper (transferable)

  es_dqn_paper:
    label: es->dqn (paper)
    algo: DQN
    policy: MlpPolicy                    # source: paper
    n_envs: 8                            # source: paper
    budget: {timesteps: 1_000_000, seconds: 900}   # as dqn_paper (after the ES phase)
    pretrain:
      from: es                           # the es entry's base hyperparameters (sigma 0.05)
      timesteps: 200_000                 # source: ours; grid below: a short phase (200k) and
                                         #   one at ES's plateau (1M, ES's whole budget; the paper
                                         #   transferred after about 193 s of ES, a candidate of
                                         #   generation 1266 of 3000 in the code)
      counts_toward_budget: false        # source: paper (DQN then trained its full budget)
      fine_tune_defaults: false          # source: paper (every DQN argument below)
      prefill_steps: 10_000              # source: code (10k warm-up steps of the pretrained
      prefill_epsilon: 0.0               #   policy in the buffer, acting greedily)
      transfer:
        mode: paper                      # source: code (hidden layers only, fresh output
                                         #   layer, target net not synced)
        update_obs_stats: false          # source: ours (the code had no obs normalisation)
    hyperparams:
      learning_rate: 5.0e-5              # source: paper
      buffer_size: 10_000                # source: paper
      learning_starts: 1000              # source: code
      batch_size: 32                     # source: paper
      tau: 1.0                           # source: code
      gamma: 0.9                         # source: paper
      train_freq: 1                      # source: code
      gradient_steps: 16                 # source: code
      replay_buffer_class: null          # source: code
      replay_buffer_kwargs: null         # source: code
      optimize_memory_usage: false       # source: code
      n_steps: 1                         # source: code
      target_update_interval: 1000       # source: code
      exploration_fraction: 0.05         # source: code (ES->DQN: 0.1 -> 0.0001 over 5%)
      exploration_initial_eps: 0.1       # source: code
      exploration_final_eps: 0.0001      # source: code
      max_grad_norm: 10                  # source: code
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}   # source: paper (the ES network)
    grid: {pretrain.timesteps: [200_000, 1_000_000]}   # source: ours (short, plateau)

  es_dqn:
    label: es->dqn
    algo: DQN
    policy: MlpPolicy                    # source: paper
    n_envs: 8                            # source: as dqn_tuned
    pretrain:
      from: es                           # the es entry's base hyperparameters (sigma 0.05)
      timesteps: 200_000                 # source: ours, as es_dqn_paper (grid below)
      counts_toward_budget: false        # source: paper, as es_dqn_paper (a 1M-step ES phase
                                         #   would leave a shared 1M budget nothing); the ES
                                         #   steps and seconds are charged to the crossings
      fine_tune_defaults: false          # every DQN argument is below (the exploration values
                                         #   are what fine_tune_defaults: true would set)
      prefill_steps: 10_000              # source: code (the pretrained policy fills the buffer)
      prefill_epsilon: 0.05              # source: ours (the fine-tuning epsilon; the code: 0)
      transfer:
        mode: exact                      # source: ours (the whole ES network into q_net and
                                         #   q_net_target: the DQN starts as the ES policy)
        update_obs_stats: false          # source: ours (frozen ES statistics)
    hyperparams:
      learning_rate: 1.0e-3              # source: as dqn_tuned
      buffer_size: 50_000                # source: as dqn_tuned
      learning_starts: 0                 # source: ours (the prefilled buffer is the warm-up)
      batch_size: 64                     # source: as dqn_tuned
      tau: 1.0                           # source: as dqn_tuned
      gamma: 0.99                        # source: as dqn_tuned
      train_freq: 1                      # source: as dqn_tuned
      gradient_steps: 4                  # source: as dqn_tuned
      replay_buffer_class: null          # source: as dqn_tuned
      replay_buffer_kwargs: null         # source: as dqn_tuned
      optimize_memory_usage: false       # source: as dqn_tuned
      n_steps: 1                         # source: as dqn_tuned
      target_update_interval: 1000       # source: as dqn_tuned
      exploration_fraction: 0.1          # source: ours (no effect: epsilon is constant)
      exploration_initial_eps: 0.05      # source: ours (the pretrained policy acts from the
      exploration_final_eps: 0.05        #   first step, with SB3's final epsilon)
      max_grad_norm: 10                  # source: as dqn_tuned
    policy_kwargs: {net_arch: [64, 64], activation_fn: Tanh}   # source: paper (the ES network)
    grid: {pretrain.timesteps: [200_000, 1_000_000]}   # source: ours (short, plateau)
