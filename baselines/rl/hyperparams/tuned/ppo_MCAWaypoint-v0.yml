# Found by python -m baselines.rl.tune --algo ppo --env MCAWaypoint-v0 --trials 8 --budget 150000 --eval-every 75000 --n-eval-episodes 20 --seed 2
# (fixed overrides: none), on validation layouts only: best trial 4, validation score 0.258 after 155648 steps; 8 trials in the study.
# A complete block (hyperparams/ppo.yml's default and MCAWaypoint-v0 blocks with the tuned values):
#   python -m baselines.rl.train --algo ppo --env MCAWaypoint-v0 --hyperparams-file THIS_FILE
MCAWaypoint-v0:
  approach_shaping:
    final_heading_weight: 1.0
    heading_weight: 1.0
    weight: 2.0
  batch_size: 128
  clip_range: 0.3
  ent_coef: 2.240010406745245e-06
  env_kwargs:
    reward_weights:
      acceleration: -0.01
      steering_rate: -0.02
      success: 50.0
  final_leg_progress: best
  gae_lambda: 0.98
  gamma: 0.99
  learning_rate: 0.00012560115762681316
  max_grad_norm: 0.5
  n_envs: 8
  n_epochs: 10
  n_steps: 1024
  n_timesteps: 1000000
  normalize:
    clip_obs: 10.0
    clip_reward: 10.0
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    activation_fn: tanh
    log_std_init: -0.8204360170564724
    net_arch:
      pi:
      - 256
      - 256
      vf:
      - 256
      - 256
  vf_coef: 0.5
