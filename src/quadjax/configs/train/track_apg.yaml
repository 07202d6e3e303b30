# Analytic policy gradients (short-horizon actor-critic through the simulator), trajectory
# tracking of the default figure-eight, Crazyflie (X), nominal physics.
# python train/apg.py --config configs/train/track_apg.yaml --out runs/track_apg
trainer: apg
task: track
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    trajectory: figure8
    w_pos_fine: 1.0
    action_mode: thrust_torque
network:
  policy_hidden: [64, 64]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
apg:
  num_timesteps: 8000000
  num_envs: 512
  horizon: 32
  learning_rate: 0.002
  critic_learning_rate: 0.002
  discounting: 0.99
  max_grad_norm: 1.0
  num_checkpoints: 8
eval:
  episodes: 1000
  seed: 12345
