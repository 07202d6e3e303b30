# Backpropagation through time (apg.method: bptt) on hover_robust_brax's randomised
# sim-to-real loop: the Crazyflie with asymmetric motor lag, +-20 % mass, inertia,
# k_thrust, k_drag and motor time constants (30 % of episodes at the corners), 0-30 ms of
# actuator latency with a 16-action history, 0-5 rad/s motor noise, a 20-100 % battery,
# attitude actions through the firmware's PIDs, the error integral and the accelerometer
# observed (the env section is hover_robust_brax's). hover_apg's BPTT settings, with 1600
# updates of 64 drones x 64-step windows and the task's own two sub-steps in training
# (docs/training.md, "Through the sim-to-real loop").
# python train/apg.py --config configs/train/hover_robust_apg.yaml --out runs/hover_robust_apg
trainer: apg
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
  value_hidden: [8]             # unused by BPTT (no critic); the checkpoint keeps Brax's layout
  activation: tanh
  init_noise_std: 0.5
apg:
  method: bptt
  num_timesteps: 6553600        # 1600 updates of 64 drones x 64 steps
  num_envs: 64
  horizon: 64
  learning_rate: 0.01
  lr_schedule: cosine
  discounting: 0.98
  max_grad_norm: 1.0
  redraw_steps: 128
  train_substeps: 2             # the task's own (1 sub-step: not tried here)
  cost: {pos: 1.0, pos_l1: 1.0, vel: 0.05, rate: 0.01, tilt: 0.5, action: 0.01, action_rate: 0.05}
  num_checkpoints: 1
eval:
  episodes: 1000
  seed: 12345
