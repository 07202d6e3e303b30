# Brax PPO, hover in wind and under pushes: the Crazyflie with RotorPy's rotor drag
# (crazyflie_x_aero; wind acts through it), a mean wind of 0-4 m/s from any direction
# per episode, sinusoidal gusts up to 1 m/s, Dryden turbulence (sigma_w 0.4 m/s, so
# 0.8 m/s horizontally at 2 m), and pushes of up to 40 % of the weight for 0.1 s about
# every 2 s. The position-error integral is observed, so the policy can cancel the
# steady drag of the mean wind (integral action). hover_brax's network and actions,
# 16.7 M steps at learning rate 3e-3 with gradient clipping, then 5.6 M at 3e-4 (at 5e-3
# and 11 M steps without the stage, seeds 0 and 2 stalled at 80 % and 55 % in a 3 m/s
# wind). docs/environments.md, "Wind and pushes", has its figures against the calm-air
# policy and the geometric controller.
# python train/ppo_brax.py --config configs/train/hover_wind_brax.yaml --out runs/hover_wind
trainer: brax
task: hover
seed: 0
env:
  params: crazyflie_x_aero
  randomization: null
  options:
    plant:
      action_mode: thrust_torque
      wind:
        speed: [0.0, 4.0]       # m/s, mean, horizontal, random direction per episode
        gust_amplitude: [0.0, 1.0]
        gust_period: [1.0, 5.0]
        turbulence: 0.4         # Dryden sigma_w, m/s
      disturbance:
        rate: 0.5               # pushes per second
        force: [0.0, 0.4]       # x the weight
        duration: 0.1           # s
    observation:
      integral_obs: true        # the position-error integral: cancels steady wind drag
    reward:
      w_pos_fine: 2.0           # precision bonus 2 exp(-|e| / 2 cm), as hover_brax's:
      pos_fine_scale: 0.02      # (5 cm: the median at 3 m/s was 1.24 cm; now 0.4-1.1 cm)
network:
  policy_hidden: [32, 32]
  value_hidden: [64, 64]
  activation: tanh
  init_noise_std: 0.5
ppo:                          # brax.training.agents.ppo.train arguments
  num_timesteps: 16711680     # 408 updates of 512 envs x 4 x 20 steps
  episode_length: 200
  num_envs: 512
  unroll_length: 20
  batch_size: 256
  num_minibatches: 8
  num_updates_per_batch: 4
  learning_rate: 0.003
  max_grad_norm: 1.0
  entropy_cost: 0.001
  discounting: 0.99
  normalize_observations: true
  num_evals: 2
stages:
  - num_timesteps: 22282240   # then 5.6 M steps at a tenth of the learning rate
    learning_rate: 0.0003
    num_evals: 2
eval:
  episodes: 1000
  seed: 12345
