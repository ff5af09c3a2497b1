# yaml-language-server: $schema=./mission.schema.json
# Paper scenario b (Li et al., Sec. V-B1b): 360 UAVs in 40 groups of 3x3 fly from area A
# to area B at |p^r| = 0.4 m/s through a seeded random field of 6 circular obstacles.
name: paper-b-obstacles
description: 360 UAVs / 40 groups, A -> B through 6 random obstacles (algorithm.md 2.9)
seed: 1
method: ltm
structure: {a: 8, b: 10, block_size: [3, 3], spacing: [1.5, 1.5]}
reference: {start_centre: [25.0, -5.0], velocity: [0.24, 0.32]}
areas: {A: [0, 50, -30, 20], B: [90, 140, 90, 140]}
time: {dt: 0.05, t_end: 375.0, control_period: 0.05, command: accel, log_every: 2}
obstacles:
  random: {count: 6, radius: [1.0, 3.0], arc: [45.0, 105.0], lateral: [-15.0, 15.0], min_gap: 8.0}
# Olfati-Saber baseline: best of the two-stage tuning sweep on seeds 1..10 (docs/reproducing-the-paper.md,
# "A fair baseline"): highest survival among settings that fly A -> B as a flock (N_u >= N/2, P_u <= 165 m).
baseline: {c1_alpha: 30.0, c1_beta: 100.0, c1_gamma: 0.05, h_beta: 0.5, d_beta: 1.0, r_beta: 1.2}
