# Crazyflie 2.x in its native "x" configuration, with RotorPy's rotor drag.
name: crazyflie_x_aero
source: >-
  crazyflie_x (RotorPy crazyflie_params.py, after Foerster 2015, "System identification
  of the Crazyflie 2.0 nano quadrocopter", ETH Zurich BSc thesis), plus RotorPy 3.0's
  Crazyflie rotor-drag coefficients k_d = 10.2506e-7 and k_z = 7.553e-7 kg/rad (RotorPy
  crazyflie_params.py, after Eschmann et al. 2024, "Data-driven system identification of
  quadrotors subject to motor delays", arXiv:2404.07837). RotorPy gives c_D, k_flap and
  k_lift as 0 for the Crazyflie; they are 0 here too. rotor_radius is the 46 mm
  propeller's half diameter (for the optional ground effect).
units: SI
mass: 0.030                            # kg
inertia: [1.43e-5, 1.43e-5, 2.89e-5]   # kg m^2 (Ixx, Iyy, Izz)
arm_length: 0.043                      # m, centre of mass to rotor axis
k_thrust: 2.3e-8                       # N / (rad/s)^2
k_drag: 7.8e-10                        # N m / (rad/s)^2
rotor_inertia: 5.0e-8                  # kg m^2 (estimate, see crazyflie_x)
gravity: 9.81                          # m/s^2
motor_tau: 0.072                       # s, first-order motor time constant
omega_min: 0.0                         # rad/s
omega_max: 2500.0                      # rad/s
body_drag: [0.0, 0.0, 0.0]             # N s/m, linear body drag (off)
frame: x
parasitic_drag: [0.0, 0.0, 0.0]        # N/(m/s)^2 (RotorPy: 0)
rotor_drag: [10.2506e-7, 7.553e-7]     # (k_d, k_z), kg/rad, H-force -w_i diag(k_d, k_d, k_z) v_i
k_flap: 0.0                            # kg m/rad (RotorPy: 0)
k_lift: 0.0                            # kg/m (RotorPy: 0)
rotor_radius: 0.023                    # m
