# Campaign: Breakout on the 128-byte RAM at 5M env steps, the game served for every entry
# (FIRE pressed for the agent while no ball is in play), rl-baselines3-zoo's tuned
# Atari DQN values on the paper's 256x256 MLP, 3 seeds. Everything else is
# protocols/campaign/breakout_ram.yaml, entry for entry and value for value; its header
# states the sources and the choices.
#
# Why served: in protocols/campaign/breakout_ram.yaml (store campaign/stores/breakout-ram) a
# full game waits after each lost life until the agent presses FIRE, and the reset's single
# FIRE frame is lost to sticky actions a quarter of the time. ES candidates that never press
# it played on to the 10,000-step cap, so each ES generation (250 games) took 1.6M-2.2M
# env steps and ES made 3 updates in 5M steps (final returns 1.5, 2.2, 1.2; the paper ran 500
# generations, scoring ES on one life), and es_dqn's ES phase was a single generation. Zoo's
# DQN never meets that wait: SB3's AtariWrapper ends its training episodes at each lost life
# and presses FIRE at the reset after it. Here episodes stay full 5-life games, for training
# and evaluation alike, and the env serves (es_bench/BreakoutRAM-v0 with auto_serve: true,
# docs/environments.md): a policy that never presses FIRE loses its lives in a few hundred
# steps. DQN's replay buffer stores the action it chose for a forced step (about one per
# life). The thresholds and the cap are unchanged. Two earlier served versions (FIRE at the
# step after a lost life; then at the first 2 steps of each life) still left games unserved
# (the reset's FIRE lost to sticky actions; a serve the game took only at the third step) and
# were stopped, unfinished, on 2026-12-25; their stores were deleted.
#
# Stores of about 2 h on one core (executor jobs 1), repeated until every run is finished (an
# interrupted run resumes from its last checkpoint):
#   es-bench run protocols/campaign/breakout_ram_served.yaml --out campaign/stores/breakout-ram-served --only es
#   es-bench run protocols/campaign/breakout_ram_served.yaml --out campaign/stores/breakout-ram-served --only dqn_zoo
#   es-bench run protocols/campaign/breakout_ram_served.yaml --out campaign/stores/breakout-ram-served --only es_dqn
#
# Cost here (CPU h, one core), measured in this store on the AMD EPYC: ES 0.45-0.47 CPU ms per
# env step (2,236-2,386 CPU s per 5M-step run, at commit d5b07bb, whose seeded resets restore a
# kept ROM load: 2.2x faster than loading the ROM at each of a generation's 250 resets), DQN
# about 1.3-1.45 CPU ms per env step once it learns (1.8 with two DQNs at once). Per run, whole
# runs measured: dqn_zoo 2.1-2.2 (7,493-8,072 CPU s), es 0.62-0.66, es_dqn 1.5-1.7
# (5,441-6,110 CPU s); 13.3 CPU h of training for the whole store, plus evaluation.
name: campaign-breakout-ram-served
description: Breakout (RAM, the env serves each ball), ES vs rl-zoo DQN (MLP 256x256) vs ES->DQN at 5M env steps, 3 seeds.
env: {id: es_bench/BreakoutRAM-v0, kwargs: {auto_serve: true}}   # source: ours (header)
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
