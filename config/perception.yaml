# Perception parameters (dgn_ros/perception/config.py documents every key).
detector:
  backend: nanodet         # nanodet (NanoDet-m, fetched), yolov5 (yolov3-tiny, fetched), yolov8 (bring yolov8n.onnx), ground_truth
  model: null              # null: the model `make models` built; or a path to your ONNX file
  class_names: null        # null: the fetched model's coco.names / the ONNX metadata
  input_size: 416
  score_threshold: 0.3
  iou_threshold: 0.45
  max_detections: 100
  letterbox: null
  min_mask_pixels: 15      # ground_truth backend; = config/sim.yaml perception.min_pixels
keypoints:
  backend: xfeat           # xfeat (fetched), orb, akaze, superpoint (bring superpoint.onnx)
  model: null
  max_keypoints: 2048
matcher:
  ratio: 0.9
depth:
  mm_scale: 0.001          # 16UC1 millimetres (RealSense); TUM PNGs: 0.0002
  min_m: 0.1
  max_m: 10.0
  central_fraction: 0.5
  min_valid_pixels: 10
robot_size_m: 0.2
threads: 0
appearance: true           # colour histograms (instance + surround) per observation and goal (core/appearance.py)
goal_max_depth_m: 1.5       # with the goal image's depth: farther detections are not the goal (0: depth unused)
