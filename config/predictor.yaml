# predictor_node parameters (node name attitude_predictor), generated from its parameter table
# (attitude_predictor/ros/params.py; a test checks they agree).
# ros2 run attitude_predictor predictor_node --ros-args --params-file config/predictor.yaml
# Also read by `attitude-predictor replay --params`. Every key is a parameter declared by the
# node (defaults here = the built-in defaults); read-only ones cannot change at runtime.
# Doubles must be written with a decimal point inside lists (rcl refuses mixed lists);
# .inf is a valid double.
attitude_predictor:
  ros__parameters:
    # Inertia in the body frame, kg m^2: 3 principal moments or a row-major 3x3 tensor (9
    # numbers); positive definite, triangle inequality. Changing it re-initialises the
    # predictor. [kg m^2] Must be a list of any number of finite numbers; runtime, physical.
    inertia: [100.0, 150.0, 185.42]
    # Principal spin axis: auto (largest rate component) or the body axis x, y or z (the
    # principal axis closest to it). Must be auto, x, y or z; runtime, physical.
    spin_axis: "auto"
    # Body frame: frame of torque commands and IMU rates (empty frame_id counts as this),
    # child_frame_id of the odometry. Must be a string; read-only.
    body_frame_id: "base_link"
    # Inertial frame the attitude rotates body vectors into (REP-105 defines none for space;
    # this name is ours). Must be a string; read-only.
    inertial_frame_id: "inertial"
    # Frame of a mounted IMU whose messages are rotated by imu_to_body; empty: the IMU
    # publishes in the body frame. Must be a string; read-only.
    imu_frame_id: ""
    # Attitude (x y z w) the prediction starts from when measurements carry no orientation.
    # Must be a list of 4 finite numbers; runtime, physical.
    initial_attitude: [0.0, 0.0, 0.0, 1.0]
    # Rotation (x y z w) from imu_frame_id to the body frame (v_body = q v_imu q*); needs
    # imu_frame_id unless identity. Must be a list of 4 finite numbers; runtime, physical.
    imu_to_body: [0.0, 0.0, 0.0, 1.0]
    # perturbation (van der Ha, numerical fallback outside validity) or numerical (DOP853
    # reference). Must be perturbation or numerical; runtime, physical.
    method: "perturbation"
    # Order of the rate series, 0..2. Must be an integer >= 0 and <= 2; runtime, physical.
    rate_order: 2
    # Order of the Euler-parameter series, 0..2. Must be an integer >= 0 and <= 2; runtime,
    # physical.
    attitude_order: 2
    # Restart the solution from its own state this often inside a forecast, s; 0 = one
    # nutation period, .inf = never; forecast_horizon / rectify_interval at most
    # max_propagation_segments. [s (0 = one nutation period, .inf = never)] Must be a number
    # >= 0 s (0 = one nutation period, .inf = never); runtime, physical.
    rectify_interval: 0.0
    # Validity limit on transverse/spin rate; beyond it a segment is integrated numerically.
    # Must be a number >= 0; runtime, physical.
    eps_max: 0.2
    # Forecast length, s (> 0). [s] Must be a number >= 0 s; runtime.
    forecast_horizon: 10.0
    # Forecast point spacing, s (> 0, <= forecast_horizon, at most 10001 points). [s] Must
    # be a number >= 0 s; runtime.
    forecast_step: 0.1
    # Most forecasts per second of header-stamp time; 0 = one per accepted measurement. [Hz]
    # Must be a number >= 0 Hz; runtime.
    forecast_rate: 10.0
    # Rate of ~/attitude and ~/odometry on the node clock, Hz (> 0). [Hz] Must be a finite
    # number >= 0.001 Hz and <= 10000 Hz; runtime.
    publish_rate: 50.0
    # Rectify the attitude with the IMU orientation when it is provided
    # (orientation_covariance[0] != -1). Must be true or false; runtime.
    use_orientation: true
    # Lower end of the allowed spin rate, rad/s: the spin-rate status warns when the
    # forecast leaves [spin_rate_min, spin_rate_max] (despin warning). [rad/s] Must be a
    # number >= 0 rad/s; runtime.
    spin_rate_min: 0.0
    # Upper end of the allowed spin rate, rad/s (> spin_rate_min; .inf = no upper limit).
    # [rad/s] Must be a number >= 0 rad/s; runtime.
    spin_rate_max: .inf
    # A torque command stamped up to this long before now re-propagates from its stamp;
    # older ones are rejected (stale_command), s. [s] Must be a number >= 0 s; runtime.
    max_command_latency: 0.5
    # A planned torque command may be stamped up to this far ahead of now, s. [s] Must be a
    # number >= 0 s; runtime.
    max_command_lead: 3600.0
    # IMU stamps further ahead of now than this are rejected (future_stamp), s. [s] Must be
    # a number >= 0 s; runtime.
    future_tolerance: 0.5
    # A stamp older than the last by more than this is a time jump (bag loop, restarted
    # simulator): a reset once confirmed (jump_confirmations); less is out_of_order; s, >=
    # max_command_latency + future_tolerance. [s] Must be a number >= 0 s; runtime.
    time_jump_threshold: 1.0
    # A time jump resets the predictor when the node clock went back with the stamps, or
    # after this many consecutive messages in the new time base (the ones before are
    # rejected: unconfirmed_jump). Must be an integer >= 1 and <= 1000; runtime.
    jump_confirmations: 3
    # Work bound per message, in segments (the shortest of rectify_interval, one nutation
    # period and one rotation): a forecast, the bridge to a measurement (beyond it: gap
    # reset) and a late command's re-propagation stay within it. Must be an integer >= 1 and
    # <= 1e+06; runtime.
    max_propagation_segments: 256
    # Measured rate components above this are rejected (absurd_magnitude), rad/s. [rad/s]
    # Must be a number >= 0 rad/s; runtime.
    max_abs_rate: 100.0
    # Torque components above this are rejected (absurd_magnitude), N m; so is a torque that
    # would drive a rate beyond max_abs_rate within forecast_horizon. [N m] Must be a number
    # >= 0 N m; runtime.
    max_abs_torque: 10000.0
    # Diagnostics WARN when the last measurement is older than this, s. [s] Must be a number
    # >= 0 s; runtime.
    stale_warn_after: 1.0
    # Diagnostics ERROR when the last measurement is older than this, s (>=
    # stale_warn_after). [s] Must be a number >= 0 s; runtime.
    stale_error_after: 5.0
    # Most rectifications kept for late commands. Must be an integer >= 1 and <= 1e+06;
    # runtime.
    history_limit: 1000
    # Most torque commands kept (planned ones included); more are rejected (queue_full).
    # Must be an integer >= 1 and <= 1e+06; runtime.
    max_commands: 4096
    # Depth of the imu subscription (sensor-data QoS) and of torque_cmd: messages held while
    # the node is busy (100: 0.1 s of a 1 kHz IMU). Must be an integer >= 1 and <= 100000;
    # read-only.
    qos_depth: 100
    # Measurement update: reset (restart from the measurement, the paper's rectification),
    # weighted (per-component Kalman blend of the prediction and the measurement) or filter
    # (error-state Kalman filter with the full covariance, see
    # attitude_predictor.core.online.update). Must be reset, weighted or filter; runtime.
    rectification: "reset"
    # weighted, filter: random-walk density of the rates the model misses (unmodelled
    # torque), rad/s/sqrt(s), >= 0. [rad/s/sqrt(s)] Must be a number >= 0 rad/s/sqrt(s);
    # runtime.
    rate_process_noise: 1.0e-05
    # weighted, filter: gyro noise stddev used when angular_velocity_covariance is not
    # provided (covariance[0] == -1 or all zero), rad/s, > 0. [rad/s] Must be a number >= 0
    # rad/s; runtime.
    rate_measurement_stddev: 0.001
    # weighted, filter: random-walk density of the attitude the model misses, rad/sqrt(s),
    # >= 0. [rad/sqrt(s)] Must be a number >= 0 rad/sqrt(s); runtime.
    attitude_process_noise: 1.0e-05
    # weighted, filter: orientation noise stddev used when orientation_covariance is all
    # zero, rad, > 0. [rad] Must be a number >= 0 rad; runtime.
    attitude_measurement_stddev: 0.01
    # filter: probability of the chi-square gate on the innovation; a measurement beyond its
    # quantile is refused (innovation_outlier); 1 = no gate. Must be a finite number >= 0
    # and <= 1; runtime.
    gate_probability: 0.999
    # filter: estimate a constant gyro bias (needs orientation measurements for the spin-
    # axis component). Changing it re-initialises the predictor. Must be true or false;
    # runtime, physical.
    estimate_gyro_bias: false
    # filter: initial 1-sigma of each gyro bias component, rad/s, > 0. [rad/s] Must be a
    # number >= 0 rad/s; runtime.
    gyro_bias_stddev: 0.001
    # Forecast uncertainty: inertia 1-sigma, one relative number (each principal moment
    # independently) or 3 kg m^2 (one per principal moment); 0 = exact. Non-zero uncertainty
    # inputs give the forecast a covariance. [1 or kg m^2] Must be a list of 1 or 3 finite
    # numbers; runtime.
    inertia_stddev: [0.0]
    # Forecast uncertainty: relative 1-sigma of each commanded torque's magnitude (scaled by
    # 1 + e), >= 0. [1] Must be a number >= 0 1; runtime.
    torque_magnitude_stddev: 0.0
    # Forecast uncertainty: 1-sigma of each of the two components perpendicular to a
    # commanded torque of the small rotation that turns it, rad, >= 0. [rad] Must be a
    # number >= 0 rad; runtime.
    torque_direction_stddev: 0.0
    # Automatic order choice: largest estimated attitude error of a forecast, rad; 0 = off
    # (use rate_order, attitude_order, rectify_interval). [rad (0 = off)] Must be a number
    # >= 0 rad (0 = off); runtime.
    attitude_tolerance_rad: 0.0
    # Automatic order choice: largest estimated rate error of a forecast, rad/s; 0 = off.
    # [rad/s (0 = off)] Must be a number >= 0 rad/s (0 = off); runtime.
    rate_tolerance_rad_s: 0.0
    # Publish on ~/preview/horizon_<H in ms>ms, at publish_rate, the prediction for now + H
    # for each H (nav_msgs/Odometry stamped with the time it predicts); empty: none. [s]
    # Must be a list of any number of finite numbers, each >= 0.001 s and <= 1e+06 s; start-
    # up only.
    preview_horizons: [1.0, 10.0]
    # hardware_id of the /diagnostics statuses; empty: the node's name. Must be a string;
    # read-only.
    hardware_id: ""
    # Period of /diagnostics on the node clock (sim time: seconds of sim time). [s] Must be
    # a finite number >= 0.01 s and <= 3600 s; runtime.
    diagnostics_period: 1.0
    # Compute and publish forecasts and the published states on a thread of the node's (the
    # compiled kernels release the GIL); false: on the executor thread once no measurement
    # is queued. Equal latency on 2 cores (README). Must be true or false; read-only.
    forecast_thread: false
