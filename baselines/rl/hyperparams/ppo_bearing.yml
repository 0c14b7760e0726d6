# PPO from scratch with the waypoint_geometry features extractor (baselines/rl/features.py): the
# policy's first layer scales the raw flat observation by fixed units and adds both waypoints'
# bearing and log distance. Shipped as `ppo-bearing`; each seed is
#   python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --vec native --seed K \
#       --hyperparams-file baselines/rl/hyperparams/ppo_bearing.yml --run-name MCAWaypoint-v0__ppo-bearing__sK \
#       --eval-freq 100000 --n-eval-episodes 30
# and evaluated with the spec sb3:PPO:PATH/model.zip (the extractor is pickled by reference).
#
# The settings are ppo.yml's with the curriculum block of `ppo-curriculum` (baselines/rl/README.md)
# except where a comment says otherwise.
default:
  policy: MlpPolicy
  n_timesteps: 2000000
  n_envs: 8
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  # A 200-step (20 s) horizon: the final leg and its approach fit in it.
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  # Ten times ppo.yml's bonus: with 0.001 the action std collapsed to 0.03 by 2.5M steps.
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  # The extractor scales the raw observation by fixed units, so observations are not normalized
  # (running statistics in front of it would shift x and y and break the bearing); rewards are.
  normalize: {norm_obs: false, norm_reward: true, clip_reward: 10.0}
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [256, 256]}
    activation_fn: tanh
    log_std_init: -0.5
    features_extractor_class: waypoint_geometry

MCAWaypoint-v0:
  env_kwargs:
    # The actuator terms 10x smaller, as in ppo.yml; a collision costs 50 instead of 20: with the
    # bearing the learners reach the final waypoint, and collisions became the main failure
    # (seed 3 at 1M steps, validation: 60% / 40% with a cost of 20, 87% / 13% with 50).
    reward_weights: {steering_rate: -0.02, acceleration: -0.01, collision: -50.0}
  # Training-only curriculum: half the episodes start on the final leg; E_dis 1 m in training.
  train_env_kwargs: {final_leg_starts: 0.5, e_dis: 1.0}
  final_leg_progress: best
  approach_shaping: {weight: 10.0, scale: 1.0, final_heading_weight: 1.0}
