# PPO from scratch with the navigation_lookahead features extractor (baselines/rl/features.py):
# navigation_geometry's features (ppo_navigation.yml, the `ppo-navigation` entry) plus a look-ahead
# for the corner that entry cuts. For six steering targets (-1, -1/2, 0, 1/2, 1 times gamma_max and
# the current gamma held) the extractor rolls the tricycle forward 3 s at the current speed, the
# steering moving at its rate limit, and gives the bounding circle's least clearance to the observed
# ellipses (capped at 3 m) and the first time it would touch one. Computed from the observation alone.
# Each seed is
#   python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --vec native --seed K \
#       --hyperparams-file baselines/rl/hyperparams/ppo_lookahead.yml --run-name MCAWaypoint-v0__ppo-lookahead__sK \
#       --eval-freq 100000 --n-eval-episodes 30
# (the shipped runs evaluated every 50k steps up to 160-197k, then every 100k) and evaluated with the spec sb3:PPO:PATH/model.zip (the extractor is pickled by reference).
#
# Every other setting is ppo_navigation.yml's but the budget: 1.2M steps instead of 2M (that entry's
# seeds were selected at 1.0-1.3M, and the look-ahead makes each step dearer). The shipped runs were
# started for 1.5M and cut to 1.2M at about 440k steps (--resume --timesteps 1200000) to fit the
# session; their training.json keeps both (hyperparameters.n_timesteps 1500000, total_timesteps
# 1200128-1200136). Measured (3 seeds, 80-82 min each with three runs sharing the 2 cores): best checkpoints at 842k, 687k, 1175k; on the first 100 validation layouts
# 97.0% success / 2.0% collisions (98/0, 94/5, 99/1), on test 97.0% [95.7, 98.3] / 2.0% [0.7, 3.3].
# Continued at these settings to 3.7M steps (--resume --timesteps 10000000), the runs' updates grew and their
# validation success fell; the 10M-step budget uses ppo_lookahead_10m.yml (baselines/rl/README.md, "Toward 10M steps").
default:
  policy: MlpPolicy
  n_timesteps: 1200000
  n_envs: 8
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: {norm_obs: false, norm_reward: true, clip_reward: 10.0}
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [256, 256]}
    activation_fn: tanh
    log_std_init: -0.5
    features_extractor_class: navigation_lookahead

MCAWaypoint-v0:
  env_kwargs:
    reward_weights: {steering_rate: -0.02, acceleration: -0.01, collision: -50.0}
  train_env_kwargs: {final_leg_starts: 0.5, e_dis: 1.0}
  final_leg_progress: best
  approach_shaping: {weight: 10.0, scale: 1.0, final_heading_weight: 1.0}
