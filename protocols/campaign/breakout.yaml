# Campaign: Breakout on pixels at 2M env steps for every entry, DQN with rl-baselines3-zoo's
# tuned Atari hyperparameters, 3 seeds, the game served (FIRE pressed for the agent while no
# ball is in play: env kwarg auto_serve, docs/environments.md; why: the header of
# protocols/campaign/breakout_ram_served.yaml, whose RAM store first ran without it). The RAM
# variants: protocols/campaign/breakout_ram_served.yaml (served), breakout_ram.yaml (not).
#
# Stores of about 2 h on one core (executor jobs 1): the DQN entries take far longer than 2 h,
# so run each command in 2-hour sessions, repeating it until it reports every run finished
# (an interrupted run resumes from its last checkpoint; DQN resumes validly but not bit for bit,
# docs/protocols.md "Faults, retries and checkpoints"):
#   timeout -s INT 2h es-bench run protocols/campaign/breakout.yaml --out campaign/stores/breakout --only es        # 4.4 CPU h: ~3 sessions
#   timeout -s INT 2h es-bench run protocols/campaign/breakout.yaml --out campaign/stores/breakout --only dqn_zoo   # 26 CPU h: ~14 sessions
#   timeout -s INT 2h es-bench run protocols/campaign/breakout.yaml --out campaign/stores/breakout --only es_dqn    # 20 CPU h: ~11 sessions
#
# Entries:
#   dqn_zoo   rl-baselines3-zoo's tuned DQN for Atari (hyperparams/dqn.yml, `atari:`, as
#             released in rl_zoo3 2.9.2, the version installed with SB3 2.9.2), every
#             value copied; what zoo leaves to SB3 is written out as SB3's default. Zoo's
#             CnnPolicy is SB3's NatureCNN with a linear head (1.69M parameters), the same
#             network as the ES policy, so the ES weights transfer whole.
#   es        the paper's ES, as protocols/paper/breakout.yaml (population 50, sigma 0.2,
#             lr 0.01, 5 episodes per candidate, z-scored fitness, plain SGD, antithetic).
#   es_dqn    500,000 env steps of `es`, then dqn_zoo's DQN, unchanged, for the remaining
#             1.5M (the ES steps count: every entry gets 2M env steps), exact transfer (the
#             whole ES network into q_net and q_net_target). It differs from dqn_zoo only by
#             the ES phase, as es_ppo from ppo_zoo_es_net in the MuJoCo campaign files.
#
# Choices where the paper and zoo are silent, or do not fit here:
# - Env: es_bench/Breakout-v0, as protocols/paper/breakout.yaml. Zoo wraps NoFrameskip-v4 in
#   SB3's AtariWrapper + 4 stacked frames; the env does the same preprocessing (30 no-op
#   starts, frame skip 4 with max-pooling, 84x84 gray, FIRE on reset, 4 frames) and DQN gets
#   zoo's reward clipping (entry env_kwargs), but it has ALE v5's sticky actions (0.25) and no
#   end-of-life termination (full 5-life games): neither can be switched off or on here. In
#   place of AtariWrapper's FIRE at each life's reset, the env serves each ball (auto_serve).
# - Budget: 2M env steps (zoo: 10M, the paper: not stated for DQN; ES ran 500 generations,
#   about 25M steps; protocols/paper/breakout.yaml). Zoo's exploration_fraction 0.1 is copied
#   and is relative to the budget: epsilon reaches 0.01 after 200k steps (zoo: 1M), 100k after
#   learning starts; es_dqn's DQN phase learns 1.5M steps, so over 150k of them.
# - ES phase of es_dqn: ours, a quarter of the budget, so that its DQN keeps 1.5M steps. Pixel
#   ES gains little per step (the paper: a plateau near 1.5 after ~25M steps); DQN's first
#   100k steps (zoo's learning_starts) act at random, so the ES network acts only once
#   learning starts: the test is of the ES initialisation, with zoo's DQN unchanged.
# - Thresholds: the paper's definition (fraction x optimal, optimal 30.5 = the human score):
#   10% 3.05, 25% 7.625, 50% 15.25; the trivial (random) policy earns 1.1, so none is at or
#   below it. Seeds: 3, the fewest at which a Newcombe interval can exclude 0.5 (and then only
#   when every pair of runs is ordered the same way).
# - Evaluation: 10 full games, greedy, served as in training, cut at 10,000 agent steps (the
#   cap of protocols/paper/breakout.yaml's "Stalling" note, kept: served games rarely reach
#   it), on a geometric env-step schedule (~20 evaluations).
#
# Cost here (CPU h, one core; measured on the lb-breakout runs, CPU seconds between their
# evaluations): DQN 1 CPU ms per env step before learning_starts and 16.5 after it (4.6 CPU h
# per 1M learning steps; a micro-benchmark of zoo's update here: 65 ms per gradient step of
# batch 32, i.e. 16-19 ms per env step), ES 0.73 CPU h per 1M steps (on ALE's native vector env;
# auto_serve reads the RAM, so ES now steps scalar envs: its cost is not yet measured). Per run: dqn_zoo 8.7,
# es 1.5, es_dqn 6.8 (0.4 ES + 6.4 DQN); x 3 seeds: dqn_zoo 26, es 4.4, es_dqn 20, about 51 CPU h
# in all, plus evaluation (wall time only: up to ~1 h per run if every game runs to the cap).
# zoo's replay buffer (100k transitions, optimize_memory_usage false) holds ~5.6 GB per DQN
# run, and each checkpoint writes it to disk. For comparison, per seed: DQN at 10M steps
# (zoo's and the paper protocol's budget) about 45 CPU h, ES at 25M about 18 CPU h. At 1M steps
# this protocol would cost about 24 CPU h, but zoo's epsilon would then reach 0.01 at 100k
# steps, when learning starts.
name: campaign-breakout
description: Breakout (pixels), ES vs rl-zoo DQN vs ES->DQN at 2M env steps, 3 seeds.
env: {id: es_bench/Breakout-v0, kwargs: {auto_serve: true}}   # source: ours (header)
seeds: [0, 1, 2]
budget: {timesteps: 2_000_000}
eval: {first_steps: 50_000, ratio: 1.25, max_gap_steps: 200_000, episodes: 10, deterministic: true, max_episode_steps: 10_000}
threshold: {definition: paper, fractions: [0.1, 0.25, 0.5]}
executor: {kind: local, jobs: 1, threads_per_run: 1}

