# Domain randomisation: each physical parameter of the preset is multiplied, per episode
# and per drone, by a factor drawn uniformly from [low, high]. Inertia axes are drawn
# independently. Parameters not listed keep their preset value.
mass: [0.8, 1.2]
inertia: [0.8, 1.2]
k_thrust: [0.8, 1.2]
k_drag: [0.8, 1.2]
motor_tau: [0.8, 1.2]
