# Found by python -m baselines.rl.tune --algo ppo --env MCAWaypoint-v0 --trials 6 --budget 60000 --eval-every 30000 --n-eval-episodes 10 --seed 1
# (fixed overrides: none), on validation layouts only: best trial 0, validation score 0.480 after 61440 steps; 6 trials in the study.
# A complete block (hyperparams/ppo.yml's default and MCAWaypoint-v0 blocks with the tuned values):
#   python -m baselines.rl.train --algo ppo --env MCAWaypoint-v0 --hyperparams-file THIS_FILE
MCAWaypoint-v0:
  approach_shaping:
    heading_weight: 0.5
    weight: 2.0
  batch_size: 256
  clip_range: 0.1
  ent_coef: 3.6437431392812563e-06
  env_kwargs:
    reward_weights:
      acceleration: -0.01
      steering_rate: -0.02
  gae_lambda: 0.95
  gamma: 0.995
  learning_rate: 4.024066464714605e-05
  max_grad_norm: 0.5
  n_envs: 8
  n_epochs: 10
  n_steps: 512
  n_timesteps: 1000000
  normalize:
    clip_obs: 10.0
    clip_reward: 10.0
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    activation_fn: tanh
    log_std_init: -0.06347684856120495
    net_arch:
      pi:
      - 256
      - 256
      vf:
      - 256
      - 256
  vf_coef: 0.5
