# Backpropagation through time (apg.method: bptt), hover task, Crazyflie (X), nominal
# physics: a deterministic 64-64 policy descends a smooth cost through the simulator's
# gradient (docs/training.md, "Analytic policy gradients"). 400 updates of 64 drones x
# 64-step windows; a drone takes a fresh start every 128 steps (more recoveries from hard
# starts per update); one RK4 sub-step per control step in training (evaluation flies the
# task's two).
# python train/apg.py --config configs/train/hover_apg.yaml --out runs/hover_apg
trainer: apg
task: hover
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    plant:
      action_mode: thrust_torque  # (collective, roll, pitch, yaw)
    reward:
      w_pos_fine: 1.0
network:
  policy_hidden: [64, 64]
  value_hidden: [8]             # unused by BPTT (no critic); the checkpoint keeps Brax's layout
  activation: tanh
  init_noise_std: 0.5
apg:
  method: bptt
  num_timesteps: 1638400        # 400 updates of 64 drones x 64 steps
  num_envs: 64
  horizon: 64
  learning_rate: 0.01
  lr_schedule: cosine
  discounting: 0.98
  max_grad_norm: 1.0
  redraw_steps: 128
  train_substeps: 1
  cost: {pos: 1.0, pos_l1: 1.0, vel: 0.05, rate: 0.01, tilt: 0.5, action: 0.01, action_rate: 0.05}
  num_checkpoints: 1
eval:
  episodes: 1000
  seed: 12345
