# simulator_node: the true rigid body (numerical reference), its IMU and the truth; generated
# from its parameter table (attitude_predictor/ros/params.py; a test checks they agree).
#   ros2 run attitude_predictor simulator_node --ros-args --params-file config/simulator.yaml
# Defaults: GEOS-1 (van der Ha 1985, Table 1) spinning at 11.00 rpm about its major axis z.
# With publish_clock the simulator steps every 20 ms of wall time, so real_time_factor > 1
# sends bursts of imu_rate * real_time_factor * 0.02 messages: size the subscribers' queues
# (qos_depth) for them.
attitude_simulator:
  ros__parameters:
    # Inertia in the body frame: 3 principal moments or 9 tensor numbers (row-major). A
    # change takes effect at once; the state is kept. [kg m^2] Must be a list of 3 or 9
    # finite numbers; runtime, physical.
    inertia: [100.0, 150.0, 185.42]
    # Body rates at start_time, body frame. [rad/s] Must be a list of 3 finite numbers;
    # start-up only.
    initial_rates: [0.0, 0.0, 1.1519173063162573]
    # Attitude at start_time, quaternion x y z w rotating body into inertial. Must be a list
    # of 4 finite numbers; start-up only.
    initial_attitude: [0.0, 0.0, 0.0, 1.0]
    # Body frame: frame_id of imu, child_frame_id of truth. Must be a string; read-only.
    body_frame_id: "base_link"
    # Inertial frame: frame_id of truth (REP-105 defines none for space). Must be a string;
    # read-only.
    inertial_frame_id: "inertial"
    # IMU rate, of simulation time (0: no imu). [Hz] Must be a finite number >= 0 Hz and <=
    # 10000 Hz; runtime.
    imu_rate: 50.0
    # Truth rate, of simulation time (0: no truth). [Hz] Must be a finite number >= 0 Hz and
    # <= 10000 Hz; runtime.
    truth_rate: 50.0
    # Least /clock rate with publish_clock, of simulation time. [Hz] Must be a finite number
    # >= 0.001 Hz and <= 10000 Hz; runtime.
    clock_rate: 100.0
    # Gyro white noise per axis (covariance diagonal = its square). [rad/s] Must be a finite
    # number >= 0 rad/s and <= 10 rad/s; runtime.
    angular_velocity_stddev: 0.0005
    # Constant gyro bias, body frame (not in the covariance). [rad/s] Must be a list of 3
    # finite numbers; runtime.
    gyro_bias: [0.0, 0.0, 0.0]
    # Orientation noise per axis of a small random rotation; < 0: the IMU gives no
    # orientation (orientation_covariance[0] = -1). [rad] Must be a finite number >= -1 rad
    # and <= 3.14159 rad; runtime.
    orientation_stddev: 0.001
    # Seed of the IMU noise: the same seed gives the same noise. Must be an integer >= 0 and
    # <= 2.14748e+09; start-up only.
    seed: 0
    # Own simulation time: run at real_time_factor and publish /clock. Must be true or
    # false; start-up only.
    publish_clock: false
    # Simulation seconds per wall second with publish_clock. Must be a finite number >=
    # 0.001 and <= 10000; runtime.
    real_time_factor: 1.0
    # Simulation time of the first step with publish_clock (> 0 advised: ROS reads a zero
    # time as 'no clock yet'). [s] Must be a finite number >= 0 s and <= 2.14748e+09 s;
    # start-up only.
    start_time: 1.0
    # Torque components above this are refused (absurd_magnitude), as the predictor does. [N
    # m] Must be a finite number > 0 N m and <= 1e+09 N m; runtime.
    max_abs_torque: 10000.0
