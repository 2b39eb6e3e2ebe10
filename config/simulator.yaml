# simulator_node: the true rigid body (numerical reference), its IMU and the truth.
#   ros2 run attitude_predictor simulator_node --ros-args --params-file config/simulator.yaml
# Defaults: GEOS-1 (van der Ha 1985, Table 1) spinning at 11.00 rpm about its major axis z.
attitude_simulator:
  ros__parameters:
    inertia: [100.0, 150.0, 185.42]          # kg m^2: 3 principal moments or 9 tensor numbers
    initial_rates: [0.0, 0.0, 1.1519173063162573]   # rad/s, body frame
    initial_attitude: [0.0, 0.0, 0.0, 1.0]   # x y z w, body -> inertial
    body_frame_id: base_link                  # read-only
    inertial_frame_id: inertial               # read-only; REP-105 has no inertial frame
    imu_rate: 50.0                            # Hz of simulation time (0: off)
    truth_rate: 50.0                          # Hz of simulation time (0: off)
    clock_rate: 100.0                         # least /clock rate with publish_clock, Hz
    angular_velocity_stddev: 0.0005           # rad/s, gyro white noise per axis
    gyro_bias: [0.0, 0.0, 0.0]                # rad/s, constant
    orientation_stddev: 0.001                 # rad; < 0: no orientation (covariance[0] = -1)
    seed: 0                                   # IMU noise seed
    publish_clock: false                      # true: own sim time, publish /clock
    real_time_factor: 1.0                     # sim s per wall s with publish_clock; it steps
                                              # every 20 ms of wall time, so > 1 sends bursts of
                                              # imu_rate * real_time_factor * 0.02 messages:
                                              # size the subscribers' queues (qos_depth) for them
    start_time: 1.0                           # sim time of the first step with publish_clock, s
