# The paper's MuJoCo study on HalfCheetah (appendix "Parameters" > "Mujoco Training Parameters").
# Figure: "ES and PPO ... Half Cheetah" (PPO 20x faster than ES).
# Same choices as protocols/paper/mujoco.yaml (Hopper); its comments, repeated:
#
# Where the paper disagrees with itself, and what we chose:
# - The paper says PPO with "the default PPO training configurations provided in the Brax
#   benchmark suite", but the values it lists (replay buffer 2^20, training after 8192
#   transitions, 64 gradient updates per env step, batch 512, reward scaling 30, discount
#   0.997, learning rate 6e-4) are Brax's *SAC* configuration for Hopper. They do not apply to
#   PPO. We run SB3 PPO with its defaults (n_steps 2048, batch 64, 10 epochs, gamma 0.99,
#   lr 3e-4, GAE 0.95, clip 0.2) and keep from the paper what is PPO-independent: the budget
#   (6,553,600 env steps), 20 evaluation points, observation normalization, action repeat 1,
#   and the policy network (4 hidden layers of 32 units). Reward scaling is not applied.
#   The critic here has the actor's 4x32 layers (SB3 with a list net_arch). The original
#   code ran Brax's PPO: 8192 envs, batch 1024, lr 3e-5, gamma 0.97, unroll 10, 32 minibatches
#   x 8 updates, entropy 1e-3, reward scale 0.1, clip 0.3, policy 4x32 and value 5x256, swish.
# - Activation: "non-linear" only; Tanh (SB3 PPO's and ESAlgo's default) for ES and the PPO
#   actor alike (the original code trained ES with ReLU and gave PPO's actor swish).
# - ES hyperparameters: not stated in the paper. The original code ran Brax's ES: population
#   4096 (8192 envs, antithetic), sigma 0.01, learning rate 0.01 (Adam), Wierstra fitness
#   shaping, ReLU, a stochastic tanh-Normal policy, observation normalization; one generation
#   is 8192 episodes (up to 8.2M env steps, more than this whole budget). We use OpenAI-ES's
#   (Salimans et al. 2017) MuJoCo values instead: sigma 0.02, Adam with learning rate 0.01,
#   population 40 (antithetic), centered ranks, observation normalization, one episode per
#   candidate.
# - Environment: Gymnasium's MuJoCo v5 HalfCheetah (the paper used Brax's version).
# - Pretraining: ES for 2M env steps (the original code: 50M), charged to the pretrained run,
#   then PPO's full budget; the ES actor and observation statistics transfer, the critic stays
#   fresh (as in the original code), log_std -1.
# - Seeds: the paper used one fixed seed (1); 5 here.
name: paper-mujoco-halfcheetah
description: The paper's MuJoCo protocol on HalfCheetah, ES vs PPO vs ES->PPO, 6.55M env steps.
env: {id: es_bench/HalfCheetah-v0}
seeds: [0, 1, 2, 3, 4]
budget: {timesteps: 6_553_600}
eval: {every_steps: 327_680, episodes: 10, deterministic: true}   # 20 evaluation points
threshold: {fractions: [0.1, 0.25, 0.5]}   # reference: env (optimal = the paper's max, 8000)
executor: {kind: local, jobs: 2, threads_per_run: 1}

algorithms:
  es:
    algo: ESAlgo
    hyperparams:
      population_size: 40
      sigma: 0.02
      learning_rate: 0.01
      optimizer: adam
      backend: serial
    policy_kwargs: {net_arch: [32, 32, 32, 32], activation_fn: Tanh}

  ppo:
    algo: PPO
    vec_normalize: {norm_obs: true, norm_reward: false}
    policy_kwargs: {net_arch: [32, 32, 32, 32], activation_fn: Tanh}

  es_ppo:
    label: es->ppo
    algo: PPO
    vec_normalize: {norm_obs: true, norm_reward: false}
    pretrain:
      from: es
      timesteps: 2_000_000
      counts_toward_budget: false
      transfer: {log_std_init: -1.0, update_obs_stats: true}
