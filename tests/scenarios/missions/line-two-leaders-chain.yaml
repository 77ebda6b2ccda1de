# Eight vehicles abreast on a chain, a leader at each end: the first leader (A1, west end) is the
# swarm leader and flies the reference; A8 (east end) is a co-leader, pinned to its own slot, so
# no follower is more than three hops from a vehicle that knows the reference (seven with A1 alone).
# The swarm climbs, turns its route north-east and lands at the goal (docs/DESIGN.md, "Several
# leaders").
swarm: line-two-leaders
vehicles:
  - {system_id: 1, name: A1, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: A2, initial_position_m: [2, 0, 0]}
  - {system_id: 3, name: A3, initial_position_m: [4, 0, 0]}
  - {system_id: 4, name: A4, initial_position_m: [6, 0, 0]}
  - {system_id: 5, name: A5, initial_position_m: [8, 0, 0]}
  - {system_id: 6, name: A6, initial_position_m: [10, 0, 0]}
  - {system_id: 7, name: A7, initial_position_m: [12, 0, 0]}
  - {system_id: 8, name: A8, role: leader, initial_position_m: [14, 0, 0]}
formations:
  abreast:
    kind: custom
    offsets_m: {A1: [0, 0, 0], A2: [2, 0, 0], A3: [4, 0, 0], A4: [6, 0, 0], A5: [8, 0, 0],
                A6: [10, 0, 0], A7: [12, 0, 0], A8: [14, 0, 0]}
topology:
  kind: edges
  edges: [[A1, A2], [A2, A3], [A3, A4], [A4, A5], [A5, A6], [A6, A7], [A7, A8]]
reference:
  waypoints_m: [[0, 8, 5], [6, 14, 5]]
  climb_altitude_m: 5
  climb_speed_mps: 1.0
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.2
safety: {min_separation_m: 1.0}
timing: {clock: lockstep, seed: 1, time_limit_s: 90}
outputs: {directory: runs/line-two-leaders-chain, plots: false}
