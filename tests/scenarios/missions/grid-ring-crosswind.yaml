# A 3x3 grid on a ring topology flying three 90-degree corners in a steady 3 m/s crosswind
# (issue 11, classes 4 and 9). The ring grew an antisymmetric +-0.4-0.7 m oscillation from the
# last corner on that never decayed (the relay of corrections, see gcs/core/stability.py); in the
# wind the leader flew 0.2 m downwind all flight (no integral action). Both must be gone.
swarm: grid-ring-crosswind
vehicles:
  - {system_id: 1, name: V0, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: V1, initial_position_m: [0, -2.5, 0]}
  - {system_id: 3, name: V2, initial_position_m: [0, -5, 0]}
  - {system_id: 4, name: V3, initial_position_m: [-2.5, 0, 0]}
  - {system_id: 5, name: V4, initial_position_m: [-2.5, -2.5, 0]}
  - {system_id: 6, name: V5, initial_position_m: [-2.5, -5, 0]}
  - {system_id: 7, name: V6, initial_position_m: [-5, 0, 0]}
  - {system_id: 8, name: V7, initial_position_m: [-5, -2.5, 0]}
  - {system_id: 9, name: V8, initial_position_m: [-5, -5, 0]}
formations:
  grid: {kind: grid, spacing_m: 2.5, columns: 3}
rotate_with_heading: false
topology: {kind: ring}
reference:
  waypoints_m: [[0, 15, 5], [15, 15, 5], [15, 0, 5]]
  climb_altitude_m: 5
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.3
wind: {constant_mps: [0.0, 3.0, 0.0]}
safety: {min_separation_m: 1.0}
timing: {seed: 1, time_limit_s: 150}
outputs: {plots: false}
