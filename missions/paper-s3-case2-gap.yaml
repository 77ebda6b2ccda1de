# Paper scenario 3, case 2 (Section 6.C.2): two circular obstacles (R = 10 m) leave a 6 m gap
# that the 20 m wide diamond cannot pass: the swarm switches to a line (single file) through the
# gap, then back to the diamond. The paper reports diamond -> line in 5 s and back in about 10 s.
#
# Departure: the paper prints the centres as (60, 63) and (60, 37). Those circles are stacked
# north-south along x = 60, so their 6 m gap (y from 47 to 53) faces east-west, across the
# swarm's southward path, and a leader at x = 50 only grazes both. Swapping x and y, the least
# change that keeps the paper's numbers, gives centres (37, 60) and (63, 60): the 6 m gap
# (x from 47 to 53 at y = 60) lies on the leader's straight path, as the paper's Fig. 14 shows.
# With the 1 m margin the passable corridor is 4 m wide.
#
# Common departures from the paper, and why:
# - The paper's scenario 3 is planar ("the altitude is maintained constant"); here the vehicles
#   start on the ground at the paper's (x, y), climb vertically to 5 m, and fly at 5 m.
# - Speeds are not in the paper: 1 m/s cruise, 1 m/s climb (the planner engineer tunes them).
# - Obstacles are unbounded in height (the paper's 2-D obstacles) and inflated by a 1 m margin.

swarm: paper-s3-case2-gap

vehicles:
  - {system_id: 1, name: F1, role: leader, initial_position_m: [50, 75, 0]}
  - {system_id: 2, name: F2, role: follower, initial_position_m: [60, 85, 0]}
  - {system_id: 3, name: F3, role: follower, initial_position_m: [50, 95, 0]}
  - {system_id: 4, name: F4, role: follower, initial_position_m: [40, 85, 0]}

formations:
  # The paper's diamond with its 10 m separation, pointing south (heading -90 deg), the way the
  # swarm flies: offsets F2 (10, 10), F3 (0, 20), F4 (-10, 10), as the paper's start positions.
  diamond: {kind: diamond, spacing_m: 10, heading_deg: -90, slots: [F1, F2, F4, F3]}
  # Single file behind the leader, 10 m apart: the paper's "linear" formation for gaps.
  line: {kind: line, spacing_m: 10, heading_deg: -90, slots: [F1, F2, F3, F4]}
default_formation: diamond
rotate_with_heading: false

topology: {kind: complete}

obstacles:
  - {kind: circle, center_m: [37, 60], radius_m: 10}
  - {kind: circle, center_m: [63, 60], radius_m: 10}

# Stiffer formation gains than the defaults (lambda 2.5 /s, k 3 /s): a switch moves every slot
# 10-14 m along the eased 5 s transition the planner scheduled, and with these gains every
# vehicle tracks its moving slot closely enough to be within 0.1 m of the new formation within
# the paper's 5 s (4.7 s measured for diamond -> line in case 2; 5.4 s with lambda 4, k 5 and
# 6.0 s with the defaults).
gains:
  formation: {lambda_per_s: 5.0, k_per_s: 6.0}

reference:
  goal_m: [50, 30, 5]
  climb_altitude_m: 5
  climb_speed_mps: 1.0
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.5

safety:
  min_separation_m: 2.0
  obstacle_margin_m: 1.0
  max_tilt_deg: 30
  max_thrust_fraction: 0.9
  geofence: {min_m: [0, 0, 0], max_m: [100, 110, 20]}

planner:
  detection_range_m: 15
  look_ahead_m: 10
  cost: path_length

timing:
  physics_step_us: 2000
  control_period_us: 20000
  clock: lockstep
  seed: 3
  time_limit_s: 240

outputs: {directory: runs/paper-s3-case2-gap, plots: true}
