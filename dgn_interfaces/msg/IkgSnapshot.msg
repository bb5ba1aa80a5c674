# The whole Internal Knowledge Graph at one instant.
#
# header.frame_id: frame of node positions (normally `map`).
std_msgs/Header header
# Increases by one with every change of the graph.
uint64 revision
string[] f_ext_categories
IkgNode[] nodes
IkgEdge[] edges
