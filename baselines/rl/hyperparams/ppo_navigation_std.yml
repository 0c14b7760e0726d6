# PPO from scratch as ppo_navigation.yml (the `ppo-navigation` entry), with the action std held in
# [0.1, 0.6] (baselines/rl/policies.py). With ppo_navigation.yml's ent_coef 0.01 the std of the
# clipped Gaussian grows from 0.6 to 1.4-1.9 within 2M steps, and the deterministic policy keeps
# the speed command at full: in every validation collision traced it drove into the ellipse at
# 2 m/s without braking. Each seed is
#   python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --vec native --seed K \
#       --hyperparams-file baselines/rl/hyperparams/ppo_navigation_std.yml --run-name MCAWaypoint-v0__ppo-navstd__sK \
#       --eval-freq 100000 --n-eval-episodes 30
# and evaluated with the spec sb3:PPO:PATH/model.zip (policy and extractor are pickled by reference).
#
# Measured (3 seeds x 2M, 5,000-5,072 s each, three runs sharing 2 cores), not shipped: the best
# checkpoints (1.4M, 1.2M, 0.8M) succeed in 88.7% with 7.7% collisions on the first 100 validation
# layouts, against ppo-navigation's 93.7% / 5.3%. One seed brakes as often as the MCA and still
# collides (baselines/rl/README.md, "How ppo-navigation collides").
#
# Every other setting is ppo_navigation.yml's; a test checks that the files differ in nothing else.
default:
  policy: BoundedStdMlpPolicy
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
    action_std_bounds: [0.1, 0.6]

MCAWaypoint-v0:
  env_kwargs:
    reward_weights: {steering_rate: -0.02, acceleration: -0.01, collision: -50.0}
  train_env_kwargs: {final_leg_starts: 0.5, e_dis: 1.0}
  final_leg_progress: best
  approach_shaping: {weight: 10.0, scale: 1.0, final_heading_weight: 1.0}