algorithms:
  dqn_zoo:
    label: dqn (zoo)
    algo: DQN
    policy: CnnPolicy                    # source: zoo
    n_envs: 1                            # source: zoo (its default)
    env_kwargs: {clip_rewards: true}     # source: zoo (AtariWrapper's clip_reward)
    hyperparams: &zoo_atari              # source: zoo, atari, every value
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
    policy_kwargs: {net_arch: [], activation_fn: ReLU}   # source: zoo (SB3's CnnPolicy:
                                         #   NatureCNN, then one linear layer to the Q-values)

  es:
    algo: ESAlgo
    policy: CnnPolicy                    # source: code (SB3's NatureCNN)
    hyperparams:
      population_size: 50                # source: paper
      sigma: 0.2                         # source: paper
      learning_rate: 0.01                # source: paper
      episodes_per_candidate: 5          # source: paper
      antithetic: true                   # source: paper ("symmetric Gaussian noise")
      fitness_shaping: zscore            # source: paper ("normalized by the population
                                         #   standard deviation"); code: z-scored returns
      optimizer: sgd                     # source: code (plain gradient steps)
      momentum: 0.0                      # source: code
      beta1: 0.9                         # source: ours (es_bench's value; unused with sgd)
      beta2: 0.999                       # source: ours (es_bench's value; unused with sgd)
      weight_decay: 0.0                  # source: code (no L2)
      normalize_observations: false      # source: code (none; pixels are divided by 255)
      clip_obs: 10.0                     # source: ours (unused without normalisation)
      max_episode_steps: 10_000          # source: ours (the "Stalling" note above)
      backend: serial                    # no effect on results
    policy_kwargs: {net_arch: [], activation_fn: ReLU}   # source: code (NatureCNN and a linear
                                         #   head; no hidden layer, so the activation is unused)

  es_dqn:
    label: es->dqn
    algo: DQN
    policy: CnnPolicy                    # source: zoo
    n_envs: 1                            # source: zoo
    env_kwargs: {clip_rewards: true}     # source: zoo
    pretrain:
      from: es
      timesteps: 500_000                 # source: ours (a quarter of the 2M budget, above)
      counts_toward_budget: true         # source: ours (2M env steps in all, as every entry)
      fine_tune_defaults: false          # source: ours (dqn_zoo's DQN, every value below)
      prefill_steps: 0                   # source: ours (zoo's learning_starts fills the buffer)
      transfer:
        mode: exact                      # source: ours (the whole ES network, target included)
        update_obs_stats: false          # source: ours (no statistics: ES does not normalise pixels)
    hyperparams: *zoo_atari              # source: zoo, as dqn_zoo
