# A reachability edge of the Internal Knowledge Graph (Eq. 3).
#
# weight = (1 - lambda) * path_length + lambda * obstacle_ratio.
uint32 source
uint32 target
# w_ij of Eq. 3 (metres-weighted, dimensionless mixture as defined there).
float32 weight
# d(v_i, v_j): length of the scanned path between the two instances, metres.
float32 path_length
# o(v_i, v_j): obstacle cells on the path divided by the path length, 1/metres.
float32 obstacle_ratio
