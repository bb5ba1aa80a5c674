# dgn_ros simulator + evaluation harness (dgn_ros/sim/config.py documents every key).
simulator:
  width: 320              # paper: 600
  height: 240             # paper: 600
  hfov_deg: 90.0
  camera_height_m: 0.9
  camera_pitch_deg: 0.0
  robot_radius_m: 0.2
  robot_height_m: 1.0
  floor_clearance_m: 0.05
  step_m: 0.25
  rotate_deg: 90.0
  wall_thickness_m: 0.04
  texture_px: 64
  depth_max_m: 20.0
episodes:
  seed: 0
  episodes_per_house: 5
  grid_m: 0.25
  success_distance_m: 1.0
  goal_distance_m: 1.0
  min_goal_pixels: 40              # target pixels the goal image must show; its centre column must cross them
  min_path_m: 1.0
  max_steps: 500
  target_categories: []   # empty: the COCO-covered AI2-THOR types (dgn_ros/core/vocabulary.py)
perception:
  min_pixels: 15          # visible pixels an instance needs to be reported (at 320x240; about 70 at the paper's 600x600)
  max_depth_m: 6.0
  miss_rate: 0.2
  false_positive_rate: 0.1
  confusion_rate: 0.05
  keypoints: none         # F_int extractor: orb, akaze, xfeat or none (category-only); orb/xfeat
                          # lose the goal on the sim's textures (dev SR 13.3 with orb), see sim/config.py
  max_keypoints: 1024
  appearance: true        # colour histograms of observations and goal: tell instances of one
                          # category apart (dgn_ros/core/appearance.py); false: category only
  detector_config: ""     # onnx mode: perception YAML ("" = config/perception.yaml, nanodet)
  goal_max_depth_m: 1.5   # with the goal image's depth: farther detections are not the goal (0: depth unused)
evaluation:
  workers: 2
  agents: [oracle, random]
  perception: gt          # gt, noisy or onnx (ONNX detector on the RGB image)
  pictures: 10
  agent_seed: 0
  goal_depth: true        # DGN agents see the goal image's depth too (goal choice); false: RGB only, as the paper
