# es_bench's DQN presets for rl-baselines3-zoo. `python -m es_bench.zoo train --algo dqn --env ID`
# reads this file for the ids below and rl_zoo3's own hyperparams/dqn.yml for every other id.
#
# es_bench's Breakout ids are not what rl_zoo3 calls Atari (it checks for ale_py's AtariEnv
# entry point; es_bench's is es_bench.envs.atari:make_breakout), so rl_zoo3 applies neither its
# `atari` entry nor its AtariWrapper, and evaluates deterministically (sticky actions, p=0.25,
# keep a deterministic policy from looping). The entries below are rl_zoo3 2.9.2's `atari` DQN
# entry (rl_zoo3/hyperparams/dqn.yml) minus its preprocessing, which es_bench's env already does
# (4-frame skip with max-pooling, 84x84 grayscale, 4-frame stack, no-op starts, FIRE on reset):
# no AtariWrapper, no frame_stack. What AtariWrapper also does and the env does not:
# - reward clipping: gymnasium's ClipReward(-1, 1) below, outside rl_zoo3's Monitor, so the
#   logged and evaluated returns are game scores;
# - end of episode on life loss: not done; an episode is a whole game (5 lives).

# rl_zoo3 2.9.2's `atari` DQN entry, without AtariWrapper and frame_stack (see above).
es_bench/Breakout-v0:
  env_wrapper:
    - gymnasium.wrappers.ClipReward:
        min_reward: -1.0
        max_reward: 1.0
  policy: CnnPolicy
  n_timesteps: !!float 1e7
  buffer_size: 100000
  learning_rate: !!float 1e-4
  batch_size: 32
  learning_starts: 100000
  target_update_interval: 1000
  train_freq: 4
  gradient_steps: 1
  exploration_fraction: 0.1
  exploration_final_eps: 0.01
  optimize_memory_usage: false

# The same with the RAM observation (128 bytes scaled to [0, 1]): rl_zoo3 has no RAM preset;
# MlpPolicy with the 256x256 ReLU network of protocols/paper/breakout_ram.yaml.
es_bench/BreakoutRAM-v0:
  env_wrapper:
    - gymnasium.wrappers.ClipReward:
        min_reward: -1.0
        max_reward: 1.0
  policy: MlpPolicy
  n_timesteps: !!float 1e7
  buffer_size: 100000
  learning_rate: !!float 1e-4
  batch_size: 32
  learning_starts: 100000
  target_update_interval: 1000
  train_freq: 4
  gradient_steps: 1
  exploration_fraction: 0.1
  exploration_final_eps: 0.01
  optimize_memory_usage: false
  policy_kwargs: "dict(net_arch=[256, 256], activation_fn=nn.ReLU)"

# The tuned DQN of es_bench's Flappy Bird study (the `dqn_tuned` entry of
# protocols/paper/flappy.yaml, which gives each value's source; it starts from rl_zoo3's
# Acrobot-v1 / LunarLander entries), with the paper's 64x64 Tanh network so that ES weights
# transfer.
FlappyBird-v0: &flappy
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 8
  learning_rate: !!float 1e-3
  buffer_size: 50000
  learning_starts: 1000
  batch_size: 64
  tau: 1.0
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  target_update_interval: 1000
  exploration_fraction: 0.05
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  max_grad_norm: 10
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"
es_bench/FlappyBird-v0: *flappy
