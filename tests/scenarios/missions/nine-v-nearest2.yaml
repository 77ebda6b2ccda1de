# Nine vehicles in a V, each hearing only its two nearest slots (nearest_k, k = 2): a sparse graph
# in which the leader is the only link between the two arms. The resilience tests silence the
# leader mid-cruise: its successor (V2, one hop, the lower id of the two) must take over, and the
# repair must link the other arm back (docs/RESILIENCE.md).
swarm: nine-v-nearest2
vehicles:
  - {system_id: 1, name: V1, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: V2, initial_position_m: [-2, 2, 0]}
  - {system_id: 3, name: V3, initial_position_m: [-2, -2, 0]}
  - {system_id: 4, name: V4, initial_position_m: [-4, 4, 0]}
  - {system_id: 5, name: V5, initial_position_m: [-4, -4, 0]}
  - {system_id: 6, name: V6, initial_position_m: [-6, 6, 0]}
  - {system_id: 7, name: V7, initial_position_m: [-6, -6, 0]}
  - {system_id: 8, name: V8, initial_position_m: [-8, 8, 0]}
  - {system_id: 9, name: V9, initial_position_m: [-8, -8, 0]}
formations:
  v: {kind: v, spacing_m: 2}
topology: {kind: nearest_k, k: 2}
reference:
  goal_m: [10, 0, 5]
  climb_altitude_m: 5
  climb_speed_mps: 1.0
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.2
timing: {clock: lockstep, seed: 1, time_limit_s: 60}
outputs: {directory: runs/nine-v-nearest2, plots: false}
