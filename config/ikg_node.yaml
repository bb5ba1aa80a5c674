# ikg_node parameters (dgn_ros/nodes/ikg_node.py declares each with its range).
/**/ikg_node:
  ros__parameters:
    config_file: ""                  # empty: the shipped config/dgn.yaml (ikg, grid, matching)
    ekg_file: ""                     # empty: the config's ekg.path (F_ext vocabulary)
    frame_id: map
    save_file: "~/.ros/dgn/ikg.json" # empty disables saving and resuming
    save_period_s: 5.0               # 0: save after every update
    resume: true                     # load save_file at start when it exists
    marker_period_s: 1.0
    use_depth_grid: true             # occupancy grid from aligned depth for Eq. 3
    depth_buffer: 30
    sensor_reliability: best_effort
