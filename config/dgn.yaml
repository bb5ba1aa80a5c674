# DGN core parameters (dgn_ros/core/config.py documents every key and its range).
# Loaded by dgn_ros.core.config.load_config(); unknown keys, wrong types and out-of-range
# values are refused with an error naming the key.

ekg:                              # External Knowledge Graph (Sec. III-A.3, III-A.4)
  path: ekg.json                  # relative to this folder; built by dgn-build-ekg
  neighbour_radius_m: 1.5         # objects whose boxes are this close are related
  receptacle_weight: 1.0          # bonus when one object lies in the other
  smoothing: 0.01                 # pseudo-weight of every category pair (no zero, no NaN)
  exclude_types: [Floor]
  include_self_pairs: true
  update_rate: 0.3                # P <- rate * P_ikg + (1 - rate) * P_old
  online_update: true

ikg:                              # Internal Knowledge Graph (Sec. III-A.1, III-A.2)
  robot_size_m: 0.4               # S of Eq. 2 (F_ext counts neighbours within 2 S)
  position_gate_m: 1.0
  merge_radius_m: 0.35            # same category this close: same instance, keypoints aside
  fext_max_distance: 1.5          # metres, L2 of F_ext
  min_keypoint_matches: 8
  min_match_degree: 0.1
  max_keypoints_per_node: 128
  reachability_lambda: 0.6        # lambda of Eq. 3
  max_edge_length_m: 6.0
  max_obstacle_fraction: 0.5
  endpoint_clearance_m: 0.3
  edge_update_min_shift_m: 0.25

matching:
  ratio: 0.8                      # Lowe ratio of the mutual-nearest-neighbour matcher

grid:                             # 2-D occupancy grid from depth + pose
  resolution_m: 0.1
  obstacle_min_height_m: 0.1
  obstacle_max_height_m: 1.5
  max_range_m: 5.0
  pixel_stride: 4
  hit_log_odds: 0.85
  miss_log_odds: 0.4
  max_log_odds: 3.5
  initial_half_extent_m: 5.0
  grow_margin_m: 2.0

decision:                         # Sec. III-B
  rule: priority                  # priority (Eq. 5) | fallback (authors' chain)
  tau: 0.1
  goal_term_weight: 3.0           # weight of g_target in Eq. 5: unconfirmed goal-category instances first
  rejected_goal_radius_m: 1.5     # correlated objects this near a goal-category instance gone to and not confirmed: no Eq. 5 candidates; 0: off
  distance_preference: farther    # g_dis of Eq. 5: farther (the paper) | nearer
  goal_candidate_distance: nearer # ... for unconfirmed goal-category instances: nearer | same (as distance_preference)
  success_radius_m: 1.0
  goal_by_footprint: true         # ... measured to the floor points seen of the goal, one per 0.1 m cell, not to its centre (a node without them: the centre)
  goal_min_match_degree: 0.2
  goal_min_matches: 8
  goal_min_appearance: 0.3        # colour-histogram similarity (Bhattacharyya) for the goal; 0: off
  goal_min_appearance_ringed: 0.15  # ... or this, with a ring (surround, below) goal_ring_vouch_margin above its bar; 0: off
  goal_ring_vouch_margin: 0.3
  goal_min_surround: 0.6          # the same for the ring around it (tells copies of an asset apart); 0: off
  goal_min_surround_sole: 0.0     # ... or this for the one goal-category node while it is alone (a second withdraws it); 0: off (0.45 lost on holdout)
  goal_surround_min_coverage: 0.25  # goal_min_surround applies when the goal image holds this share of the goal's ring; 0: always
  goal_min_surround_clipped: 0.3  # ... else this bar (a fridge filling the goal image: its ring a strip at the edges); 0: no test
  goal_min_surround_placed: 0.4   # goal image depth: the surround bar for a look-alike whose place vouches for it; 0: off
  goal_placed_min_fit: 0.5        # ... its place fits the goal image's layout this well
  goal_placed_min_context: 0.8    # ... and this share of the goal image's other objects stand round it (when known)
  guess_reserve_steps: 80         # this few steps left: take the best unconfirmed goal candidate; 0: off
  goal_geometry_margin: 0.1       # goal image depth: a node whose place fits its layout this much worse than another's is not the goal; 0: off
  goal_geometry_min_fit: -1.5     # ... and one whose place fits it worse than this, even alone; -1.5: off
  goal_geometry_min_cells: 30     # ... when the goal image shows at least this many obstacle cells
  goal_geometry_max_goal_m: 1.0   # ... and a goal spanning at most this in it (not a bed split into nodes)
  goal_pursuit_margin: 0.05       # goal image depth: of several confirmed copies, the one being driven to keeps its place while this near the best fit (plus share); 0: none
  goal_min_context: 0.35          # goal image's other objects: a node with less than this share of them where the goal image shows them is not the goal; 0: off
  goal_context_min_objects: 3     # ... when the goal image shows at least this many
  goal_context_sigma_m: 0.5       # ... "where": within about this
  visit_radius_m: 1.0
  min_frontier_cells: 10          # smaller frontier clusters (under 1 m of boundary) are left to the coverage search
  coverage_radius_m: 1.5          # no frontier left: go where the robot has not been within this; 0: off
  coverage_final_radius_m: 0.75   # ... that done and no goal-category instance to guess: once more at this radius; 0: off
  frontier_distance: straight     # nearest frontier: straight (line) | driving (along free cells)
  frontier_prior_weight_m: 0.0    # metres nearer per unit of summed P(c|goal) of instances by a frontier; 0: off
  frontier_prior_radius_m: 2.0    # ... those within this of the frontier cell
  frontier_gain_weight_m: 0.25    # metres nearer per 100 unknown cells a view from the frontier would show; 0: off
  frontier_room_weight_m: 0.0     # metres nearer per unit of room affinity (log, when > 0: the goal's kind of room by the instances near the frontier); 0: off
  frontier_room_radius_m: 2.0     # ... those within this of the frontier cell
  random_seed: 0

