# expect: faults[0].vehicle: 'F9' is not a vehicle of the mission
swarm: test
vehicles:
  - {system_id: 1, name: L, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: F1, initial_position_m: [-3, 0, 0]}
formations:
  pair:
    kind: custom
    offsets_m: {L: [0, 0, 0], F1: [-2, -2, 0]}
reference: {goal_m: [0, 10, 10], climb_altitude_m: 10}
faults:
  - {vehicle: F9, silent_at_s: 12}
