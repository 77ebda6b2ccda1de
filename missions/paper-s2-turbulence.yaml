# Paper scenario 2, variant with turbulence that differs per vehicle (issue 4): the gust of
# paper-s2-wind.yaml plus seeded Dryden turbulence (MIL-F-8785C spectra), an independent
# realisation for each vehicle, so that the wind moves the vehicles relative to each other.
# Not in the paper: it has one gust for the whole swarm, which a formation barely notices.
#
# Departures from the paper otherwise: those of paper-s2-wind.yaml. The intensities (sigma
# 0.3 m/s horizontal, 0.15 m/s vertical) are light turbulence at low altitude; the seed is
# timing.seed, so a run replays exactly.

swarm: paper-s2-turbulence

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
  # Dryden turbulence, an independent realisation per vehicle (seeded from timing.seed).
  turbulence:
    model: dryden
    intensity_mps: [0.3, 0.3, 0.15]
    length_scale_m: [200, 200, 50]
    reference_speed_mps: 5.0
    per_vehicle: true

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

outputs: {directory: runs/paper-s2-turbulence, plots: true}
