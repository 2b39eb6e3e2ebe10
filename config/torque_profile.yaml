# torque_profile_node: a scenario's torque schedule published on torque_cmd; generated from
# its parameter table (attitude_predictor/ros/params.py; a test checks they agree).
#   ros2 run attitude_predictor torque_profile_node --ros-args --params-file config/torque_profile.yaml
torque_profile:
  ros__parameters:
    # Scenario YAML file: a path, or one under the package's config folder. Must be a
    # string; start-up only.
    scenario: "scenarios/geos1_manoeuvre.yaml"
    # Name of one of the scenario's variants; empty: the scenario itself. Must be a string;
    # start-up only.
    variant: ""
    # Node-clock time of scenario t = 0; < 0: the clock's time at start. [s] Must be a
    # finite number >= -1 s and <= 2.14748e+09 s; start-up only.
    start_time: -1.0
    # Publish each command this many seconds before its stamp (a planned manoeuvre). [s]
    # Must be a finite number >= 0 s and <= 1e+06 s; runtime.
    lead_time: 0.0
    # Body frame: frame_id of the commands. Must be a string; read-only.
    body_frame_id: "base_link"
