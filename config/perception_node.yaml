# perception_node parameters (dgn_ros/nodes/perception_node.py declares each with its range).
/**/perception_node:
  ros__parameters:
    config_file: ""                 # empty: config/perception.yaml
    ekg_file: ""                    # empty: config/ekg.json (observation vocabulary, F_ext)
    detector_backend: ""            # "" (config's) | nanodet | yolov5 | yolov8 | ground_truth
    detector_model: ""
    keypoint_backend: ""            # "" (config's) | xfeat | orb | akaze | superpoint | none
    reliability: reliable           # best_effort for a camera publishing best effort
    sync_tolerance_s: 0.0           # 0: colour/depth stamps must be equal
    sync_buffer_size: 10
    max_pose_age_s: 0.25
    pose_wait_s: 0.1
    camera_height_m: 0.9            # matches config/sim.yaml simulator.camera_height_m
    camera_pitch_deg: 0.0
    camera_forward_m: 0.0
    map_frame: map
