# GEOS-1 despin manoeuvre 2 (181 s axial burn at 11.00 rpm, van der Ha 1985 Table 1)
# with the dispersions a GNC team would assume before the burn: inertia known to 2 %
# per principal moment, thrust magnitude to 3 % and direction to 1 deg (1-sigma),
# burn cut-off time +-1 s (uniform), 1e-3 rad/s (1-sigma) residual rates, 0.01 rad
# initial attitude knowledge. The limit: the spin must not drop below 1.0 rad/s
# (9.55 rpm; the nominal burn ends near 9.5 rpm, so this is the question "how likely
# does the despin overshoot?"). The burn runs at eps ~ 0.19, near eps_max = 0.2, so a
# share of the samples falls back to numerical integration (counted as fallbacks).
name: geos1_dispersion
description: GEOS-1 despin (Table 1, manoeuvre 2) with inertia, thrust, timing and state dispersions
inertia: [100.0, 150.0, 185.42]
initial_rates: [0.0, 0.0, 1.1519173063162573]   # 11.00 rpm
initial_attitude: [0.0, 0.0, 0.0, 1.0]
duration: 200.0
spin_axis: z
torque_schedule:
  - {t: 0.0, torque: [3.2621471191591866, -3.8876755488288133, 0.0]}
  - {t: 181.0, torque: [0.0, 0.0, 0.0]}
dispersions:
  inertia:
    relative: {distribution: normal, sigma: 0.02}
  initial_rates: {distribution: normal, sigma: 1.0e-3}
  initial_attitude: {distribution: normal, sigma: 0.01}
  torque:
    magnitude: {distribution: normal, sigma: 0.03}
    direction: {distribution: truncated_normal, sigma: 0.0175, low: -0.0524, high: 0.0524}
  torque_schedule:
    - {}
    - {t: {distribution: uniform, low: -1.0, high: 1.0}}
spin_rate_limit: {min: 1.0}
