# Campaign: the paper's ES on Breakout's 128-byte RAM at its own budget, the game served
# (FIRE pressed for the agent while no ball is in play: env kwarg auto_serve), 3 seeds. It
# tests "ES plateaus near 4 on Breakout (RAM)" at the paper's 500 generations, where
# protocols/campaign/breakout_ram_served.yaml stops at 5M env steps (about 120 generations).
# The env, the evaluation, the thresholds and the es entry are that protocol's, value for
# value (its header states the sources and the choices); only the budget and the name differ.
#
# Budget: the paper ran 500 generations (population 50, 5 episodes per candidate). A served
# generation took about 42k env steps in campaign/stores/breakout-ram-served (5M env steps in
# about 120 generations), so 500 generations are about 21M env steps; 25M leaves room for
# games that lengthen as the policy improves. Generations are whole: a run may end a
# generation past 25M.
#
# Cost here (measured in campaign/stores/breakout-ram-served on the AMD EPYC, commit d5b07bb):
# ES 0.45-0.47 CPU ms per env step, so about 3.2 CPU h per run and 9.6 CPU h for the store
# (about 4.8 h wall with --jobs 2). Runs checkpoint every 5 minutes and resume midway, so run
# it in sessions of about 2 hours, repeating the command until every run is finished:
#   es-bench run protocols/campaign/breakout_ram_served_es_25m.yaml --out campaign/stores/breakout-ram-served-es-25m --jobs 2

name: campaign-breakout-ram-served-es-25m
description: Breakout (RAM, the env serves each ball), the paper's ES at 25M env steps (at least its 500 generations), 3 seeds.
env: {id: es_bench/BreakoutRAM-v0, kwargs: {auto_serve: true}}   # source: ours (header)
seeds: [0, 1, 2]
budget: {timesteps: 25_000_000}                      # source: paper (500 generations; header)
eval: {first_steps: 50_000, ratio: 1.25, max_gap_steps: 500_000, episodes: 10, deterministic: true, max_episode_steps: 10_000}
threshold: {definition: paper, fractions: [0.1, 0.25, 0.5]}
executor: {kind: local, jobs: 1, threads_per_run: 1}

algorithms:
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
