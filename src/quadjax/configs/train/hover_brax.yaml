# Brax PPO, hover task, Crazyflie (X), nominal physics: the fast CPU hover recipe, tuned
# for time to >= 95 % success from a cold start with a median final error under 1 cm
# (docs/training.md, "Time to a hover policy"): collective thrust + body torques through
# the mixer, 2 s training episodes (more recoveries from hard starts per step; evaluation
# flies the task's 5 s), a sharp precision bonus, learning rate 5e-3, 4.2 M steps in one
# training epoch (one compile, one checkpoint at the end).
# python train/ppo_brax.py --config configs/train/hover_brax.yaml --out runs/hover_brax
trainer: brax
task: hover
seed: 0
env:
  params: crazyflie_x
  randomization: null
  options:
    plant:
      action_mode: thrust_torque  # (collective, roll, pitch, yaw): learns in fewer steps
    reward:
      w_pos_fine: 2.0           # precision bonus 2 exp(-|e| / 2 cm): the last centimetres
      pos_fine_scale: 0.02      # (5 cm: policies settled 1-5 cm off the target)
network:
  policy_hidden: [32, 32]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
ppo:                          # brax.training.agents.ppo.train arguments
  num_timesteps: 4177920      # 102 updates of 512 envs x 4 x 20 steps
  episode_length: 200         # training episodes, control steps (2 s; the env's: 5 s)
  num_envs: 512
  unroll_length: 20
  batch_size: 256
  num_minibatches: 8
  num_updates_per_batch: 4
  learning_rate: 0.005
  entropy_cost: 0.001
  discounting: 0.99
  normalize_observations: true
  num_evals: 2                # one training epoch: a checkpoint at its end (no in-loop
                              # evaluation unless run_evals: true)
eval:
  episodes: 1000
  seed: 12345
