# PPO fine-tuning of the shipped `ppo-navigation` learners for safety (no expert anywhere: an RL
# learner trained on by RL). Each seed K starts from that seed's shipped policy:
#   python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --vec native --seed K \
#       --hyperparams-file baselines/rl/hyperparams/ppo_navigation_ft.yml \
#       --init-from baselines/rl/checkpoints/MCAWaypoint-v0__ppo-navigation__sK --init-log-std -1.2 \
#       --run-name MCAWaypoint-v0__ppo-navigation-ft__sK --eval-freq 50000 --n-eval-episodes 30
# What differs from ppo_navigation.yml, and why (baselines/rl/README.md, "How ppo-navigation collides"):
# - collision: -200 instead of -50. The learners collide at full speed with the command at +1
#   over the last 1.5 s; the hypothesis was that the penalty was too small a share of the
#   normalized return for obstacle avoidance to win over progress. The validation reward that
#   picks the best checkpoint uses the same weight, so selection weighs collisions the same way.
# - ent_coef: 0 and the std restarted at exp(-1.2) = 0.30 (--init-log-std): the learners' std
#   had grown to 1.1-1.8 (the entropy bonus on actions that are then clipped), so training
#   explored far from the deterministic policy that is evaluated.
# - learning_rate: 1.0e-4, a third of the source's, to refine rather than relearn.
# The source's 2M steps and wall time are counted in the run's cost (training.json's warm_start).
# Result (a probe, not shipped; baselines/rl/README.md): stopped at 0.8M steps, the best
# checkpoints scored 92.0% success / 5.3% collisions on the first 100 validation layouts, against
# the sources' 93.7% / 5.3%.
default:
  policy: MlpPolicy
  n_timesteps: 1000000
  n_envs: 8
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  learning_rate: 1.0e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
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
    reward_weights: {steering_rate: -0.02, acceleration: -0.01, collision: -200.0}
  train_env_kwargs: {final_leg_starts: 0.5, e_dis: 1.0}
  final_leg_progress: best
  approach_shaping: {weight: 10.0, scale: 1.0, final_heading_weight: 1.0}
