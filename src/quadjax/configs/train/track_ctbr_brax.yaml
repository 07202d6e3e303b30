# Brax PPO, trajectory tracking of the default figure-eight, Crazyflie (X), nominal physics:
# track_brax's recipe with collective thrust + body rates (CTBR), flown by the
# Crazyflie firmware's rate PID at every physics sub-step, for the action-mode
# comparison (docs/environments.md, "Action modes compared").
# python train/ppo_brax.py --config configs/train/track_ctbr_brax.yaml --out runs/track_ctbr
trainer: brax
task: track
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    trajectory: figure8
    plant:
      action_mode: ctbr
    observation:
      integral_obs: true          # as track_brax (seed 1: 10.02 cm without, 2.92 cm with)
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
  max_grad_norm: 1.0          # as track_brax
  entropy_cost: 0.001
  discounting: 0.99
  normalize_observations: true
  num_evals: 10
eval:
  episodes: 1000
  seed: 12345
