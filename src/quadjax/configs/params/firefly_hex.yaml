# AscTec Firefly hexacopter.
name: firefly_hex
source: >-
  RotorS simulator (ETH Zurich ASL), firefly.xacro: mass 1.5 kg, body inertia
  ixx 0.0347563, iyy 0.0458929, izz 0.0977 kg m^2, arm_length 0.215 m, motor_constant
  8.54858e-06 N/(rad/s)^2, moment_constant 0.016 m (k_drag = 0.016 * 8.54858e-06),
  time_constant_up 0.0125 s, max_rot_velocity 838 rad/s, rotors at 30 + 60 i degrees with
  alternating spin. rotor_inertia from RotorS's rotor model (mass 0.005 kg, radius 0.1 m):
  m (4 r^2) / 12.
units: SI
mass: 1.5                                       # kg
inertia: [0.0347563, 0.0458929, 0.0977]         # kg m^2
arm_length: 0.215                               # m
k_thrust: 8.54858e-6                            # N / (rad/s)^2
k_drag: 1.3677728e-7                            # N m / (rad/s)^2
rotor_inertia: 1.6667e-5                        # kg m^2
gravity: 9.81                                   # m/s^2
motor_tau: 0.0125                               # s
omega_min: 0.0                                  # rad/s
omega_max: 838.0                                # rad/s
body_drag: [0.0, 0.0, 0.0]                      # N s/m
frame: hexx
