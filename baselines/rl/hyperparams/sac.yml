# SAC hyperparameters for baselines.rl.train, keyed by environment id (see ppo.yml for the
# format: a `default:` block of plain values, env blocks overriding it, keys checked against
# SAC.__init__).
#
# Throughput is set by the gradient steps, not by the env: on one torch thread a SAC update
# ([256, 256] actor and twin critics, batch 256) costs ~15 ms (14-28 ms measured with other
# jobs on the 2 cores) while an env step costs ~0.2 ms, so env steps/s is about
# 1 / (updates per env step x 15 ms). One update per step (SB3's default train_freq 1,
# gradient_steps 1) gave ~90 steps/s here (a third of them random warm-up steps); 4 updates
# every 8 steps (update-to-data ratio 0.5) gave ~120-160 steps/s. Consecutive transitions are
# strongly correlated (T_s = 0.1 s, rate-limited actuators), so one update per two steps loses
# little sample efficiency, and collecting 8 steps at a time cuts how often the loop switches
# between acting and learning. 500k steps is then ~1 h; runs are resumable.
default:
  policy: MlpPolicy
  n_timesteps: 500000
  n_envs: 1
  # Observations normalized (statistics saved beside the model); the replay buffer stores raw
  # observations and SB3 normalizes them when sampling. Rewards are not normalized for SAC.
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  # 300k transitions: the last ~60 % of the run, a few hundred episodes of many layouts.
  buffer_size: 300000
  # 5k random steps (about 10 episodes) before learning, to fill the buffer and settle the
  # observation statistics.
  learning_starts: 5000
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  tau: 0.005
  train_freq: 8
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs:
    net_arch: [256, 256]

# The same training reward as ppo.yml's MCAWaypoint-v0 block (actuator penalties 10x smaller).
# 150k steps (~300 episodes) is what three seeds could get in one session on two shared cores
# at ~130-160 steps/s; it is a small budget next to PPO's 1M, chosen by time, not by tuning.
MCAWaypoint-v0:
  n_timesteps: 150000
  env_kwargs:
    reward_weights: {steering_rate: -0.02, acceleration: -0.01}
MCAWaypointOpen-v0:
  n_timesteps: 300000
