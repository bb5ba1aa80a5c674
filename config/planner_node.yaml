# planner_node parameters (dgn_ros/nodes/planner_node.py declares each with its range).
/**/planner_node:
  ros__parameters:
    dgn_config: ""              # empty: config/dgn.yaml (grid + planning sections)
    reliability: reliable
    depth_max_m: 20.0
    pose_wait_s: 0.2
    pose_source: tf                 # tf: /tf + /tf_static | odom: odometry + camera_* below
    map_frame: map                  # fixed frame of the outputs (the TF lookup target)
    base_frame: base_link
    camera_frame: ""                # empty: the frame_id of each image
    max_pose_age_s: 0.5
    camera_height_m: 0.9            # odom only: matches config/sim.yaml simulator.camera_height_m
    camera_pitch_deg: 0.0           # odom only
    camera_forward_m: 0.0           # odom only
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
