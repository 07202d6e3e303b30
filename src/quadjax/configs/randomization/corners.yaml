# The default ±20 % ranges, and 30 % of episodes flown at the corners of that box (every
# factor at its low or high end): the extreme vehicles, such as heavy with weak motors,
# that independent uniform draws almost never produce.
mass: [0.8, 1.2]
inertia: [0.8, 1.2]
k_thrust: [0.8, 1.2]
k_drag: [0.8, 1.2]
motor_tau: [0.8, 1.2]
edge_probability: 0.3
