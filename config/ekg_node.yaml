# ekg_node parameters (dgn_ros/nodes/ekg_node.py declares each with its range).
/**/ekg_node:
  ros__parameters:
    ekg_file: ""                    # empty: the shipped config/ekg.json
    default_min_probability: 0.0
