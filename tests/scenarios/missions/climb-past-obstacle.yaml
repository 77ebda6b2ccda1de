# A user's mission: a diamond of four climbs to 6 m, flies east past a circular obstacle and
# climbs on to 14 m at the goal, through a waypoint. With an obstacle plan the waypoint altitudes
# were dropped (issue 11, class 7): the swarm flew the whole route at 6 m and missed the goal by
# 8 m while `check` said ok. The plan's legs must keep the waypoints' altitudes.
swarm: climb-past-obstacle
vehicles:
  - {system_id: 1, name: L, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: R, initial_position_m: [-3, -3, 0]}
  - {system_id: 3, name: T, initial_position_m: [-6, 0, 0]}
  - {system_id: 4, name: Q, initial_position_m: [-3, 3, 0]}
formations:
  diamond: {kind: diamond, spacing_m: 4}
obstacles:
  - {kind: circle, center_m: [22, 7], radius_m: 3}
reference:
  waypoints_m: [[15, 0, 6], [35, 0, 14]]
  climb_altitude_m: 6
  cruise_speed_mps: 1.5
  acceptance_radius_m: 0.5
safety:
  min_separation_m: 1.5
  obstacle_margin_m: 1.0
timing:
  time_limit_s: 120
