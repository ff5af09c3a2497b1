# draft
name: arduplane-field
seed: 1
method: ltm
structure: {a: 2, b: 4, block_size: [3, 3], spacing: [1.5, 1.5]}
reference: {start_centre: [0.0, 0.0], velocity: [0.24, 0.32]}
areas: {A: [-15, 15, -10, 10], B: [85, 115, 115, 150]}
time: {command: setpoint, log_every: 2}
mavlink: {adapter: auto, profile: arduplane, clock: realtime}
scale:
  length: 40
  speed: 55
  pinned:
    time: {dt: 0.1, control_period: 0.1, t_end: 300.0, tau_v: 2.5}
    initial: {speed: [20.0, 24.0]}
    airframe: {v_min: 10.0, v_max: 30.0, r_min: 100.0, w_max: 0.22, n_max_g: 1.0, a_v_max: 0.5}
    law: {unit_time: 5.0, c4: 0.2, slot_gain: 0.008, k_app: 1.0, u_r_max: 0.8, lookahead_tau: 7.5}
    planner: {offset_rate: 2.4}
