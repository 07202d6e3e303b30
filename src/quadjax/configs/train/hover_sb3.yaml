# stable-baselines3 PPO on the batched QuadjaxVecEnv, hover task, nominal physics.
# python train/ppo_sb3.py --config configs/train/hover_sb3.yaml --out runs/hover_sb3
trainer: sb3
task: hover
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    reward:
      w_pos_fine: 1.0
network:
  policy_hidden: [128, 128]     # SB3 needs wider networks than Brax PPO here (measured)
  value_hidden: [128, 128]
  activation: tanh
  init_noise_std: 1.0
ppo:                          # stable_baselines3.PPO arguments (+ budget, envs, checkpoints)
  num_timesteps: 7500000
  num_envs: 512
  num_checkpoints: 5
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
  select:                     # the run's policy: the best of its checkpoints on 500
    episodes: 500             # episodes of their own (not the report's)
    seed: 2024
