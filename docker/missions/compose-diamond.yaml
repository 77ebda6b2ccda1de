# Paper scenario 1's diamond on a short flight, flown by the compose file's service against the
# SITL container (its vehicles at tcp:sitl:5760 + 10*i, ArduPilot's convention). The SITL container
# reads the same world from compose-world.json (tests/integration/service/test_docker.py checks
# that the two agree).
# The agents may run in containers of their own (compose.yaml's agents-a and agents-b, the run
# started with agents "external"): the channel crosses containers, so it is TLS with the secrets
# docker/make-secrets.sh makes, mounted at /secrets.
# The model is the built-in SITL's quadrotor (sitl/core/params.py), given as for any attached vehicle.
swarm: compose-diamond
vehicles:
- system_id: 1
  name: L
  role: leader
  initial_position_m: [0, 0, 0]
  connection: tcp:sitl:5760
- system_id: 2
  name: F1
  role: follower
  initial_position_m: [-3, 0, 0]
  connection: tcp:sitl:5770
- system_id: 3
  name: F2
  role: follower
  initial_position_m: [-1, -1, 0]
  connection: tcp:sitl:5780
- system_id: 4
  name: F3
  role: follower
  initial_position_m: [3, -4, 0]
  connection: tcp:sitl:5790
formations:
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
  goal_m: [0, 3, 3]
  climb_altitude_m: 3
  climb_speed_mps: 1.0
  cruise_speed_mps: 1.0
  acceptance_radius_m: 0.3
safety:
  min_separation_m: 1.0
  obstacle_margin_m: 1.0
  max_tilt_deg: 30
  max_thrust_fraction: 0.9
  geofence:
    min_m: [-20, -20, 0]
    max_m: [20, 30, 25]
timing: {physics_step_us: 2000, control_period_us: 20000, clock: lockstep, seed: 1,
  time_limit_s: 40}
outputs: {directory: /runs/compose-diamond, plots: true}
autopilot: {kind: builtin_sitl}
zenoh:
  listen: [tls/0.0.0.0:7447]
  secrets: /secrets/swarm.yaml
vehicle_model: {mass_kg: 0.26, max_thrust_n: 7.74}
