# torque_profile_node: a scenario's torque schedule published on torque_cmd.
#   ros2 run attitude_predictor torque_profile_node --ros-args --params-file config/torque_profile.yaml
torque_profile:
  ros__parameters:
    scenario: scenarios/geos1_manoeuvre.yaml  # a path, or one under the package's config/
    variant: ""                               # a variant of the scenario; empty: the scenario
    start_time: -1.0                          # node-clock time of scenario t = 0; < 0: at start
    lead_time: 0.5                            # s: publish commands this far ahead of their stamp
    body_frame_id: base_link                  # read-only
