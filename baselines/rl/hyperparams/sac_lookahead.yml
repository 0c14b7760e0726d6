# SAC from scratch with the navigation_lookahead extractor: the tuned SAC values
# (tuned/sac_MCAWaypoint-v0.yml: Optuna on validation layouts, 4 trials x 30k steps) with the
# training recipe of the `ppo-lookahead` entry (ppo_lookahead.yml): its extractor, its training
# reward (collision -50), its final-leg curriculum (train_env_kwargs), its best-distance progress on
# the last leg and its approach shaping. Nothing here was tuned for this combination.
#
# The extractor's numpy columns cost ~6-8 ms per batch of 256 (python -m benchmarks.bench_lookahead),
# and a SAC update passes a batch through the shared actor/critic extractor three times and the
# target critic's once. memo_scope: run keeps each observation's columns for the run (up to
# memo_size, the replay buffer's size), so each is computed about once per extractor: see
# baselines/rl/features.py. The extractor has no parameters, so sharing it between actor and
# critic (share_features_extractor) changes no gradient; it halves the memo's memory.
# Budget: 300k steps, twice the `sac` entry's, chosen by cost, not by tuning. On this project's
# 2-core machines an update (the [400, 300] actor and twin critics, batch 256) costs ~33 ms of one
# core with these features and ~28 ms without (tuned/sac_MCAWaypoint-v0.yml), at one update per env
# step (python -m baselines.rl.bench_throughput --algo sac --n-envs 1 --vec native --hyperparams-file
# THIS_FILE --lookahead-backend numba --timesteps 2000 --hyperparams learning_starts=1000): ~29 env
# steps/s, so 300k steps are ~3 h of an idle core per seed; the runs stepped at 22-26/s, two at a
# time on the 2 cores (~3.5 h per seed). Runs are resumable (--resume --timesteps N).
# Each seed is
#   python -m baselines.rl.train --env MCAWaypoint-v0 --algo sac --vec native --seed K \
#       --hyperparams-file baselines/rl/hyperparams/sac_lookahead.yml --run-name MCAWaypoint-v0__sac-lookahead__sK \
#       --eval-freq 25000 --n-eval-episodes 30 --checkpoint-freq 25000 --lookahead-backend numba   # add --resume to go on
default:
  policy: MlpPolicy
  n_timesteps: 300000
  n_envs: 1
  # The extractor scales the raw observation; SAC's rewards are not normalized (sac.yml).
  normalize: {norm_obs: false, norm_reward: false}
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  learning_rate: 4.924e-4
  gamma: 0.98
  tau: 0.01
  train_freq: 4
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs:
    net_arch: [400, 300]
    share_features_extractor: true
    features_extractor_class: navigation_lookahead
    features_extractor_kwargs: {memo_scope: run, memo_size: 300000}

MCAWaypoint-v0:
  env_kwargs:
    reward_weights: {steering_rate: -0.02, acceleration: -0.01, collision: -50.0}
  train_env_kwargs: {final_leg_starts: 0.5, e_dis: 1.0}
  final_leg_progress: best
  approach_shaping: {weight: 10.0, scale: 1.0, final_heading_weight: 1.0}
