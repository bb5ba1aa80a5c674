# Bag replay graph: a recorded RealSense (or sim_node) bag stands in for the camera and the base.
#   dgn-launch launch_scripts/replay.yaml bag:=bags/run1 [detector:=nanodet] [rate:=0.5]
# The bag must hold the camera topics (colour, aligned depth, camera_info) and the poses: /tf and
# /tf_static (a robot's TF tree, or a sim_node run), or `odom` with pose_source:=odom; the graph
# rebuilds the IKG from it (watch dgn/ikg and dgn/ikg_markers). For a recorded simulator run,
# `dgn-replay-eval BAG` runs the same perception + IKG code in-process and scores the IKG
# against the ground truth the bag carries.
dgn_graph: 1
name: replay
description: Replay a recorded RGB-D bag (with /clock) into perception, IKG and EKG nodes.
arguments:
  bag: {default: null, description: "bag folder to replay"}
  rate: {default: "1.0", description: "playback speed factor"}
  detector: {default: nanodet, description: "perception_node detector_backend"}
  pose_source: {default: tf, description: "perception_node pose_source: tf or odom"}
  ikg_save_file: {default: "", description: "IKG save file of ikg_node (empty: not saved)"}
environment:
  ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
nodes:
  - name: bag_player
    executable: dgn-bag-play
    arguments: ["$(arg bag)", "--clock", "--rate", "$(arg rate)"]
    ros_args: false
  - name: perception_node
    executable: perception_node
    parameters: ["$(find-pkg-share dgn_ros)/config/perception_node.yaml"]
    parameter_overrides: {detector_backend: "$(arg detector)", reliability: reliable,
                          pose_source: "$(arg pose_source)"}
    respawn: true
  - name: ikg_node
    executable: ikg_node
    parameters: ["$(find-pkg-share dgn_ros)/config/ikg_node.yaml"]
    parameter_overrides: {save_file: "$(arg ikg_save_file)", sensor_reliability: reliable}
    respawn: true
  - name: ekg_node
    executable: ekg_node
    parameters: ["$(find-pkg-share dgn_ros)/config/ekg_node.yaml"]
    respawn: true
