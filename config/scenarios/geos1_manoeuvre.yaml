# ESA GEOS-1 verification manoeuvres (van der Ha 1985, Sec. 4.1, Table 1).
# Inertia: Ix, Iy, Iz = 100, 150, 185.42 kg m^2 (principal, z = spin, major axis),
# which gives the paper's J = (Iy-Ix)/(Iz (Iz-Ix)(Iz-Iy)) = 8.914e-5 (kg m^2)^-2.
# Thrust: 7 N axial (+z) thruster 0.725 m off the spin axis at 40 deg from x:
# T = r x F = (r sin40 F, -r cos40 F, 0) = (3.26215, -3.88768, 0) N m (docs/derivation.md).
# The base scenario is manoeuvre 2 (181 s at 11.00 rpm); `variants` hold both
# manoeuvres of Table 1 for `attitude-predictor paper`.
name: geos1_manoeuvre
description: GEOS-1 axial thruster burn, spin-down by rate coupling (Table 1, manoeuvre 2)
inertia: [100.0, 150.0, 185.42]
initial_rates: [0.0, 0.0, 1.1519173063162573]   # 11.00 rpm, no transverse rate
initial_attitude: [0.0, 0.0, 0.0, 1.0]
duration: 200.0
spin_axis: z
torque_schedule:
  - {t: 0.0, torque: [3.2621471191591866, -3.8876755488288133, 0.0]}
  - {t: 181.0, torque: [0.0, 0.0, 0.0]}
variants:
  manoeuvre_1:
    description: Table 1, manoeuvre 1 - 82 s at 10.97 rpm
    initial_rates: [0.0, 0.0, 1.1487757136626677]  # 10.97 rpm
    duration: 82.0
    torque_schedule:
      - {t: 0.0, torque: [3.2621471191591866, -3.8876755488288133, 0.0]}
  manoeuvre_2:
    description: Table 1, manoeuvre 2 - 181 s at 11.00 rpm
    initial_rates: [0.0, 0.0, 1.1519173063162573]  # 11.00 rpm
    duration: 181.0
    torque_schedule:
      - {t: 0.0, torque: [3.2621471191591866, -3.8876755488288133, 0.0]}
