# Crazyflie 2.x flown in "+" configuration.
name: crazyflie_plus
source: >-
  gym-pybullet-drones cf2p.urdf (Crazyflie 2.x, "+" layout): m 0.027 kg, ixx = iyy = 1.4e-5,
  izz = 2.17e-5 kg m^2, arm 0.0397 m, kf 3.16e-10 N/RPM^2, km 7.94e-12 N m/RPM^2,
  thrust2weight 2.25. Converted to rad/s: k = k_rpm * (60 / (2 pi))^2. omega_max follows
  from thrust2weight: sqrt(2.25 m g / (4 k_thrust)). rotor_inertia: estimate as for
  crazyflie_x; motor_tau from RotorPy's Crazyflie (the URDF gives none).
units: SI
mass: 0.027                            # kg
inertia: [1.4e-5, 1.4e-5, 2.17e-5]     # kg m^2
arm_length: 0.0397                     # m
k_thrust: 2.8816e-8                    # N / (rad/s)^2  (3.16e-10 N/RPM^2)
k_drag: 7.2404e-10                     # N m / (rad/s)^2  (7.94e-12 N m/RPM^2)
rotor_inertia: 5.0e-8                  # kg m^2 (estimate)
gravity: 9.8                           # m/s^2 (the URDF's environment)
motor_tau: 0.072                       # s
omega_min: 0.0                         # rad/s
omega_max: 2272.0                      # rad/s (21 700 RPM)
body_drag: [0.0, 0.0, 0.0]             # N s/m
frame: "+"
