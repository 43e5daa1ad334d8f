# Campaign: Walker2d at 1M env steps for every entry, PPO with rl-baselines3-zoo's tuned
# hyperparameters, 5 seeds. As protocols/campaign/mujoco_hopper.yaml, on Walker2d.
#
#   es-bench run protocols/campaign/mujoco_walker2d.yaml --out campaign/stores/mujoco-walker2d
#
# or in stores of at most ~2 h on one core (executor jobs 1):
#   es-bench run protocols/campaign/mujoco_walker2d.yaml --out campaign/stores/mujoco-walker2d --only es,es_ppo
#   es-bench run protocols/campaign/mujoco_walker2d.yaml --out campaign/stores/mujoco-walker2d --only ppo_zoo
#   es-bench run protocols/campaign/mujoco_walker2d.yaml --out campaign/stores/mujoco-walker2d --only ppo_zoo_es_net
#
# Entries:
#   es         OpenAI-ES's MuJoCo values (Salimans et al. 2017: sigma 0.02, Adam 0.01,
#              antithetic population 40, centered ranks, observation normalisation) on the
#              paper's 4x32 network, as protocols/paper/walker2d.yaml.
#   ppo_zoo    rl-baselines3-zoo's tuned PPO for Walker2d-v3 (hyperparams/ppo.yml;
#              rl_zoo3 2.9.2 lists the same values as Walker2d-v4), every value
#              copied, VecNormalize of observations and rewards (zoo's `normalize: true`, with
#              the algorithm's gamma). Zoo gives Walker2d no policy_kwargs: SB3's PPO defaults
#              apply (64x64 Tanh actor and critic, orthogonal init, log_std 0), written out.
#   ppo_zoo_es_net  the same with the ES network (4x32 Tanh for actor and critic), so es_ppo is
#              compared with a PPO that differs from it only by the ES phase.
#   es_ppo     500,000 env steps of `es`, then ppo_zoo_es_net's PPO for the remaining
#              500,000 (the ES steps count: every entry gets 1M env steps). The action noise
#              is zoo's log_std 0 (std 1, as ppo_zoo_es_net starts; the paper protocol: -1).
# Thresholds: the paper's definition (fraction x optimal, optimal 5000 = the paper's maximum):
# 25% 1250, 50% 2500, 75% 3750. None is at or below the trivial return, but 25% only just:
# holding the start pose for 1000 steps earns 1002.3 (the alive bonus; `es-bench envs`), so
# 1250 is 248 above balancing in place.
# Env: Gymnasium's MuJoCo v5 Walker2d (zoo tuned on v3; the paper used Brax's Walker2d).
# Cost here (CPU h, one core): es 5 x 0.04 (lb-mujoco-walker2d runs); ppo_zoo about 5 x 0.4
# and ppo_zoo_es_net about 5 x 0.45 (our micro-benchmarks of these settings: 1.4-1.6 CPU ms
# per env step on a free core, about 2.5x that with both cores loaded); es_ppo about 5 x 0.25.
# About 6 CPU h in all.
name: campaign-mujoco-walker2d
description: Walker2d, ES vs rl-zoo PPO vs ES->PPO at 1M env steps, 5 seeds.
env: {id: es_bench/Walker2d-v0}
seeds: [0, 1, 2, 3, 4]
budget: {timesteps: 1_000_000}
eval: {first_steps: 10_000, ratio: 1.15, max_gap_steps: 100_000, episodes: 5, deterministic: true}
threshold: {definition: paper, fractions: [0.25, 0.5, 0.75]}
executor: {kind: local, jobs: 1, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    policy: MlpPolicy
    hyperparams:
      population_size: 40                # source: OpenAI-ES
      sigma: 0.02                        # source: OpenAI-ES
      learning_rate: 0.01                # source: OpenAI-ES
      optimizer: adam                    # source: OpenAI-ES
      antithetic: true                   # source: OpenAI-ES
      fitness_shaping: centered_rank     # source: OpenAI-ES
      episodes_per_candidate: 1          # source: OpenAI-ES
      weight_decay: 0.0                  # source: ours (OpenAI-ES: 0.005 L2)
      normalize_observations: true       # source: OpenAI-ES
      clip_obs: 10.0                     # source: ours (VecNormalize's value)
      beta1: 0.9                         # source: Adam's usual value
      beta2: 0.999                       # source: Adam's usual value
      momentum: 0.9                      # source: ours (unused with adam)
      max_episode_steps: null            # source: the env's 1000-step cap
      backend: serial                    # no effect on results
    policy_kwargs: {net_arch: [32, 32, 32, 32], activation_fn: Tanh}   # source: paper

  ppo_zoo:
    label: ppo (zoo)
    algo: PPO
    policy: MlpPolicy                    # source: zoo
    n_envs: 1                            # source: zoo
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.99, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    hyperparams: &zoo_walker2d           # source: zoo, Walker2d-v3, every value
      batch_size: 32
      n_steps: 512
      gamma: 0.99
      learning_rate: 5.05041e-05
      ent_coef: 0.000585045
      clip_range: 0.1
      n_epochs: 20
      gae_lambda: 0.95
      max_grad_norm: 1
      vf_coef: 0.871923
      use_sde: false                     # source: zoo (SB3's default)
      normalize_advantage: true          # source: zoo (SB3's default)
      clip_range_vf: null                # source: zoo (SB3's default)
      target_kl: null                    # source: zoo (SB3's default)
      sde_sample_freq: -1                # source: zoo (SB3's default; no gSDE)
      rollout_buffer_class: null         # source: zoo (SB3's default)
      rollout_buffer_kwargs: null        # source: zoo (SB3's default)
    policy_kwargs:                       # zoo sets none for Walker2d-v3: SB3's PPO defaults
      log_std_init: 0.0                  # source: zoo (SB3's default)
      ortho_init: true                   # source: zoo (SB3's default)
      activation_fn: Tanh                # source: zoo (SB3's default)
      net_arch: {pi: [64, 64], vf: [64, 64]}   # source: zoo (SB3's default)

  ppo_zoo_es_net:
    label: ppo (zoo, ES network)
    algo: PPO
    policy: MlpPolicy
    n_envs: 1
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.99, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    hyperparams: *zoo_walker2d
    policy_kwargs:
      log_std_init: 0.0                  # source: zoo (SB3's default)
      ortho_init: true                   # source: zoo (SB3's default)
      activation_fn: Tanh                # source: paper (the ES network)
      net_arch: [32, 32, 32, 32]         # source: paper (the ES network)

  es_ppo:
    label: es->ppo
    algo: PPO
    policy: MlpPolicy
    n_envs: 1
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.99, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    pretrain:
      from: es
      timesteps: 500_000                 # source: ours (half of the 1M budget)
      counts_toward_budget: true         # source: ours (1M env steps in all, as every entry)
      transfer:
        mode: exact                      # source: ours (the whole ES actor; the critic fresh)
        log_std_init: 0.0                # source: zoo's log_std (SB3's default)
        update_obs_stats: true           # source: zoo (`normalize: true` keeps updating them)
    hyperparams: *zoo_walker2d
    policy_kwargs: {ortho_init: true}    # source: zoo (SB3's default; the network comes from es)
