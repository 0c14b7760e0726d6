# Found by python -m baselines.rl.tune --algo sac --env MCAWaypoint-v0 --trials 4 --budget 30000 --eval-every 15000 --n-eval-episodes 10 --seed 1
# (fixed overrides: none), on validation layouts only: best trial 1, validation score 0.495 after 30000 steps; 5 trials in the study.
# A complete block (hyperparams/sac.yml's default and MCAWaypoint-v0 blocks with the tuned values):
#   python -m baselines.rl.train --algo sac --env MCAWaypoint-v0 --hyperparams-file THIS_FILE
MCAWaypoint-v0:
  approach_shaping:
    heading_weight: 0.0
    weight: 2.0
  batch_size: 256
  buffer_size: 300000
  ent_coef: auto
  env_kwargs:
    reward_weights:
      acceleration: -0.01
      steering_rate: -0.02
  gamma: 0.98
  gradient_steps: 4
  learning_rate: 0.0004924051830595188
  learning_starts: 5000
  n_envs: 1
  n_timesteps: 150000
  normalize:
    clip_obs: 10.0
    norm_obs: true
    norm_reward: false
  policy: MlpPolicy
  policy_kwargs:
    net_arch:
    - 400
    - 300
  tau: 0.01
  train_freq: 4
