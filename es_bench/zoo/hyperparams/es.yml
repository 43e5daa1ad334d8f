# ES (es_bench's ESAlgo) presets for rl-baselines3-zoo: `python -m es_bench.zoo train --algo es ...`
# reads this file (rl_zoo3 has no ES presets). Each entry is ESAlgo's keyword arguments plus
# rl_zoo3's own keys (n_timesteps, n_envs, env_kwargs, env_wrapper, frame_stack). Never set
# rl_zoo3's `normalize` (VecNormalize) for ES: ESAlgo keeps its own observation statistics
# (normalize_observations) and saves them inside the model zip.
#
# rl_zoo3 gives ESAlgo an SB3 VecEnv of n_envs Monitor-wrapped envs; ESAlgo plays the whole
# population's episodes through its n_envs slots (serial backend; ESAlgo's own
# max_episode_steps does not apply to a VecEnv, the env's time limit does: use
# env_kwargs.max_episode_steps to cap episodes). n_envs is a speed setting only (one batched
# forward pass per step over the slots).

# The paper's Flappy Bird ES (the `es` entry of protocols/paper/flappy.yaml, its sources there):
# population 16, sigma 0.05, learning rate 0.005, 64x64 Tanh network.
FlappyBird-v0: &flappy
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 16                        # one slot per candidate
  population_size: 16
  sigma: 0.05
  learning_rate: 0.005
  episodes_per_candidate: 1
  antithetic: true
  fitness_shaping: centered_rank
  optimizer: adam
  weight_decay: 0.0
  normalize_observations: true
  clip_obs: 10.0
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"
es_bench/FlappyBird-v0: *flappy

# es_bench's Breakout (the `es` entry of protocols/paper/breakout.yaml). The env already does
# the Atari preprocessing (4-frame skip, 84x84 grayscale, 4-frame stack, channel-first), so
# no AtariWrapper and no frame_stack here. Episodes capped at 10,000 agent steps (the protocol's
# max_episode_steps: a policy that never presses FIRE would otherwise play 27,000 steps).
es_bench/Breakout-v0:
  n_timesteps: !!float 2.5e7
  policy: CnnPolicy
  n_envs: 8
  env_kwargs:
    max_episode_steps: 10000
  population_size: 50
  episodes_per_candidate: 5
  sigma: 0.2
  learning_rate: 0.01
  antithetic: true
  fitness_shaping: zscore
  optimizer: sgd
  momentum: 0.0

# es_bench's Breakout RAM (the `es` entry of protocols/paper/breakout_ram.yaml).
es_bench/BreakoutRAM-v0:
  n_timesteps: !!float 2.5e7
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    max_episode_steps: 10000
  population_size: 50
  episodes_per_candidate: 5
  sigma: 0.2
  learning_rate: 0.01
  antithetic: true
  fitness_shaping: zscore
  optimizer: sgd
  momentum: 0.0
  policy_kwargs: "dict(net_arch=[256, 256], activation_fn=nn.ReLU)"

# es_bench's MuJoCo tasks (the `es` entry of protocols/paper/mujoco.yaml).
es_bench/Hopper-v0: &mujoco
  n_timesteps: !!float 1e7
  policy: MlpPolicy
  n_envs: 8
  population_size: 40
  sigma: 0.02
  learning_rate: 0.01
  optimizer: adam
  normalize_observations: true
  policy_kwargs: "dict(net_arch=[32, 32, 32, 32], activation_fn=nn.Tanh)"
es_bench/Walker2d-v0: *mujoco
es_bench/HalfCheetah-v0: *mujoco

# Any ALE id rl_zoo3 detects as Atari (entry point ale_py's AtariEnv, e.g. BreakoutNoFrameskip-v4):
# rl_zoo3's Atari preprocessing (its `atari` entries' AtariWrapper and 4-frame stack) with the
# Breakout ES settings above.
atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  n_timesteps: !!float 2.5e7
  policy: CnnPolicy
  n_envs: 8
  population_size: 50
  episodes_per_candidate: 5
  sigma: 0.2
  learning_rate: 0.01
  antithetic: true
  fitness_shaping: zscore
  optimizer: sgd
  momentum: 0.0

# Every other env: ESAlgo's defaults.
default:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
