# yaml-language-server: $schema=./mission.schema.json
# ArduPlane at field scale: 4 groups of 9 (36 aircraft) fly the paper's formation at 22 m/s with 60 m
# slot spacing, in real time at 10 Hz, past one exclusion fence (a circle of 40 m radius). Everything
# below is written at the paper's scale and multiplied by `scale:` (docs/scale.md has every factor);
# `scale.pinned` then sets the values that come from ArduPlane, in SI units, unscaled.
#
#   ./fw run missions/arduplane-field.yaml            # simulated ArduPlanes (arduplane profile), dashboard
#   fwswarm gcs missions/arduplane-field.yaml --vehicles tcp:127.0.0.1:5760 ...   # ArduPlane SITL (docs/scale.md)
name: arduplane-field
description: 36 ArduPlanes / 4 groups at 22 m/s, 60 m spacing, real time, one exclusion fence (docs/scale.md)
seed: 1
method: ltm
structure: {a: 2, b: 4, block_size: [3, 3], spacing: [1.5, 1.5]}   # x 40: 60 m; 660 m x 300 m
reference: {start_centre: [0.0, 0.0], velocity: [0.24, 0.32]}      # x 55: |p^r| = 22 m/s = AIRSPEED_CRUISE
areas: {A: [-15, 15, -10, 10], B: [85, 115, 115, 150]}             # x 40; B holds the formation at t = 300 s
obstacles:
  # on the corridor between the groups' blocks (the reserved ones of the checkerboard), reached at 60-95 s
  circles: [{centre: [23.5, 37.375], radius: 1.0}]
time: {command: setpoint, log_every: 2}
mavlink:
  adapter: auto       # AUTOPILOT_VERSION picks the ArduPlane adapter (GUIDED_CHANGE_HEADING / _SPEED)
  profile: arduplane  # what `fwswarm run` simulates; ignored against real vehicles
  clock: realtime     # real autopilots run in real time (`--clock lockstep` for fast simulated runs)
  # what separate ArduPlane SITL instances need (docs/scale.md; `--profile arduplane-sitl` emulates them):
  position: global    # GLOBAL_POSITION_INT on the mission's origin (each SITL's local frame is its own home)
  traffic: relay      # the ground station relays ADSB_VEHICLE to the controllers (SITLs do not hear each other)
  timing: arrival     # real time: the station's and controllers' own frame clocks (each SITL has its own boot clock)
scale:
  length: 40          # 1.5 m -> 60 m spacing, collision distance 0.4 m -> 16 m
  speed: 55           # 0.4 m/s -> 22 m/s; times x 40 / 55
  pinned:
    # ArduPlane's GUIDED at 10 Hz (the rate of ../shared/data/arduplane-guided) whatever the scale;
    # tau_v: the speed setpoint v + n_v tau_v asks for n_v from an autopilot whose airspeed lags ~2.5 s
    time: {dt: 0.1, control_period: 0.1, t_end: 300.0, tau_v: 2.5}
    initial: {speed: [20.0, 24.0]}
    # params.json: AIRSPEED_MIN 10, AIRSPEED_MAX 30, ROLL_LIMIT_DEG 65. Turn: ArduPlane flies 57-74 % of
    # g tan(bank) / v; w_max 0.22 rad/s is 0.65 g tan(37 deg) / 22 m/s (R = 100 m at cruise), well inside
    # the 65 deg limit; a_v_max: the measured airspeed slew 0.45-0.53 m/s^2.
    airframe: {v_min: 10.0, v_max: 30.0, r_min: 100.0, w_max: 0.22, n_max_g: 1.0, a_v_max: 0.5}
    # The paper's law at L / V = 0.73 s per time unit is far faster than ArduPlane's seconds of lag (it
    # diverged, docs/scale.md "Tuning"): the in-group terms run on a 40 s time unit (potential 1/1600 s^-2,
    # consensus <= 6 edges x 1/40 s), the aircraft barrier keeps the strength of a 5 s unit (64 = 40^2/5^2),
    # slot tracking at 0.09 rad/s (slot_gain) with c4 = 0.2/s damping, the linear pull out to 200 m, and a
    # 7.5 s look-ahead (165 m at cruise: ArduPlane needs seconds to turn away). A group-mate joins the obstacle
    # set when its look-ahead point comes within 30 m (mate_radius; 48 m = r_o at this scale before): real
    # ArduPlanes' speeds wander by 1-3 m/s, which over 7.5 s brought mates 60 m apart "within 48 m" hundreds of
    # times a minute, and the barrier's pushes at gain 64 kept the formation weaving (docs/scale.md).
    law: {unit_time: 40.0, aircraft_gain: 64.0, c4: 0.2, slot_gain: 0.008, slot_gain_radius: 200.0, k_app: 1.0,
          u_r_max: 0.8, lookahead_tau: 7.5, mate_radius: 30.0}
    planner: {offset_rate: 2.4}