planning:                         # Sec. III-C
  robot_radius_m: 0.2
  approach_radius_m: 0.8         # plan to a free cell this near an instance (the goal: a way 1 m shorter within success_radius_m wins)
  max_approach_radius_m: 2.0
  narrow_passage_radius_m: 0.1     # no frontier reachable: inflate by this instead until one is reached (a doorway narrowed shut); the goal's approach tries it too
  max_detour_ratio: 2.0             # a sub-target (not the goal) farther to drive than this x the line + 2 m: given up; 0: off
  candidate_detour_ratio: 2.0       # ... for an unconfirmed instance of the goal's category (marked visited, still guessable); 0: off
  clear_travelled_path: true        # cells the robot drove through are never blocked by the inflation (occupied ones are)
  unknown_is_blocked: false
  move_step_m: 0.25
  rotate_step_deg: 90.0
  allow_strafe: true
  max_actions: 400
  goal_hop_max_moves: 4             # a Done at the approach point beyond success_radius_m of the goal (its footprint, else its node): up to this many moves to 0.1 m inside it first (back if one bumps; last through the edges of the bump marks); 0: off
  hedge_hop_max_moves: 6            # a Done within success_radius_m of the goal: up to this many moves to 0.9 m of its look-alike copies near it too (once per goal); 0: off
  goal_stop_within_m: 0.9           # on the way to a confirmed goal with no copy near it: Done as soon as it is this near (its footprint); 0: drive the path to its end

navigator:                        # ablations (Table III), look-around scans
  use_ekg: true
  use_ikg: true
  use_prompts: true               # false: the EKG prompts nothing, Eq. 5 weighs the goal-category instances alone (the dgn-no-prompts ablation)
  scan_at_start: true             # a full circle on the spot before the first decision
  scan_at_frontier: false         # ... and on reaching each exploration target
  look_at_unknown_cells: 300      # on reaching one: turn to the side whose view holds the most unknown cells, if at least this many; 0: off
  keep_instance_target: true      # a path to an instance cut short: re-planned to the same instance, not decided again
  retry_given_up_beyond_m: 3.0    # a given-up exploration target is tried again once the robot is this far from where it gave up; 0: never
  look_before_done: true          # a full circle at the goal before its first Done, when the place test can run (copies seen)
