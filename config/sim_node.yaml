# sim_node parameters (dgn_ros/nodes/sim_node.py declares each with its range).
/**/sim_node:
  ros__parameters:
    houses_file: ""                 # empty: <data_dir>/houses/dev.jsonl.gz
    house_index: -1                 # -1: no house until an episode is loaded
    episodes_file: ""               # loaded at start-up when set; default of sim/load_episode
    episode_index: 0
    config_file: ""                 # empty: config/sim.yaml
    width: 0                        # 0: config/sim.yaml's
    height: 0
    hfov_deg: 0.0
    publish_segmentation: true      # sim/instance_ids (ground-truth perception)
    step_period_s: 0.5              # simulated seconds per discrete action
    cmd_vel_rate_hz: 10.0
    cmd_vel_timeout_s: 0.5
    reliability: reliable           # camera topics QoS
    camera_frame: camera_color_optical_frame
    odom_frame: odom
    base_frame: base_link
    map_frame: map                  # /tf_static: map -> odom (identity: the sim pose is truth)
    camera_link_frame: camera_link  # /tf_static: base -> camera_link -> camera_frame
    publish_tf: true                # /tf odom -> base with every frame
    match_wait_s: 5.0               # before an episode's first frame: wait for DDS matches
    match_settle_s: 0.5             # ... and for them to hold this long (see nodes/discovery.py)
