# Paper scenario 1 (Choutri et al. 2019, Section 6.A): one leader and three followers in a
# diamond track a climb-then-fly path. The paper reports formation errors reaching zero in 13 s.
#
# Frames and units: ENU metres in the mission frame (x east, y north, z up); angles in degrees,
# the paper's convention (yaw 0 faces east, counter-clockwise). `swarm-gcs schema` prints the
# full schema; every field left out here takes the default documented there.
#
# Departures from the paper, and why:
# - The paper gives no speeds: the leader climbs vertically at 1 m/s to 10 m, then flies level to
#   (0, 10, 10) at 0.5 m/s, so the flight lasts about 30 s and the 20-25 s gust of scenario 2
#   meets the swarm in cruise. (The GCS engineer tunes these.)
# - The paper's "centralized L-F" gives every follower the leader's state; here every vehicle
#   hears every other (complete topology), which includes that, and the leader uses the leader
#   form of Eq. 8 ("leaders can be affected by followers").
# - Gains are the schema's defaults (the paper prints none); the control engineer tunes them.

swarm: paper-s1-diamond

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

outputs: {directory: runs/paper-s1-diamond, plots: true}
