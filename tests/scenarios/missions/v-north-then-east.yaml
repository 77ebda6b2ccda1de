# A V of five flying north, then east after a corner, with rotate_with_heading: the V must point
# where it flies (it used to keep pointing east, 12 m from its slots, while run said ok).
swarm: v-north
vehicles:
  - {system_id: 1, name: L, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: A, initial_position_m: [-2, -2, 0]}
  - {system_id: 3, name: B, initial_position_m: [2, -2, 0]}
  - {system_id: 4, name: C, initial_position_m: [-4, -4, 0]}
  - {system_id: 5, name: D, initial_position_m: [4, -4, 0]}
formations:
  v: {kind: v, spacing_m: 2.5}
rotate_with_heading: true
topology: {kind: complete}
reference:
  waypoints_m: [[0, 15, 5], [15, 15, 5]]
  climb_altitude_m: 5
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.3
safety: {min_separation_m: 1.0}
timing: {seed: 1, time_limit_s: 120}
outputs: {directory: runs/v-north-then-east, plots: false}
