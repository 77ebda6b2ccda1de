# A user's mission: four vehicles in a line abreast 0.77 m apart, no obstacles, but a 1.5 m
# minimum separation. The slots themselves break the separation on every step the formation is
# held (issue 11, class 8: it flew at 0.77 m against 1.5 m and `check` said ok), so `check`
# must refuse it before take-off, naming the formation and the vehicles.
swarm: tight-line
vehicles:
  - {system_id: 1, name: A, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: B, initial_position_m: [0, 2, 0]}
  - {system_id: 3, name: C, initial_position_m: [0, 4, 0]}
  - {system_id: 4, name: D, initial_position_m: [0, 6, 0]}
formations:
  abreast: {kind: abreast, spacing_m: 0.77}
reference:
  goal_m: [20, 0, 5]
  climb_altitude_m: 5
safety:
  min_separation_m: 1.5
