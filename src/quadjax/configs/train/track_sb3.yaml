# stable-baselines3 PPO on the batched QuadjaxVecEnv, trajectory tracking of the default figure-eight, nominal physics.
# python train/ppo_sb3.py --config configs/train/track_sb3.yaml --out runs/track_sb3
trainer: sb3
task: track
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    trajectory: figure8
    observation:
      integral_obs: true          # the error integral, as track_brax (steady offsets)
    reward:
      w_pos_fine: 1.0
network:
  policy_hidden: [64, 64]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
ppo:                          # stable_baselines3.PPO arguments (+ budget, envs, checkpoints)
  num_timesteps: 20000000
  num_envs: 512
  num_checkpoints: 10
  n_steps: 64
  batch_size: 8192
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.001
  clip_range: 0.2
eval:
  episodes: 1000
  seed: 12345
