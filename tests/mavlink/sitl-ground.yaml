# yaml-language-server: $schema=../../missions/mission.schema.json
# A reduced arduplane-field (2 groups of 9 at ArduPlane's scale, real time, no fence) that starts on the ground, as
# ArduPlane SITL instances do: the controllers arm every aircraft, take off in TAKEOFF mode to TKOFF_ALT, switch to
# GUIDED, and the formation flight (t = 0) starts when all 18 are up (tests/mavlink/test_ground_start.py).
name: sitl-ground
description: 18 ArduPlanes / 2 groups taking off from the ground, then 22 m/s, 60 m spacing, real time
seed: 1
method: ltm
structure: {a: 2, b: 2, block_size: [3, 3]}
reference: {start_centre: [0.0, 0.0], velocity: [0.24, 0.32]}
areas: {A: [-15, 15, -10, 10], B: [85, 115, 115, 150]}
obstacles: {circles: []}
time: {command: setpoint, log_every: 2}
mavlink:
  adapter: auto
  profile: arduplane-sitl
  clock: realtime
  position: global
  traffic: relay
  timing: arrival
  start: ground       # on the ground, disarmed, MANUAL: arm, TAKEOFF to TKOFF_ALT, GUIDED (docs/protocol.md)
scale:
  length: 40
  speed: 55
  pinned:
    time: {dt: 0.1, control_period: 0.1, t_end: 30.0, tau_v: 2.5}
    initial: {speed: [20.0, 24.0]}
    airframe: {v_min: 10.0, v_max: 30.0, r_min: 100.0, w_max: 0.22, n_max_g: 1.0, a_v_max: 0.5}
    law: {unit_time: 40.0, aircraft_gain: 64.0, c4: 0.2, slot_gain: 0.008, slot_gain_radius: 200.0, k_app: 1.0,
          u_r_max: 0.8, lookahead_tau: 7.5, mate_radius: 30.0}
    planner: {offset_rate: 2.4}
