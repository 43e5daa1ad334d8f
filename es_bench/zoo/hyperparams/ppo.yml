# es_bench's PPO presets for rl-baselines3-zoo. `python -m es_bench.zoo train --algo ppo --env ID`
# reads this file for the ids below and rl_zoo3's own hyperparams/ppo.yml for every other id.

# es_bench's MuJoCo tasks are Gymnasium's v5 Hopper, Walker2d and HalfCheetah unchanged
# (es_bench.envs.mujoco), so they take rl_zoo3's tuned values for those tasks: copied from
# rl_zoo3 2.9.2's hyperparams/ppo.yml entries Hopper-v4, Walker2d-v4 and HalfCheetah-v4
# (rl_zoo3 has no v5 entries).
es_bench/Hopper-v0:                 # source: rl_zoo3 2.9.2 ppo.yml, Hopper-v4
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: !!float 1e6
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
  policy_kwargs: "dict(
                    log_std_init=-2,
                    ortho_init=False,
                    activation_fn=nn.ReLU,
                    net_arch=dict(pi=[256, 256], vf=[256, 256])
                  )"

es_bench/Walker2d-v0:               # source: rl_zoo3 2.9.2 ppo.yml, Walker2d-v4
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: !!float 1e6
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

es_bench/HalfCheetah-v0:            # source: rl_zoo3 2.9.2 ppo.yml, HalfCheetah-v4
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: !!float 1e6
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
  policy_kwargs: "dict(
                    log_std_init=-2,
                    ortho_init=False,
                    activation_fn=nn.ReLU,
                    net_arch=dict(pi=[256, 256], vf=[256, 256])
                  )"

# es_bench's Breakout: rl_zoo3 2.9.2's `atari` PPO entry (rl_zoo3/hyperparams/ppo.yml) minus
# its preprocessing (no AtariWrapper, no frame_stack: es_bench's env already does it), with
# gymnasium's ClipReward(-1, 1) outside the Monitor in place of AtariWrapper's reward clipping.
# See the notes at the top of es_bench/zoo/hyperparams/dqn.yml.
es_bench/Breakout-v0:
  env_wrapper:
    - gymnasium.wrappers.ClipReward:
        min_reward: -1.0
        max_reward: 1.0
  policy: CnnPolicy
  n_envs: 8
  n_steps: 128
  n_epochs: 4
  batch_size: 256
  n_timesteps: !!float 1e7
  learning_rate: lin_2.5e-4
  clip_range: lin_0.1
  vf_coef: 0.5
  ent_coef: 0.01

# The same with the RAM observation: MlpPolicy (rl_zoo3 has no RAM preset).
es_bench/BreakoutRAM-v0:
  env_wrapper:
    - gymnasium.wrappers.ClipReward:
        min_reward: -1.0
        max_reward: 1.0
  policy: MlpPolicy
  n_envs: 8
  n_steps: 128
  n_epochs: 4
  batch_size: 256
  n_timesteps: !!float 1e7
  learning_rate: lin_2.5e-4
  clip_range: lin_0.1
  vf_coef: 0.5
  ent_coef: 0.01
