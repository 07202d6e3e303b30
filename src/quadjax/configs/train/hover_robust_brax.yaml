# Brax PPO, hover on a randomised sim-to-real loop (docs/environments.md, "Robust hover"):
# the Crazyflie with asymmetric motor lag (crazyflie_x_lag: 0.136 s up, 0.120 s down), and
# per episode and drone an actuator latency of 0-30 ms, a rotor-speed noise level of
# 0-5 rad/s per step, a battery state of charge of 20-100 % (the thrust at full command
# sags with it), and +-20 % mass, inertia, thrust and drag coefficients and motor time
# constants (30 % of episodes at the corners of that box). Roll and pitch angle + yaw rate +
# collective actions (action_mode: attitude), flown by the Crazyflie firmware's attitude
# and rate PIDs at every physics sub-step: with this much motor lag thrust-and-torque
# actions reached 1-4 % success, CTBR 37-94 % over seeds 0-2, attitude 92-94 % (95-99 %
# with the 5 s stage below). The observation carries the last 16 actions (what is still
# in flight, as L2F), the battery's state of charge, the position-error integral and the
# accelerometer. Starts near hover (30 deg tilt, 0.5 m/s, 0.5 rad/s).
# python train/ppo_brax.py --config configs/train/hover_robust_brax.yaml --out runs/hover_robust
trainer: brax
task: hover
seed: 0
env:
  params: crazyflie_x_lag
  randomization: corners     # +-20 % mass, inertia, k_thrust, k_drag, motor_tau; 30 % corners
  options:
    plant:
      action_mode: attitude     # collective, roll/pitch angles, yaw rate: the firmware's PIDs
      actuator:
        latency: [0.0, 0.03]    # s
        action_history: 16        # 160 ms: longer than the motors' time constants (L2F: 32)
        motor_noise: [0.0, 5.0]   # rad/s per control step on the rotor state (hover 1790)
      powertrain:
        battery:
          charge: [0.2, 1.0]
    initial:
      max_tilt_deg: 30.0        # near-hover starts (after a take-off), not tumbling ones
      vel_range: 0.5            # m/s
      rate_range: 0.5           # rad/s
    observation:
      integral_obs: true
      accel_obs: true
    reward:
      w_pos_fine: 1.0
      w_tilt: 0.5
      alive_bonus: 3.0
network:
  policy_hidden: [64, 64]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
ppo:
  num_timesteps: 20000000
  episode_length: 200         # training episodes, control steps (2 s; the env's: 5 s)
  num_envs: 512
  unroll_length: 20
  batch_size: 256
  num_minibatches: 8
  num_updates_per_batch: 4
  learning_rate: 0.003
  max_grad_norm: 1.0
  entropy_cost: 0.01
  discounting: 0.99
  reward_scaling: 0.5
  normalize_observations: true
  # a floor under the normaliser's std, sqrt(1e-4) = 0.01, so that a near-constant feature
  # is not blown up (the charge on the nominal loop: std 6e-4). Randomised success over
  # seeds 0/1/2: 0.917/0.923/0.937 with it, 0.917/0.967/0.700 without.
  normalize_observations_std_eps: 0.0001
  num_evals: 5
eval:
  episodes: 1000
  seed: 12345
  select:                     # the run's policy: the best of the 5 s stage's checkpoints
    episodes: 500             # on 500 randomised episodes of their own (not the report's)
    seed: 2024
stages:                       # then settle the policy at a lower learning rate, on whole
  - num_timesteps: 40000000   # 5 s episodes: the error integral has time to act (the
    learning_rate: 0.0005     # failures of 2 s episodes were steady 5-8 cm offsets)
    episode_length: 500       # a checkpoint every 2 M steps: candidates for eval.select
    num_evals: 11
