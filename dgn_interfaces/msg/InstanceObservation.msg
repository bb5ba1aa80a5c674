# One object instance seen in one camera frame, lifted to 3-D (paper Sec. III-A.1).
#
# Frames and units: `position` is in the frame named by the enclosing
# InstanceObservationArray header (normally `map`, REP 105), metres, x forward, y left, z up.
# Pixel quantities refer to the colour image the detection was made on.

# AI2-THOR object type (the EKG vocabulary), e.g. "Chair". Detector labels are mapped to it.
string category
# The detector's own label before mapping (e.g. COCO "chair"); empty for ground truth.
string detector_label
# Detector confidence in [0, 1].
float32 score
# Bounding box in image pixels: x_min, y_min, x_max, y_max.
float32[4] bbox
# Centre of the instance, metres, in the array's header frame.
geometry_msgs/Point position
# External feature F_ext (Eq. 1-2), metres: one entry per EKG category, in the order given by
# InstanceObservationArray.f_ext_categories. Empty when the producer does not compute it.
float32[] f_ext
# Internal feature F_int: keypoints inside the box, row-major (u0, v0, u1, v1, ...) in pixels.
float32[] keypoints
# Descriptors, row-major, num_keypoints x descriptor_size.
float32[] descriptors
uint32 descriptor_size
# Time of the camera frame this instance was seen in.
builtin_interfaces/Time stamp
# Ground-truth instance id when known (simulator, evaluation only); -1 otherwise.
int32 instance_hint
# Appearance: colour histogram of the instance's pixels (mask, else box) in HSV, 12 x 4 x 4
# bins (hue-major), as pixel counts (dgn_ros/core/appearance.py). Empty when not computed.
float32[] appearance
# Surround: the same histogram of a ring around the box (one box size beyond each side), the
# instance's own pixels left out: its wall and neighbours. Empty when not computed.
float32[] surround
# Footprint: floor points of the instance's mask, one per 0.1 m lattice cell (the mean of its
# points in that cell), in the array's header frame, row-major (x0, y0, x1, y1, ...), metres
# (dgn_ros/core/footprint.py). The goal is approached and Done said by them. Empty for a box
# without a mask.
float32[] footprint
