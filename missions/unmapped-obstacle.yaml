# An obstacle the map does not have: the diamond of scenario 1 flies a 24 m leg north and meets a
# pole of 1.5 m radius that is in the world (the SITL has it) but not in `obstacles`, so the
# pre-flight plan is the straight line. The leader detects it 6 m ahead (detection_range_m), the
# swarm holds together for hold_s, re-plans from where it holds with the pole on the map, passes
# it in single file and re-forms the diamond before the goal. Move the pole onto the goal (or
# anywhere no plan can pass) and the swarm lands where it holds instead; the run then fails,
# saying what it saw and why there was no plan.
#
# Not from the paper (its obstacles are all known in advance). Gains as scenario 3's: a switch
# moves slots several metres along an eased 5 s transition and the default gains lag it.

swarm: unmapped-obstacle

vehicles:
  - {system_id: 1, name: L, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: F1, role: follower, initial_position_m: [-3, 0, 0]}
  - {system_id: 3, name: F2, role: follower, initial_position_m: [-1, -1, 0]}
  - {system_id: 4, name: F3, role: follower, initial_position_m: [3, -4, 0]}

formations:
  diamond:
    kind: custom
    offsets_m:
      L: [0, 0, 0]
      F1: [-2, -2, 0]
      F2: [0, -4, 0]
      F3: [2, -2, 0]

topology: {kind: complete}

reference:
  goal_m: [0, 24, 10]
  climb_altitude_m: 10
  climb_speed_mps: 1.0
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.2

unmapped_obstacles:
  - {kind: circle, center_m: [0, 12], radius_m: 1.5}

planner: {detection_range_m: 6}

gains:
  formation: {lambda_per_s: 5.0, k_per_s: 6.0}

safety:
  min_separation_m: 1.0
  obstacle_margin_m: 1.0
  hold_s: 3.0
  geofence: {min_m: [-20, -20, 0], max_m: [20, 40, 25]}

timing:
  clock: lockstep
  seed: 1
  time_limit_s: 120

outputs: {directory: runs/unmapped-obstacle, plots: true}
