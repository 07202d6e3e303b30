# Brax PPO, hover with domain randomisation (+-20 % mass, inertia, k_thrust, k_drag,
# motor_tau) and the position-error integral in the observation (integral action, so the
# policy holds position on a heavier or weaker drone than nominal).
# python train/ppo_brax.py --config configs/train/hover_dr_brax.yaml --out runs/hover_dr_brax
trainer: brax
task: hover
seed: 0
env:
  params: crazyflie_x
  randomization: default
  options:
    w_pos_fine: 1.0           # precision bonus exp(-|e| / 5 cm): the last centimetres
    integral_obs: true
network:
  policy_hidden: [32, 32]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
ppo:                          # brax.training.agents.ppo.train arguments
  num_timesteps: 15000000
  num_envs: 512
  unroll_length: 20
  batch_size: 256
  num_minibatches: 8
  num_updates_per_batch: 4
  learning_rate: 0.003
  entropy_cost: 0.001
  discounting: 0.99
  normalize_observations: true
  num_evals: 6                # evaluations (the first at step 0); a checkpoint after each later one
eval:
  episodes: 1000
  seed: 12345
