# Crazyflie 2.x ("x") with asymmetric first-order motor lag in the state.
name: crazyflie_x_lag
source: >-
  crazyflie_x (RotorPy crazyflie_params.py after Foerster 2015) with motor dynamics on and
  separate rise and fall time constants from crazyflow's (utiasDSL) cf2x_L250
  first-principles rotor model, rotor_dyn_coef = [7.356, 0, 0, 2.444e-4] in RPM units
  (spin-up d(rpm)/dt = 7.356 (cmd - rpm); spin-down 2.444e-4 (cmd^2 - rpm^2)), linearised
  at this vehicle's hover speed (17 084 rpm): tau_up = 1 / 7.356 = 0.136 s,
  tau_down = 1 / (2 * 2.444e-4 * 17084) = 0.120 s.
units: SI
mass: 0.030                            # kg
inertia: [1.43e-5, 1.43e-5, 2.89e-5]   # kg m^2 (Ixx, Iyy, Izz)
arm_length: 0.043                      # m, centre of mass to rotor axis
k_thrust: 2.3e-8                       # N / (rad/s)^2
k_drag: 7.8e-10                        # N m / (rad/s)^2
rotor_inertia: 5.0e-8                  # kg m^2 (estimate, as crazyflie_x)
gravity: 9.81                          # m/s^2
motor_tau: 0.136                       # s, rise time constant
motor_tau_down: 0.120                  # s, fall time constant
motor_dynamics: true
omega_min: 0.0                         # rad/s
omega_max: 2500.0                      # rad/s
body_drag: [0.0, 0.0, 0.0]             # N s/m
frame: x
