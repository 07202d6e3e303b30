# Crazyflie 2.x in its native "x" configuration.
name: crazyflie_x
source: >-
  RotorPy crazyflie_params.py (after Foerster 2015, "System identification of the
  Crazyflie 2.0 nano quadrocopter", ETH Zurich BSc thesis). rotor_inertia is an estimate
  (46 mm propeller of ~0.25 g as a thin rod plus the coreless motor's rotor), not measured.
units: SI
mass: 0.030                            # kg
inertia: [1.43e-5, 1.43e-5, 2.89e-5]   # kg m^2 (Ixx, Iyy, Izz)
arm_length: 0.043                      # m, centre of mass to rotor axis
k_thrust: 2.3e-8                       # N / (rad/s)^2
k_drag: 7.8e-10                        # N m / (rad/s)^2
rotor_inertia: 5.0e-8                  # kg m^2 (estimate, see source)
gravity: 9.81                          # m/s^2
motor_tau: 0.072                       # s, first-order motor time constant
omega_min: 0.0                         # rad/s
omega_max: 2500.0                      # rad/s
body_drag: [0.0, 0.0, 0.0]             # N s/m, linear body drag (off)
frame: x
