# Residual PPO on MCAWaypoint: PPO learns a correction of at most `residual.bound` per normalized
# action component, added to the analytic MCA's action (baselines/rl/residual.py). Use with
#   python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --hyperparams-file baselines/rl/hyperparams/residual_ppo.yml \
#       --run-name MCAWaypoint-v0__residual-ppo__s1 --seed 1
# and evaluate the shipped run with the spec residual:ppo:0.25:PATH/model.zip.
#
# The PPO settings are those of ppo.yml's default block except where a comment says otherwise.
default:
  policy: MlpPolicy
  # The composition starts at the reference (the action head is initialized near 0), so the run
  # only has to find corrections, not to drive: 300k steps, about 200 episodes on train layouts.
  n_timesteps: 300000
  n_envs: 8
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [256, 256]}
    activation_fn: tanh
    # std 0.37 of the learner's output, i.e. 0.09 of the action after the bound: exploration
    # around the reference, not instead of it.
    log_std_init: -1.0
  # 0.25: up to a quarter of the normalized range, 0.5 m/s of speed and 0.125 rad of steering
  # angle command; enough to reshape a manoeuvre, too little to replace the reference.
  residual: {bound: 0.25}
  # The env's default reward weights (steering rate -0.2, acceleration -0.05): unlike PPO from
  # scratch, the composition already drives, so the actuator terms can keep their full weight.
