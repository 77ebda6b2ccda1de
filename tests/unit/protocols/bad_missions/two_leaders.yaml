# expect: vehicles[3].role: F3 is a second leader (the first is L)
swarm: test
vehicles:
  - {system_id: 1, name: L, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: F1, initial_position_m: [-3, 0, 0]}
  - {system_id: 3, name: F2, initial_position_m: [-1, -1, 0]}
  - {system_id: 4, name: F3, role: leader, initial_position_m: [3, -4, 0]}
formations:
  diamond:
    kind: custom
    offsets_m: {L: [0, 0, 0], F1: [-2, -2, 0], F2: [0, -4, 0], F3: [2, -2, 0]}
reference: {goal_m: [0, 10, 10], climb_altitude_m: 10}
