# PPO from scratch with the navigation_geometry features extractor (baselines/rl/features.py): the
# policy's first layer scales the raw flat observation by fixed units, adds both waypoints' bearing
# and log distance (as ppo_bearing.yml), and for each obstacle row its signed distance to the
# ellipse's boundary and the bearing of the nearest boundary point. Each seed is
#   python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --vec native --seed K \
#       --hyperparams-file baselines/rl/hyperparams/ppo_navigation.yml --run-name MCAWaypoint-v0__ppo-navigation__sK \
#       --eval-freq 100000 --n-eval-episodes 30
# and evaluated with the spec sb3:PPO:PATH/model.zip (the extractor is pickled by reference).
#
# Every other setting is ppo_bearing.yml's (the `ppo-bearing` entry); its comments say why.
default:
  policy: MlpPolicy
  n_timesteps: 2000000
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
    features_extractor_class: navigation_geometry

MCAWaypoint-v0:
  env_kwargs:
    reward_weights: {steering_rate: -0.02, acceleration: -0.01, collision: -50.0}
  train_env_kwargs: {final_leg_starts: 0.5, e_dis: 1.0}
  final_leg_progress: best
  approach_shaping: {weight: 10.0, scale: 1.0, final_heading_weight: 1.0}
