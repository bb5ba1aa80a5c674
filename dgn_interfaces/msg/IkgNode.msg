# One instance node of the Internal Knowledge Graph (paper Sec. III-A.2).
#
# position: metres in the IkgSnapshot header frame (normally `map`).
uint32 id
# AI2-THOR object type.
string category
geometry_msgs/Point position
# External feature F_ext (Eq. 1-2), metres, ordered as IkgSnapshot.f_ext_categories.
float32[] f_ext
# Recognition count sigma(v) (Eq. 6): how many frames this instance was associated in.
uint32 sigma
# Stamp of the latest associated observation.
builtin_interfaces/Time last_seen
# True once the robot has reached this instance as a navigation sub-target.
bool visited
# Number of stored keypoints (F_int); the descriptors themselves stay in the IKG node.
uint32 num_keypoints
