# Paper scenario 2 (Section 6.B): scenario 1 with a wind gust on x, y and z from 20 s to 25 s,
# wind speed within +-1 m/s (the paper's Fig. 10). The paper reports errors back to zero 1 s
# after the gust.
#
# Departures from the paper, and why: those of paper-s1-diamond.yaml (speeds chosen so that the
# gust meets the swarm in cruise, complete topology, default gains), and the gust's shape: the
# paper plots, but does not define, its profile; here x swings +1 then -1 m/s, y -1 then +1 m/s
# and z +0.5 then -0.5 m/s, as two half-sines of 2.5 s each, smooth at both ends. The gust
# is the same for every vehicle, so it barely changes their relative positions:
# paper-s2-turbulence.yaml adds turbulence that differs per vehicle.

swarm: paper-s2-wind

vehicles:
  - {system_id: 1, name: L, role: leader, initial_position_m: [0, 0, 0]}
  - {system_id: 2, name: F1, role: follower, initial_position_m: [-3, 0, 0]}
  - {system_id: 3, name: F2, role: follower, initial_position_m: [-1, -1, 0]}
  - {system_id: 4, name: F3, role: follower, initial_position_m: [3, -4, 0]}

formations:
  # The paper's offsets, in the mission frame (rotate_with_heading is off): the diamond points
  # north, the way the leader flies. The same offsets come from
  # {kind: diamond, spacing_m: 2, heading_deg: 90, slots: [L, F1, F3, F2]}.
  diamond:
    kind: custom
    offsets_m:
      L: [0, 0, 0]
      F1: [-2, -2, 0]
      F2: [0, -4, 0]
      F3: [2, -2, 0]
default_formation: diamond
rotate_with_heading: false

topology: {kind: complete}

reference:
  goal_m: [0, 10, 10]
  climb_altitude_m: 10
  climb_speed_mps: 1.0
  cruise_speed_mps: 0.5
  acceptance_radius_m: 0.2

wind:
  gusts:
    - {start_s: 20.0, end_s: 22.5, peak_mps: [1.0, -1.0, 0.5], shape: half_sine}
    - {start_s: 22.5, end_s: 25.0, peak_mps: [-1.0, 1.0, -0.5], shape: half_sine}

safety:
  min_separation_m: 1.0
  obstacle_margin_m: 1.0
  max_tilt_deg: 30
  max_thrust_fraction: 0.9
  geofence: {min_m: [-20, -20, 0], max_m: [20, 30, 25]}

timing:
  physics_step_us: 2000
  control_period_us: 20000
  clock: lockstep
  seed: 1
  time_limit_s: 60

outputs: {directory: runs/paper-s2-wind, plots: true}
