# Campaign: Hopper at 1M env steps for every entry, PPO with rl-baselines3-zoo's tuned
# hyperparameters, 5 seeds.
#
#   es-bench run protocols/campaign/mujoco_hopper.yaml --out campaign/stores/mujoco-hopper
#
# Entries:
#   es         OpenAI-ES's MuJoCo values (Salimans et al. 2017: sigma 0.02, Adam 0.01,
#              antithetic population 40, centered ranks, observation normalisation) on the
#              paper's 4x32 network, as protocols/paper/mujoco.yaml.
#   ppo_zoo    rl-baselines3-zoo's tuned PPO for Hopper-v3 (hyperparams/ppo.yml), every value
#              copied: 256x256 ReLU actor and critic, log_std -2, VecNormalize of observations
#              and rewards (zoo's `normalize: true`, with the algorithm's gamma).
#   ppo_zoo_es_net  the same with the ES network (4x32 Tanh, shared by actor and critic), so
#              es_ppo is compared with a PPO that differs from it only by the ES phase.
#   es_ppo     500,000 env steps of `es`, then ppo_zoo_es_net's PPO for the remaining
#              500,000 (the ES steps count: every entry gets 1M env steps).
# Thresholds: the paper's definition (fraction x optimal, optimal 2500 = the paper's maximum).
# 25% (625) is below what standing still for 1000 steps earns (998.8, the alive bonus): the
# tables mark it `⚠ ≤ trivial`; 50% (1250) and 75% (1875) are the testable thresholds here.
# Env: Gymnasium's MuJoCo v5 Hopper (zoo tuned on v3; the paper used Brax's Hopper).
name: campaign-mujoco-hopper
description: Hopper, ES vs rl-zoo PPO vs ES->PPO at 1M env steps, 5 seeds.
env: {id: es_bench/Hopper-v0}
seeds: [0, 1, 2, 3, 4]
budget: {timesteps: 1_000_000}
eval: {first_steps: 10_000, ratio: 1.15, max_gap_steps: 100_000, episodes: 5, deterministic: true}
threshold: {definition: paper, fractions: [0.25, 0.5, 0.75]}
executor: {kind: local, jobs: 2, threads_per_run: 1}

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
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.999, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    hyperparams: &zoo_hopper             # source: zoo, Hopper-v3, every value
      batch_size: 32
      n_steps: 512
      gamma: 0.999
      learning_rate: 9.80828e-05
      ent_coef: 0.00229519
      clip_range: 0.2
      n_epochs: 5
      gae_lambda: 0.99
      max_grad_norm: 0.7
      vf_coef: 0.835671
      use_sde: false                     # source: zoo (SB3's default)
      normalize_advantage: true          # source: zoo (SB3's default)
      clip_range_vf: null                # source: zoo (SB3's default)
      target_kl: null                    # source: zoo (SB3's default)
      sde_sample_freq: -1                # source: zoo (SB3's default; no gSDE)
      rollout_buffer_class: null         # source: zoo (SB3's default)
      rollout_buffer_kwargs: null        # source: zoo (SB3's default)
    policy_kwargs:
      log_std_init: -2                   # source: zoo
      ortho_init: false                  # source: zoo
      activation_fn: ReLU                # source: zoo
      net_arch: {pi: [256, 256], vf: [256, 256]}   # source: zoo

  ppo_zoo_es_net:
    label: ppo (zoo, ES network)
    algo: PPO
    policy: MlpPolicy
    n_envs: 1
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.999, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    hyperparams: *zoo_hopper
    policy_kwargs:
      log_std_init: -2                   # source: zoo
      ortho_init: false                  # source: zoo
      activation_fn: Tanh                # source: paper (the ES network)
      net_arch: [32, 32, 32, 32]         # source: paper (the ES network)

  es_ppo:
    label: es->ppo
    algo: PPO
    policy: MlpPolicy
    n_envs: 1
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.999, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    pretrain:
      from: es
      timesteps: 500_000                 # source: ours (half of the 1M budget)
      counts_toward_budget: true         # source: ours (1M env steps in all, as every entry)
      transfer: {log_std_init: -2.0, update_obs_stats: true}   # source: zoo's log_std
    hyperparams: *zoo_hopper
    policy_kwargs: {ortho_init: false}   # source: zoo (the network comes from es)
