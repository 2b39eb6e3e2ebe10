# HIPPARCOS payload initialisation (van der Ha 1985, Sec. 4.2; inertia a stand-in, see
# hipparcos_init.yaml) with inertia, torque and initial-rate dispersions: inertia 2 %
# per principal moment, gyro reaction torque 3 % in magnitude and 1 deg in direction,
# initial transverse rates 1 deg/h and spin rate 0.5 % (1-sigma). eps ~ 0.05: well
# inside validity, so every sample is computed by the perturbation solution.
# The limit: the scan rate must stay within 168.75 deg/h +- 1 %.
name: hipparcos_dispersion
description: HIPPARCOS minor-axis scan under gyro reaction torque with inertia, torque and rate dispersions
inertia: [1500.0, 1700.0, 1100.0]
initial_rates: [9.696273622190722e-06, 4.848136811095361e-06, 8.181230868723421e-04]
initial_attitude: [0.0, 0.0, 0.0, 1.0]
duration: 1236.0
spin_axis: z
torque_schedule:
  - {t: 0.0, torque: [1.0892948756157274e-05, -1.5309041105607198e-06, 0.0]}
dispersions:
  inertia:
    relative: 0.02
  initial_rates: [4.84813681e-06, 4.84813681e-06, 4.09e-06]
  torque:
    magnitude: 0.03
    direction: 0.0174533
spin_rate_limit: {min: 8.0994e-04, max: 8.2630e-04}
