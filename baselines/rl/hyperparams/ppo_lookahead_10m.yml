# PPO from scratch with the navigation_lookahead extractor for the 10M-step budget: ppo_lookahead.yml
# (the shipped `ppo-lookahead` entry, 1.2M steps) with two changes for the long run, neither tuned:
#   learning_rate: lin_3.0e-4   falls linearly from 3e-4 to 0 at 10M steps, instead of a constant 3e-4;
#   target_kl: 0.03             stops an update's epochs once a minibatch's approximate KL passes 0.045.
# Why: the three ppo-lookahead runs continued at a constant 3e-4 past 1.2M steps (--resume --timesteps
# 10000000) grew their updates' approximate KL from 0.02-0.03 at 1.6-2.0M steps to 0.08-0.19 at 3.6M,
# with 40-52% of the samples clipped and the action std falling from 1.1-1.4 to 0.3-0.7, while their
# validation success on 30 layouts fell from 70-97% to 40-83% (baselines/rl/README.md, "Toward 10M steps").
# Each seed is
#   python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --vec native --seed K \
#       --hyperparams-file baselines/rl/hyperparams/ppo_lookahead_10m.yml --run-name MCAWaypoint-v0__ppo-lookahead-10m__sK \
#       --eval-freq 200000 --n-eval-episodes 30 --checkpoint-freq 50000 --lookahead-backend numba   # add --resume to go on
default:
  policy: MlpPolicy
  n_timesteps: 10000000
  n_envs: 8
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  learning_rate: lin_3.0e-4
  target_kl: 0.03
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
