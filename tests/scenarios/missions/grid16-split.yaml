# A user's mission (issue 11, class 5): sixteen quadrotors in a 4 x 4 grid, 3 m apart, fly east
# 60 m at 6 m and split into two teams of eight round a circular obstacle in their way, with a
# 1 m margin and 1.5 m of separation. Before: each team flew as a chain (each vehicle listening
# to the one ahead), the lags added up along it (0.5-1.1 m at the tail) and the separation
# reached 0.89 m against 1.5 m in a split like this one.
swarm: grid16-split
vehicles:
  - {system_id: 1, name: q00, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: q01, initial_position_m: [0, -3, 0]}
  - {system_id: 3, name: q02, initial_position_m: [0, -6, 0]}
  - {system_id: 4, name: q03, initial_position_m: [0, -9, 0]}
  - {system_id: 5, name: q04, initial_position_m: [-3, 0, 0]}
  - {system_id: 6, name: q05, initial_position_m: [-3, -3, 0]}
  - {system_id: 7, name: q06, initial_position_m: [-3, -6, 0]}
  - {system_id: 8, name: q07, initial_position_m: [-3, -9, 0]}
  - {system_id: 9, name: q08, initial_position_m: [-6, 0, 0]}
  - {system_id: 10, name: q09, initial_position_m: [-6, -3, 0]}
  - {system_id: 11, name: q10, initial_position_m: [-6, -6, 0]}
  - {system_id: 12, name: q11, initial_position_m: [-6, -9, 0]}
  - {system_id: 13, name: q12, initial_position_m: [-9, 0, 0]}
  - {system_id: 14, name: q13, initial_position_m: [-9, -3, 0]}
  - {system_id: 15, name: q14, initial_position_m: [-9, -6, 0]}
  - {system_id: 16, name: q15, initial_position_m: [-9, -9, 0]}
formations:
  grid: {kind: grid, spacing_m: 3, columns: 4}
  line: {kind: line, spacing_m: 3}
default_formation: grid
topology: {kind: complete}
obstacles:
  - {kind: circle, center_m: [30, -4.5], radius_m: 4}
gains:
  formation: {lambda_per_s: 5.0, k_per_s: 6.0}
reference:
  goal_m: [60, 0, 6]
  climb_altitude_m: 6
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.5
safety:
  min_separation_m: 1.5
  obstacle_margin_m: 1.0
timing: {seed: 5, time_limit_s: 200}
outputs: {directory: runs/grid16-split, plots: false}
