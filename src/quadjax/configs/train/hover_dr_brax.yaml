# Brax PPO, hover with domain randomisation (+-20 % mass, inertia, k_thrust, k_drag,
# motor_tau, the last without effect as motor dynamics is off; 30 % of episodes at the
# corners of that box), the position-error integral and the accelerometer in the
# observation (integral action, and the thrust per unit mass the rotors really give),
# a tilt cost that keeps the policy upright when the thrust margin is small, and an
# alive bonus of 3 per step, so that every step of a hard recovery pays (at 1, the
# shaping costs made the first second of a hard recovery score below a crash); training
# episodes of 2 s (2.5x the starts per step: the recoveries from hard starts are what
# the heavy + weak vehicle needs practised; evaluation still flies the task's 5 s
# episodes) and an entropy cost of 0.01 (with it the policy keeps exploring,
# and its final errors fell to about 1 cm); 45 M steps at learning rate 3e-3, then 20 M at
# 5e-4 (settling the policy raised every vehicle's success). README "Training" has the
# figures per vehicle and what each ingredient does.
# python train/ppo_brax.py --config configs/train/hover_dr_brax.yaml --out runs/hover_dr_brax
trainer: brax
task: hover
seed: 0
env:
  params: crazyflie_x
  randomization: corners
  options:
    observation:
      integral_obs: true
      accel_obs: true
    reward:
      w_pos_fine: 1.0           # precision bonus exp(-|e| / 5 cm): the last centimetres
      w_tilt: 0.5               # reward -= 0.5 (1 - cos tilt)
      alive_bonus: 3.0          # per step (default 1): surviving beats crashing at every step
network:
  policy_hidden: [64, 64]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
ppo:                          # brax.training.agents.ppo.train arguments
  num_timesteps: 45000000
  episode_length: 200         # training episodes, control steps (2 s; the env's: 5 s)
  num_envs: 512
  unroll_length: 20
  batch_size: 256
  num_minibatches: 8
  num_updates_per_batch: 4
  learning_rate: 0.003
  max_grad_norm: 1.0          # without it, the corner vehicles' episodes blew up updates (KL 0.3-1)
  entropy_cost: 0.01          # Brax's default 1e-4; 0.001 before: crashes, 2-3 cm errors
  discounting: 0.99
  reward_scaling: 0.5         # keeps the values at the scale of alive_bonus 1
  normalize_observations: true
  num_evals: 10               # evaluations (the first at step 0); a checkpoint after each later one
stages:                       # then settle the policy at a lower learning rate
  - num_timesteps: 65000000   # the run's total at the end of this stage
    learning_rate: 0.0005
    num_evals: 5
eval:
  episodes: 1000
  seed: 12345
