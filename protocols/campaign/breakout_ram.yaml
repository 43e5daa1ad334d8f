# Campaign: Breakout on the 128-byte RAM at 5M env steps for every entry, rl-baselines3-zoo's
# tuned Atari DQN values on the paper's 256x256 MLP, 3 seeds. The pixel variant, whose
# comments this file shares: protocols/campaign/breakout.yaml.
#
# Stores of about 2 h on one core (executor jobs 1); run each command in 2-hour sessions,
# repeating it until it reports every run finished (an interrupted run resumes from its last
# checkpoint; DQN resumes validly but not bit for bit):
#   timeout -s INT 2h es-bench run protocols/campaign/breakout_ram.yaml --out campaign/stores/breakout-ram --only es        # 1.6 CPU h: 1 session
#   timeout -s INT 2h es-bench run protocols/campaign/breakout_ram.yaml --out campaign/stores/breakout-ram --only dqn_zoo   # 5.8 CPU h: ~3 sessions
#   timeout -s INT 2h es-bench run protocols/campaign/breakout_ram.yaml --out campaign/stores/breakout-ram --only es_dqn    # 4.7 CPU h: ~3 sessions
#
# Entries:
#   dqn_zoo   rl-baselines3-zoo's tuned DQN for Atari (hyperparams/dqn.yml, `atari:`, as
#             released in rl_zoo3 2.9.2, the version installed with SB3 2.9.2), every
#             value copied, on an MLP instead of zoo's CnnPolicy (zoo tunes no DQN on Atari
#             RAM): the paper's RAM network, "two hidden layers of 256 units each", ReLU (SB3
#             DQN's default activation; the paper does not name one), so the ES weights
#             transfer whole.
#   es        the paper's ES, as protocols/paper/breakout_ram.yaml (population 50, sigma 0.2,
#             lr 0.01, 5 episodes per candidate, z-scored fitness, plain SGD, antithetic) on the
#             same 256x256 ReLU MLP, with running observation normalisation.
#   es_dqn    1,250,000 env steps of `es`, then dqn_zoo's DQN, unchanged, for the remaining
#             3.75M (the ES steps count: every entry gets 5M env steps), exact transfer; the
#             ES observation statistics go with it, frozen, so the DQN starts as the ES policy.
#
# Choices where the paper and zoo are silent (the rest as in protocols/campaign/breakout.yaml):
# - Env: es_bench/BreakoutRAM-v0 (bytes scaled to [0, 1]; sticky actions, full games).
# - Budget: 5M env steps, 2.5x the pixel protocol's (RAM DQN costs a twelfth as much per step
#   as pixel DQN here); zoo's exploration_fraction 0.1 is copied: epsilon reaches 0.01 after
#   500k steps (es_dqn's DQN phase: after 375k of its 3.75M). ES at 5M is 3 generations, not
#   the ~100 first expected: a candidate that never presses FIRE after losing a life plays on
#   to the 10,000-step cap, so a generation (250 games) took 1.6M-2.2M env steps (campaign es
#   seeds 0-2, 2026-12-25); the paper ran 500 generations, scoring ES on one life. A generation
#   is never cut short, so es_dqn's ES phase is one generation (seed 0's first: 1,922,892
#   steps, not 1.25M), and its DQN phase about 3.1M steps.
# - ES phase of es_dqn: ours, a quarter of the budget, as on pixels.
# - Thresholds: the paper's definition (optimal 30.5 = the human score): 10% 3.05, 25% 7.625,
#   50% 15.25; none at or below the random policy's 1.1. Seeds: 3, as on pixels.
#
# Cost here (CPU h, one core; measured on the lb-breakout-ram runs): DQN 0.4 CPU ms per env
# step before learning_starts and 1.4 after it (0.39 CPU h per 1M learning steps; a micro-
# benchmark of zoo's update here: 3 ms per gradient step, 1.6 ms per env step), ES 0.10 CPU h
# per 1M steps. Per run: dqn_zoo 1.9, es 0.5, es_dqn 1.55 (0.13 ES + 1.42 DQN); x 3 seeds:
# dqn_zoo 5.8, es 1.6, es_dqn 4.7, about 12 CPU h in all, plus evaluation (wall time only).
# For comparison, per seed: DQN at 10M steps about 3.9 CPU h, ES at the paper's ~25M about
# 2.6 CPU h.
name: campaign-breakout-ram
description: Breakout (RAM), ES vs rl-zoo DQN (MLP 256x256) vs ES->DQN at 5M env steps, 3 seeds.
env: {id: es_bench/BreakoutRAM-v0}
seeds: [0, 1, 2]
budget: {timesteps: 5_000_000}
eval: {first_steps: 50_000, ratio: 1.25, max_gap_steps: 500_000, episodes: 10, deterministic: true, max_episode_steps: 10_000}
threshold: {definition: paper, fractions: [0.1, 0.25, 0.5]}
executor: {kind: local, jobs: 1, threads_per_run: 1}

