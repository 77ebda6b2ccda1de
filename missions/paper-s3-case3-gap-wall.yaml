# Paper scenario 3, case 3 (Section 6.C.3): case 2 plus a wall at y = 35 from x = 40. The
# swarm passes the gap in a line as in case 2, keeps the line past the wall, then switches back
# to the diamond near (50, 30).
#
# Departures, and why:
# - The circles are those of paper-s3-case2-gap.yaml (printed x and y swapped; see there).
# - The goal moves from (50, 30) to (50, 10). With the paper's goal the diamond's trailing slots
#   (60, 40), (50, 50), (40, 40) would end on the far side of the wall from their leader at
#   (50, 30). From (50, 10) the whole diamond is south of the wall, 5 m clear of it, and the
#   paper's account stays true: the swarm keeps its line past the wall and returns to the
#   diamond from about (50, 30) on.
# - The wall is 0.2 m thick (the paper's is a line).
# - The wall ends at (48, 35), not (60, 35) (planner engineer's change). The printed wall crosses
#   the leader's straight line x = 50, so the single file would have to bend round one of its
#   ends; a file of 30 m cannot clear that corner before the leader stops at the goal, and the
#   planner then (rightly) splits the swarm instead. Ending the wall 2 m short of x = 50 keeps
#   the paper's account: the leader passes the wall, which blocks the diamond's west slot, so the
#   swarm keeps its line past the wall and re-forms the diamond with the leader near (50, 23).
#
# Common departures from the paper, and why:
# - The paper's scenario 3 is planar ("the altitude is maintained constant"); here the vehicles
#   start on the ground at the paper's (x, y), climb vertically to 5 m, and fly at 5 m.
# - Speeds are not in the paper: 1 m/s cruise, 1 m/s climb (the planner engineer tunes them).
# - Obstacles are unbounded in height (the paper's 2-D obstacles) and inflated by a 1 m margin.

swarm: paper-s3-case3-gap-wall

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
  - {kind: segment, start_m: [40, 35], end_m: [48, 35], thickness_m: 0.2}

# Stiffer formation gains than the defaults (lambda 2.5 /s, k 3 /s): a switch moves every slot
# 10-14 m along the eased 5 s transition the planner scheduled, and with these gains every
# vehicle tracks its moving slot closely enough to be within 0.1 m of the new formation within
# the paper's 5 s (4.7 s measured for diamond -> line in case 2; 5.4 s with lambda 4, k 5 and
# 6.0 s with the defaults).
gains:
  formation: {lambda_per_s: 5.0, k_per_s: 6.0}

reference:
  goal_m: [50, 10, 5]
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

outputs: {directory: runs/paper-s3-case3-gap-wall, plots: true}
