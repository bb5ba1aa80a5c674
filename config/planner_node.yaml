# planner_node parameters (dgn_ros/nodes/planner_node.py declares each with its range).
/**/planner_node:
  ros__parameters:
    dgn_config: ""              # empty: config/dgn.yaml (grid + planning sections)
    camera_height_m: 0.9
    camera_pitch_deg: 0.0
    camera_forward_m: 0.0
    reliability: reliable
    depth_max_m: 20.0
    max_pose_age_s: 0.5
    map_period_s: 1.0
    max_linear_speed: 0.3
    max_angular_speed: 1.0
    lookahead_m: 0.4
    goal_tolerance_m: 0.1
    execute_actions: false      # true on a real base: dgn/action -> cmd_vel, dgn/step_done
    move_step_m: 0.25           # = decision_node's
    rotate_step_deg: 90.0
    yaw_tolerance_deg: 3.0
    control_rate_hz: 20.0
