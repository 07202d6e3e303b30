# Brax PPO, hover task, Crazyflie (X), nominal physics: the fast CPU hover recipe.
# python train/ppo_brax.py --config configs/train/hover_brax.yaml --out runs/hover_brax
trainer: brax
task: hover
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    w_pos_fine: 1.0           # precision bonus exp(-|e| / 5 cm): the last centimetres
network:
  policy_hidden: [32, 32]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
ppo:                          # brax.training.agents.ppo.train arguments
  num_timesteps: 4500000
  num_envs: 512
  unroll_length: 20
  batch_size: 256
  num_minibatches: 8
  num_updates_per_batch: 4
  learning_rate: 0.003
  entropy_cost: 0.001
  discounting: 0.99
  normalize_observations: true
  num_evals: 5                # evaluations (the first at step 0); a checkpoint after each later one
eval:
  episodes: 1000
  seed: 12345
