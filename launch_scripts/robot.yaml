# The DGN graph on a real robot (issue 6): RealSense D4xx + a velocity base.
#   dgn-launch launch_scripts/robot.yaml [detector:=nanodet]
# The RealSense driver is external: start realsense2_camera (realsense-ros 4.x) yourself with
# aligned depth enabled (align_depth.enable:=true); its default topic names
# (camera/camera/color/image_raw, camera/camera/aligned_depth_to_color/image_raw,
# camera/camera/color/camera_info) are the names these nodes use. Poses come from TF (REP 105):
# the base driver publishes odom -> base_link and takes `cmd_vel`, the robot description
# (robot_state_publisher) base_link -> camera_link, the RealSense driver camera_link -> its
# optical frames, and localisation map -> odom (without one, publish a static identity
# map -> odom). A base without TF: pose_source:=odom (nav_msgs/Odometry on `odom` + the
# camera_* extrinsics parameters in the nodes' parameter files). Camera data is subscribed best_effort
# (sensor-data QoS, as the driver publishes it).
dgn_graph: 1
name: robot
description: Perception, IKG, EKG, decision and planner nodes for a RealSense on a mobile base.
arguments:
  detector: {default: nanodet, description: "perception_node detector_backend (ONNX)"}
  ikg_save_file: {default: "~/.ros/dgn/ikg.json", description: "IKG save file of ikg_node"}
  # the EKG learned online (ekg/update_from_ikg after each goal) survives restarts; the
  # decision node navigates on it (priors_from_ekg_node)
  ekg_save_file: {default: "~/.ros/dgn/ekg.json", description: "EKG save file of ekg_node"}
  pose_source: {default: tf, description: "tf (the robot's TF tree) or odom (odometry + extrinsics)"}
nodes:
  - name: perception_node
    executable: perception_node
    parameters: ["$(find-pkg-share dgn_ros)/config/perception_node.yaml"]
    parameter_overrides: {detector_backend: "$(arg detector)", reliability: best_effort,
                          pose_source: "$(arg pose_source)"}
    respawn: true
  - name: ikg_node
    executable: ikg_node
    parameters: ["$(find-pkg-share dgn_ros)/config/ikg_node.yaml"]
    parameter_overrides: {save_file: "$(arg ikg_save_file)", sensor_reliability: best_effort}
    respawn: true
    respawn_delay: 1.0
  - name: ekg_node
    executable: ekg_node
    parameters: ["$(find-pkg-share dgn_ros)/config/ekg_node.yaml"]
    parameter_overrides: {save_file: "$(arg ekg_save_file)"}
    respawn: true
  - name: decision_node
    executable: decision_node
    parameters: ["$(find-pkg-share dgn_ros)/config/decision_node.yaml"]
    # no simulator: planner_node executes each discrete action on cmd_vel and reports it on
    # dgn/step_done, which stands in for sim/step_done
    parameter_overrides: {wait_for_step_done: true, reliability: best_effort,
                          pose_source: "$(arg pose_source)"}
    remappings: {sim/step_done: dgn/step_done}
    respawn: true
  - name: planner_node
    executable: planner_node
    parameters: ["$(find-pkg-share dgn_ros)/config/planner_node.yaml"]
    parameter_overrides: {reliability: best_effort, execute_actions: true,
                          pose_source: "$(arg pose_source)"}
    respawn: true