algorithms:
  dqn_zoo:
    label: dqn (zoo)
    algo: DQN
    policy: MlpPolicy                    # source: paper (the RAM MLP; zoo: CnnPolicy)
    n_envs: 1                            # source: zoo (its default)
    env_kwargs: {clip_rewards: true}     # source: zoo (AtariWrapper's clip_reward)
    hyperparams: &zoo_atari              # source: zoo, atari, every value (tuned for pixels)
      learning_rate: 1.0e-4
      buffer_size: 100_000
      learning_starts: 100_000
      batch_size: 32
      target_update_interval: 1000
      train_freq: 4
      gradient_steps: 1
      exploration_fraction: 0.1
      exploration_final_eps: 0.01
      optimize_memory_usage: false
      exploration_initial_eps: 1.0       # source: zoo (SB3's default)
      tau: 1.0                           # source: zoo (SB3's default: hard target updates)
      gamma: 0.99                        # source: zoo (SB3's default)
      n_steps: 1                         # source: zoo (SB3's default)
      max_grad_norm: 10                  # source: zoo (SB3's default)
      replay_buffer_class: null          # source: zoo (SB3's default)
      replay_buffer_kwargs: null         # source: zoo (SB3's default)
    policy_kwargs: {net_arch: [256, 256], activation_fn: ReLU}   # source: paper (256x256);
                                         #   ReLU: SB3 DQN's default

  es:
    algo: ESAlgo
    policy: MlpPolicy                    # source: paper
    hyperparams:
      population_size: 50                # source: paper
      sigma: 0.2                         # source: paper
      learning_rate: 0.01                # source: paper
      episodes_per_candidate: 5          # source: paper
      antithetic: true                   # source: paper ("symmetric Gaussian noise")
      fitness_shaping: zscore            # source: paper; code: z-scored returns
      optimizer: sgd                     # source: code (plain gradient steps)
      momentum: 0.0                      # source: code
      beta1: 0.9                         # source: ours (es_bench's value; unused with sgd)
      beta2: 0.999                       # source: ours (es_bench's value; unused with sgd)
      weight_decay: 0.0                  # source: code (no L2)
      normalize_observations: true       # source: ours (as protocols/paper/breakout_ram.yaml;
                                         #   the code had none)
      clip_obs: 10.0                     # source: ours (VecNormalize's value)
      max_episode_steps: 10_000          # source: ours (the "Stalling" note of breakout.yaml)
      backend: serial                    # no effect on results
    policy_kwargs: {net_arch: [256, 256], activation_fn: ReLU}   # source: paper (256x256);
                                         #   ReLU: as dqn_zoo

  es_dqn:
    label: es->dqn
    algo: DQN
    policy: MlpPolicy                    # source: paper
    n_envs: 1                            # source: zoo
    env_kwargs: {clip_rewards: true}     # source: zoo
    pretrain:
      from: es
      timesteps: 1_250_000               # source: ours (a quarter of the 5M budget)
      counts_toward_budget: true         # source: ours (5M env steps in all, as every entry)
      fine_tune_defaults: false          # source: ours (dqn_zoo's DQN, every value below)
      prefill_steps: 0                   # source: ours (zoo's learning_starts fills the buffer)
      transfer:
        mode: exact                      # source: ours (the whole ES network, target included)
        update_obs_stats: false          # source: ours (the ES statistics, frozen)
    hyperparams: *zoo_atari              # source: zoo, as dqn_zoo
