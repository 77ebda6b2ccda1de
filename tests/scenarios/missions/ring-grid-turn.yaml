# A user's mission (issue 11, classes 5 and the corner flicker): six quadrotors in a 2 x 3 grid on
# a ring topology fly east 20 m, turn north for 25 m at 6 m, and pass a triangular block in the
# second leg, with a 1 m margin and 1.5 m of separation.
# Before: the obstacle came within detection range across the corner, so the planner switched
# grid -> line at 2 m, back to grid at 7 m (one transition later: its look-ahead along the path
# was clear) and split at 12 m; the transitions were clocked by time while the leader slowed at
# the corner, so the split was flown through geometry the planner never checked: planned 1.75 m
# of separation, flown 0.46 m (c and f), and the 5 s line epoch "never converged".
swarm: ring-grid-turn
vehicles:
  - {system_id: 1, name: a, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: b, initial_position_m: [0, -2.5, 0]}
  - {system_id: 3, name: c, initial_position_m: [0, -5, 0]}
  - {system_id: 4, name: d, initial_position_m: [-2.5, 0, 0]}
  - {system_id: 5, name: e, initial_position_m: [-2.5, -2.5, 0]}
  - {system_id: 6, name: f, initial_position_m: [-2.5, -5, 0]}
formations:
  grid: {kind: grid, spacing_m: 2.5, columns: 3}
  line: {kind: line, spacing_m: 2.5}
default_formation: grid
topology: {kind: ring}
obstacles:
  - {kind: polygon, vertices_m: [[14.5, 8], [17.5, 8], [16, 11]]}
reference:
  waypoints_m: [[20, 0, 6], [20, 25, 6]]
  climb_altitude_m: 6
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.5
safety:
  min_separation_m: 1.5
  obstacle_margin_m: 1.0
timing: {seed: 2, time_limit_s: 150}
outputs: {directory: runs/ring-grid-turn, plots: false}
