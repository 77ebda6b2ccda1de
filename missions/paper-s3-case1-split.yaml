# Paper scenario 3, case 1 (Section 6.C.1): a diamond of four with 10 m separation meets one
# circular obstacle (R = 10 m at (50, 50)) on its way from around (50, 75) to (50, 15). The
# paper's swarm splits into two teams of two, each with its own leader, which pass on either
# side and re-form the diamond after the obstacle.
#
# The geometry is the paper's: the 20 m wide diamond cannot pass the 20 m wide circle on one
# side without leaving its path, which is what makes the split the cheaper candidate.
#
# Common departures from the paper, and why:
# - The paper's scenario 3 is planar ("the altitude is maintained constant"); here the vehicles
#   start on the ground at the paper's (x, y), climb vertically to 5 m, and fly at 5 m.
# - Speeds are not in the paper: 1 m/s cruise, 1 m/s climb (the planner engineer tunes them).
# - Obstacles are unbounded in height (the paper's 2-D obstacles) and inflated by a 1 m margin.

swarm: paper-s3-case1-split

vehicles:
  - {system_id: 1, name: F1, role: leader, initial_position_m: [50, 65, 0]}
  - {system_id: 2, name: F2, role: follower, initial_position_m: [60, 75, 0]}
  - {system_id: 3, name: F3, role: follower, initial_position_m: [50, 85, 0]}
  - {system_id: 4, name: F4, role: follower, initial_position_m: [40, 75, 0]}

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
  - {kind: circle, center_m: [50, 50], radius_m: 10}

# Stiffer formation gains than the defaults (lambda 2.5 /s, k 3 /s): a switch moves every slot
# 10-14 m along the eased 5 s transition the planner scheduled, and with these gains every
# vehicle tracks its moving slot closely enough to be within 0.1 m of the new formation within
# the paper's 5 s (4.7 s measured for diamond -> line in case 2; 5.4 s with lambda 4, k 5 and
# 6.0 s with the defaults).
gains:
  formation: {lambda_per_s: 5.0, k_per_s: 6.0}

reference:
  goal_m: [50, 15, 5]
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

outputs: {directory: runs/paper-s3-case1-split, plots: true}
