# Campaign: HalfCheetah at 1M env steps for every entry, PPO with rl-baselines3-zoo's tuned
# hyperparameters, 5 seeds. As protocols/campaign/mujoco_hopper.yaml, on HalfCheetah.
#
#   es-bench run protocols/campaign/mujoco_halfcheetah.yaml --out campaign/stores/mujoco-halfcheetah
#
# or in stores of at most ~2 h on one core (executor jobs 1):
#   es-bench run protocols/campaign/mujoco_halfcheetah.yaml --out campaign/stores/mujoco-halfcheetah --only es,es_ppo
#   es-bench run protocols/campaign/mujoco_halfcheetah.yaml --out campaign/stores/mujoco-halfcheetah --only ppo_zoo
#   es-bench run protocols/campaign/mujoco_halfcheetah.yaml --out campaign/stores/mujoco-halfcheetah --only ppo_zoo_es_net
#
# Entries:
#   es         OpenAI-ES's MuJoCo values (Salimans et al. 2017: sigma 0.02, Adam 0.01,
#              antithetic population 40, centered ranks, observation normalisation) on the
#              paper's 4x32 network, as protocols/paper/halfcheetah.yaml.
#   ppo_zoo    rl-baselines3-zoo's tuned PPO for HalfCheetah-v3 (hyperparams/ppo.yml;
#              rl_zoo3 2.9.2 lists the same values as HalfCheetah-v4), every
#              value copied: 256x256 ReLU actor and critic, log_std -2, VecNormalize of
#              observations and rewards (zoo's `normalize: true`, with the algorithm's gamma).
#   ppo_zoo_es_net  the same with the ES network (4x32 Tanh for actor and critic), so es_ppo is
#              compared with a PPO that differs from it only by the ES phase.
#   es_ppo     500,000 env steps of `es`, then ppo_zoo_es_net's PPO for the remaining
#              500,000 (the ES steps count: every entry gets 1M env steps).
# Thresholds: the paper's definition (fraction x optimal, optimal 8000 = the paper's maximum):
# 25% 2000, 50% 4000, 75% 6000. None is at or below the trivial return: the zero action earns
# -0.01 (HalfCheetah never terminates early, so standing still earns nothing; `es-bench envs`).
# Env: Gymnasium's MuJoCo v5 HalfCheetah (zoo tuned on v3; the paper used Brax's HalfCheetah).
# Cost here (CPU h, one core): es 5 x 0.015 (lb-mujoco-halfcheetah runs); ppo_zoo about
# 5 x 0.35 and ppo_zoo_es_net about 5 x 0.33 (our micro-benchmarks of these settings: 1.2-1.3
# CPU ms per env step on a free core, about 3x that with both cores loaded); es_ppo about
# 5 x 0.17. About 4.5 CPU h in all.
name: campaign-mujoco-halfcheetah
description: HalfCheetah, ES vs rl-zoo PPO vs ES->PPO at 1M env steps, 5 seeds.
env: {id: es_bench/HalfCheetah-v0}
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
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.98, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    hyperparams: &zoo_halfcheetah        # source: zoo, HalfCheetah-v3, every value
      batch_size: 64
      n_steps: 512
      gamma: 0.98
      learning_rate: 2.0633e-05
      ent_coef: 0.000401762
      clip_range: 0.1
      n_epochs: 20
      gae_lambda: 0.92
      max_grad_norm: 0.8
      vf_coef: 0.58096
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
      net_arch: {pi: [256, 256], vf: [256, 256]}   # source: zoo ([dict(pi=..., vf=...)] in
                                         #   zoo's pre-SB3-1.8 spelling: no shared layers)

  ppo_zoo_es_net:
    label: ppo (zoo, ES network)
    algo: PPO
    policy: MlpPolicy
    n_envs: 1
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.98, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    hyperparams: *zoo_halfcheetah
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
    vec_normalize: {norm_obs: true, norm_reward: true, gamma: 0.98, clip_obs: 10.0, clip_reward: 10.0}   # source: zoo
    pretrain:
      from: es
      timesteps: 500_000                 # source: ours (half of the 1M budget)
      counts_toward_budget: true         # source: ours (1M env steps in all, as every entry)
      transfer:
        mode: exact                      # source: ours (the whole ES actor; the critic fresh)
        log_std_init: -2.0               # source: zoo's log_std
        update_obs_stats: true           # source: zoo (`normalize: true` keeps updating them)
    hyperparams: *zoo_halfcheetah
    policy_kwargs: {ortho_init: false}   # source: zoo (the network comes from es)
