# HIPPARCOS payload initialisation (van der Ha 1985, Sec. 4.2): slow scan about the
# MINOR inertia axis at 168.75 deg/h under the 11 micro-N m gyro reaction torque in
# the equatorial plane, over the 20.6 min basic-angle scan.
# Inertia: the paper gives none; these principal moments (x the bisector of the two
# fields of view, z the scan axis) are the least-squares fit to the 30 entries of the
# paper's Table 2 (`attitude-predictor paper --table 2`): 383.2 +- 3.4, 403.5 +- 1.2,
# 343.0 +- 4.3 kg m^2 (1 sigma, the entries' rounding to whole arcmin), residual rms
# 0.24 arcmin. Recovered from the table, not flight data.
# Torque direction alpha = -8 deg in the equatorial plane (the paper's optimum).
# Initial transverse rates (2, 1) deg/h, one of Table 2's worst cases.
name: hipparcos_init
description: HIPPARCOS scan about the minor axis under gyro reaction torque (inertia fitted to the paper's Table 2)
inertia: [383.2, 403.5, 343.04]
initial_rates: [9.696273622190722e-06, 4.848136811095361e-06, 8.181230868723421e-04]
initial_attitude: [0.0, 0.0, 0.0, 1.0]
duration: 1236.0
spin_axis: z
torque_schedule:
  - {t: 0.0, torque: [1.0892948756157274e-05, -1.5309041105607198e-06, 0.0]}
