# Bag replay graph: a recorded RealSense bag stands in for the camera.
#   dgn-launch launch_scripts/replay.yaml bag:=bags/tum_office
# The perception and mapping nodes join this graph as they land (issue 6).
dgn_graph: 1
name: replay
description: Replay a recorded RGB-D bag with /clock and serve the EKG.
arguments:
  bag: {default: null, description: "bag folder to replay"}
  rate: {default: "1.0", description: "playback speed factor"}
environment:
  ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
nodes:
  - name: bag_player
    executable: dgn-bag-play
    arguments: ["$(arg bag)", "--loop", "--clock", "--rate", "$(arg rate)"]
    ros_args: false
    required: true
  - name: ekg_node
    executable: ekg_node
    parameters: ["$(find-pkg-share dgn_ros)/config/ekg_node.yaml"]
    respawn: true
    respawn_delay: 1.0
