# All instances detected in one RGB-D frame.
#
# header.frame_id: the frame of every `position` (normally `map`); header.stamp: the frame time.
std_msgs/Header header
# Robot base pose (base_link) in header.frame_id at header.stamp; metres, unit quaternion.
geometry_msgs/Pose robot_pose
# Camera optical frame pose (z forward, x right, y down) in header.frame_id.
geometry_msgs/Pose camera_pose
# Category order of every observation's f_ext vector.
string[] f_ext_categories
InstanceObservation[] observations
