# A user's mission (issue 11, class 6): eight quadrotors line abreast, 3 m apart (21 m wide), fly
# east 100 m at 6 m past a block 30 m long and 6 m wide lying along their route.
# Before: the block's edges were all the planner measured, so the formation's inner wingmen
# flying inside the block, more than the clearance from its sides, looked clear; the second
# team's rejoin point (one transition past the "clear" stretch) fell inside the block, the split
# was never offered, and the 21 m line abreast squeezed through the south side in single file.
swarm: abreast-long-block
vehicles:
  - {system_id: 1, name: w0, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: w1, initial_position_m: [0, 3, 0]}
  - {system_id: 3, name: w2, initial_position_m: [0, -3, 0]}
  - {system_id: 4, name: w3, initial_position_m: [0, 6, 0]}
  - {system_id: 5, name: w4, initial_position_m: [0, -6, 0]}
  - {system_id: 6, name: w5, initial_position_m: [0, 9, 0]}
  - {system_id: 7, name: w6, initial_position_m: [0, -9, 0]}
  - {system_id: 8, name: w7, initial_position_m: [0, 12, 0]}
formations:
  abreast: {kind: abreast, spacing_m: 3}
  line: {kind: line, spacing_m: 3}
default_formation: abreast
topology: {kind: complete}
obstacles:
  - {kind: polygon, vertices_m: [[20, -3], [50, -3], [50, 3], [20, 3]]}
gains:
  formation: {lambda_per_s: 5.0, k_per_s: 6.0}
reference:
  goal_m: [100, 0, 6]
  climb_altitude_m: 6
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.5
safety:
  min_separation_m: 1.5
  obstacle_margin_m: 1.0
timing: {seed: 6, time_limit_s: 240}
outputs: {directory: runs/abreast-long-block, plots: false}
