# decision_node parameters (dgn_ros/nodes/decision_node.py declares each with its range).
/**/decision_node:
  ros__parameters:
    dgn_config: ""              # empty: config/dgn.yaml
    ekg_file: ""                # empty: config/ekg.json (same as dgn-eval's DGN agent)
    move_step_m: 0.25           # the simulator's step (config/sim.yaml simulator.step_m)
    rotate_step_deg: 90.0       # the simulator's turn (simulator.rotate_deg)
    use_ekg: true
    use_ikg: true
    goal_category: ""           # fallback when describe_goal_image is absent; empty: abort
    use_goal_keypoints: false   # the in-process harness gives no keypoints ...
    use_goal_appearance: true   # ... but the goal's colour histogram
    describe_timeout_s: 10.0
    max_steps: 500
    wait_for_step_done: true    # simulator; false on a robot
    step_timeout_s: 30.0
    observation_wait_s: 2.0     # a frame perception skipped is decided on without detections
    # poses of the frames perception skipped, and the path length:
    pose_source: tf                 # tf: /tf + /tf_static | odom: odometry + camera_* below
    map_frame: map                  # fixed frame of the outputs (the TF lookup target)
    base_frame: base_link
    camera_frame: ""                # empty: the frame_id of each image
    max_pose_age_s: 0.25
    camera_height_m: 0.9            # odom only: matches config/sim.yaml simulator.camera_height_m
    camera_pitch_deg: 0.0           # odom only
    camera_forward_m: 0.0           # odom only
    reliability: reliable
    depth_max_m: 20.0
    log_priors: true
    priors_from_ekg_node: true  # the goal's EKG row from ekg_node (query_priors); sim.yaml: false
    update_ekg_at_end: true
    reset_ikg_on_goal: false    # true in launch_scripts/sim.yaml: each goal is a new house
    resume_ikg: true            # without reset: start each goal from ikg_node's IKG (ikg/get)
