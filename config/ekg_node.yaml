# ekg_node parameters (dgn_ros/nodes/ekg_node.py declares each with its range).
/**/ekg_node:
  ros__parameters:
    ekg_file: ""                    # empty: the shipped config/ekg.json
    default_min_probability: 0.0
    online_update: true             # serve ekg/update_from_ikg from the latest dgn/ikg
    update_rate: 0.3                # config/dgn.yaml ekg.update_rate
    neighbour_radius_m: 1.5         # config/dgn.yaml ekg.neighbour_radius_m
    smoothing: 0.01                 # config/dgn.yaml ekg.smoothing
    save_file: ""                   # updated EKG persisted here (and loaded at start if present)
