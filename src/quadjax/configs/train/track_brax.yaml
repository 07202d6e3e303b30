# Brax PPO, trajectory tracking of the default figure-eight, Crazyflie (X), nominal physics.
# python train/ppo_brax.py --config configs/train/track_brax.yaml --out runs/track_brax
trainer: brax
task: track
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    trajectory: figure8
    plant:
      action_mode: thrust_torque  # with the gradient clip: a steady curve, no collapse
    observation:
      integral_obs: true          # the error integral: without it seeds 0 and 2 ended 3 cm
                                  # off the reference on average (5.0 / 5.5 cm RMSE)
    reward:
      w_pos_fine: 1.0
network:
  policy_hidden: [64, 64]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
ppo:
  num_timesteps: 45000000
  num_envs: 512
  unroll_length: 20
  batch_size: 256
  num_minibatches: 8
  num_updates_per_batch: 4
  learning_rate: 0.001
  max_grad_norm: 1.0          # per-rotor actions, no clip: 3.0, 8.1 and 14.7 cm on seed 0
  entropy_cost: 0.001
  discounting: 0.99
  normalize_observations: true
  num_evals: 10
eval:
  episodes: 1000
  seed: 12345
