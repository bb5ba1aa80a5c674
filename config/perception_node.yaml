# perception_node parameters (dgn_ros/nodes/perception_node.py declares each with its range).
/**/perception_node:
  ros__parameters:
    config_file: ""                 # empty: config/perception.yaml
    ekg_file: ""                    # empty: config/ekg.json (observation vocabulary, F_ext)
    detector_backend: ""            # "" (config's) | nanodet | yolov5 | yolov8 | ground_truth
    detector_model: ""
    detector_input_size: 0          # 0: the config's (416); the fetched NanoDet-m: 416 or 320
    keypoint_backend: ""            # "" (config's) | xfeat | orb | akaze | superpoint | none
    reliability: reliable           # best_effort for a camera publishing best effort
    sync_tolerance_s: 0.0           # 0: colour/depth stamps must be equal
    sync_buffer_size: 10
    pose_wait_s: 0.1                # wait this long for TF/odometry at or after a frame
    pose_source: tf                 # tf: /tf + /tf_static | odom: odometry + camera_* below
    map_frame: map                  # fixed frame of the outputs (the TF lookup target)
    base_frame: base_link
    camera_frame: ""                # empty: the frame_id of each image
    max_pose_age_s: 0.25
    camera_height_m: 0.9            # odom only: matches config/sim.yaml simulator.camera_height_m
    camera_pitch_deg: 0.0           # odom only
    camera_forward_m: 0.0           # odom only
