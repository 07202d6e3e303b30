# Analytic policy gradients (short-horizon actor-critic through the simulator), hover task,
# Crazyflie (X), nominal physics.
# python train/apg.py --config configs/train/hover_apg.yaml --out runs/hover_apg
trainer: apg
task: hover
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    w_pos_fine: 1.0
    action_mode: thrust_torque  # the gradient learns it faster than per-rotor actions
network:
  policy_hidden: [32, 32]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
apg:
  num_timesteps: 4000000
  num_envs: 256
  horizon: 32
  learning_rate: 0.002
  critic_learning_rate: 0.002
  discounting: 0.99
  max_grad_norm: 1.0
  num_checkpoints: 5
eval:
  episodes: 1000
  seed: 12345
