# A 450 mm-class quadrotor (DJI F450 frame, 10" propellers), "x" configuration.
name: quad450_x
source: >-
  Quan Quan, "Introduction to Multicopter Design and Control", Springer 2017, the DJI
  F450-based example multicopter (mass, inertia, arm, thrust and torque coefficients,
  propeller inertia, motor time constant). Representative values for the class, not a
  measured airframe.
units: SI
mass: 1.4                              # kg
inertia: [0.0211, 0.0219, 0.0366]      # kg m^2
arm_length: 0.225                      # m (450 mm motor-to-motor diagonal)
k_thrust: 1.105e-5                     # N / (rad/s)^2
k_drag: 1.779e-7                       # N m / (rad/s)^2
rotor_inertia: 1.287e-4                # kg m^2 (propeller + motor bell)
gravity: 9.81                          # m/s^2
motor_tau: 0.0136                      # s
omega_min: 0.0                         # rad/s
omega_max: 1050.0                      # rad/s
body_drag: [0.0, 0.0, 0.0]             # N s/m
frame: x
