# fast-ppo (baselines/rl/fast_ppo.py): large-batch PPO on the native batched env, keyed by env id.
#
# `default:` applies to every environment; an environment's block overrides it key by key, and
# `--hyperparams KEY=VALUE` overrides both (KEY dotted for nested values, VALUE plain YAML).
# Keys are the fields of baselines.rl.fast_ppo.FastPPOConfig; n_timesteps is the run's default
# length. The recipe of the batched-env trainers (PureJaxRL, CleanRL with EnvPool): many envs,
# short rollouts, a few big minibatches, few epochs.
default:
  n_timesteps: 2000000
  # 1,024 envs x 32 steps = 32,768 transitions per update (3.2 s of driving per env: the
  # advantage of a step reaches ~100 steps back through the value bootstrap, gamma 0.99).
  num_envs: 1024
  n_steps: 32
  # 4 minibatches of 8,192, 4 epochs: 16 gradient steps per update.
  n_epochs: 4
  n_minibatches: 4
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.001
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [64, 64]
  log_std_init: -0.5
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  clip_reward: 10.0

# The training reward of ppo.yml: the actuator terms 10x smaller than the env's defaults (with
# the defaults PPO learned to hardly steer; the leaderboard scores smoothness with its metrics).
MCAWaypoint-v0:
  env_kwargs:
    reward_weights: {steering_rate: -0.02, acceleration: -0.01}
