# PPO hyperparameters for baselines.rl.train, keyed by environment id.
#
# `default:` applies to every environment; an environment's block overrides it key by key
# (dicts such as policy_kwargs are merged one key at a time). Values are plain YAML: no string
# is evaluated. Write floats with a dot (3.0e-4): YAML 1.1 reads 3e-4 as a string (the loader
# converts number-like strings anyway). activation_fn names go through an explicit table
# (tanh, relu, elu, leaky_relu, gelu, silu). Unknown keys are rejected against PPO.__init__.
# learning_rate and clip_range also take rl-zoo's linear schedule, lin_<start> (lin_3.0e-4): the
# value falls linearly to 0 at the run's total steps (a run extended by --resume --timesteps
# stretches it to the new total).
# Script keys: n_timesteps, n_envs, normalize, env_kwargs (e.g. reward_weights: {...}; the
# leaderboard scores with metrics, not with the reward, so shaping it for training is allowed),
# and the training devices approach_shaping, final_leg_progress, clearance_cost and
# train_env_kwargs (a curriculum for the training env only; see baselines/rl/README.md).
#
# The task: a car-like vehicle, v in [0, 2] m/s, steering +-0.5 rad, rate-limited actuators,
# T_s = 0.1 s; episodes of a few hundred to ~1,500 steps (truncated at the layout's time
# limit); dense progress reward (m of distance to the current waypoint gained per step), +2 per
# waypoint, +10 success, -20 collision (terminal), small penalties on steering rate,
# acceleration and time. Observation: 94 floats (ego, two waypoints, 5 obstacles, 36 lidar rays).
#
# Budget (measured by baselines/rl/bench_throughput.py on the shared 2-core machine, one torch
# thread, n_envs 8, other jobs running): about 900-1,800 env steps/s, ~40 % of the time inside
# the env and ~40 % in PPO's gradient steps. 5M steps is therefore ~45-90 min; runs are resumable.
default:
  policy: MlpPolicy
  n_timesteps: 5000000
  # 8 copies x 512 steps = 4,096 transitions per update: several episodes' worth from different
  # layouts, 51 s of driving per copy (several 9-15 m legs), so each update sees whole manoeuvres.
  n_envs: 8
  n_steps: 512
  # 16 minibatches of 256, 10 epochs: the usual PPO setting for continuous control.
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  # gamma 0.99: a 100-step (10 s) horizon, 10-20 m at 1-2 m/s, i.e. about one leg between
  # waypoints (9-15 m); enough to see an obstacle coming with a dense progress reward.
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  # A small entropy bonus: the progress reward already drives exploration, and a larger bonus
  # keeps the steering jittery, which the steering-rate term penalizes.
  ent_coef: 0.001
  vf_coef: 0.5
  max_grad_norm: 0.5
  # Observations mix metres (lidar up to 10 m, waypoints up to ~15 m) with unit-range values:
  # normalize them; rewards too (from +0.2 per step to -20 on a collision). gamma is taken from
  # the algorithm's. Statistics are saved as RUN/vecnormalize.pkl beside RUN/model.zip.
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [256, 256]}
    activation_fn: tanh
    # Initial action std 0.6 instead of 1.0 (actions are in [-1, 1] and clipped): with std 1 a
    # third of the commands would sit at the clip bounds (full speed / full lock); with 0.6, 10 %.
    log_std_init: -0.5

# Training reward: the env's default weights except the actuator terms, 10x smaller. With the
# default steering_rate -0.2 the penalty dominated early returns (about -93 per episode) and PPO
# learned to hardly steer: 2M steps reached 13 % test success, most episodes timing out near the
# last waypoint at ~0.5 m/s. The leaderboard scores smoothness with its own metrics, so the
# training reward only needs to keep the actuators from chattering.
MCAWaypoint-v0:
  n_timesteps: 1000000
  env_kwargs:
    reward_weights: {steering_rate: -0.02, acceleration: -0.01}

# The variants are not tuned separately; only their budgets differ, by difficulty (a guess).
MCAWaypointOpen-v0:
  n_timesteps: 2000000
MCAWaypointCorridor-v0:
  n_timesteps: 3000000
MCAWaypointDynamic-v0:
  n_timesteps: 5000000

# Shared-parameter PPO for the followers (SuperSuit): n_envs counts formation copies; each copy
# contributes one vector entry per follower (2 by default), so 4 copies give 8 entries and the
# same 4,096 transitions per update. Timesteps count follower steps (2 per formation step).
formation_v0:
  n_envs: 4
  n_timesteps: 1000000
  # Followers' training reward: the same 10x smaller actuator penalties as MCAWaypoint-v0's,
  # a survival bonus of 0.1 per step and a collision cost of 50. Any contact ends the episode
  # for everyone, and the default per-step terms are all negative (formation error, heading),
  # so a crash could cost less than driving on. Measured on seed 1, validation layouts: with
  # collision -20 and no bonus PPO learned to track (mean error 1-2.5 m)
  # and collided in every validation episode by 400k steps; with collision -100 and no bonus
  # it learned to hang back (errors of 7-40 m) and still collided.
  env_kwargs:
    reward_weights: {steering_rate: -0.02, acceleration: -0.01, collision: -50.0, alive: 0.1}
