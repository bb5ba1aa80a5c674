# The whole DGN graph on the MuJoCo simulator (issue 6):
#   dgn-launch launch_scripts/sim.yaml [detector:=nanodet] [keypoints:=xfeat]
#              [sim_params:=my_sim_node.yaml]
#   dgn-navigate --image goal.png        # or call sim/load_episode and send its goal image
# Perception uses the simulator's ground-truth segmentation by default (detector:=ground_truth);
# any ONNX backend of perception_node works too (nanodet, yolov5, yolov8).
dgn_graph: 1
name: sim
description: Simulator, perception, IKG, EKG, decision and planner nodes over loopback DDS.
arguments:
  detector: {default: ground_truth, description: "perception_node detector_backend"}
  # network input side of an ONNX detector; 0: config/perception.yaml's (416). 320 suits the
  # simulator's 320x240 frames (the fetched NanoDet-m exists at 416 and 320)
  detector_input_size: {default: "0", description: "perception_node detector_input_size"}
  # none: category-only goals and no F_int, as the in-process harness (config/sim.yaml
  # perception.keypoints); xfeat/orb give observations and goal images keypoints
  keypoints: {default: none, description: "perception_node keypoint_backend"}
  # a second sim_node parameter file, applied after the shipped one: houses_file, config_file
  # (image size...), episodes_file... (an empty-string override cannot be given on the ROS
  # command line, so these travel in a file; relative paths are relative to this file)
  sim_params: {default: "../config/sim_node.yaml", description: "extra sim_node parameter file"}
  ikg_save_file: {default: "~/.ros/dgn/ikg.json", description: "IKG save file of ikg_node"}
environment:
  ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
nodes:
  - name: sim_node
    executable: sim_node
    parameters: ["$(find-pkg-share dgn_ros)/config/sim_node.yaml", "$(arg sim_params)"]
    required: true
  - name: perception_node
    executable: perception_node
    parameters: ["$(find-pkg-share dgn_ros)/config/perception_node.yaml"]
    parameter_overrides: {detector_backend: "$(arg detector)",
                          detector_input_size: "$(arg detector_input_size)",
                          keypoint_backend: "$(arg keypoints)", reliability: reliable}
    respawn: true
  - name: ikg_node
    executable: ikg_node
    parameters: ["$(find-pkg-share dgn_ros)/config/ikg_node.yaml"]
    parameter_overrides: {save_file: "$(arg ikg_save_file)", sensor_reliability: reliable}
    respawn: true
    respawn_delay: 1.0
  - name: ekg_node
    executable: ekg_node
    parameters: ["$(find-pkg-share dgn_ros)/config/ekg_node.yaml"]
    respawn: true
  - name: decision_node
    executable: decision_node
    parameters: ["$(find-pkg-share dgn_ros)/config/decision_node.yaml"]
    # every episode a new house with the shipped EKG, as the in-process harness
    parameter_overrides: {wait_for_step_done: true, reliability: reliable,
                          reset_ikg_on_goal: true, priors_from_ekg_node: false}
    required: true
  - name: planner_node
    executable: planner_node
    parameters: ["$(find-pkg-share dgn_ros)/config/planner_node.yaml"]
    parameter_overrides: {reliability: reliable}
