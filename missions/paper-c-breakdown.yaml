# yaml-language-server: $schema=./mission.schema.json
# Paper scenario c (Li et al., Sec. V-B1c): at t = 150 s the 4 groups in the middle of the
# formation break down and fly east at v_min, uncontrolled; everyone else sees them only
# as obstacles (Figs. 10, 11). What the paper leaves open is drawn per seed, so that seeds
# are different realisations (docs/algorithm.md, scenario c): the breakdown time uniform in
# 150 +- 10 s, which 4 of the 8 groups nearest the centre fail, and the initial jitter.
name: paper-c-breakdown
description: 360 UAVs / 40 groups, 4 middle groups fail at t = 150 s and fly east at v_min
seed: 1
method: ltm
structure: {a: 8, b: 10, block_size: [3, 3], spacing: [1.5, 1.5]}
reference: {start_centre: [25.0, -5.0], velocity: [0.24, 0.32]}
areas: {A: [0, 50, -30, 20], B: [90, 140, 90, 140]}
time: {dt: 0.05, t_end: 375.0, control_period: 0.05, command: accel, log_every: 2}
breakdown: {t: 150.0, t_window: 10.0, middle: 4, middle_pool: 8}
# Olfati-Saber baseline: best of the two-stage tuning sweep on seeds 1..10 (docs/reproducing-the-paper.md,
# "A fair baseline"): highest survival among settings that fly A -> B as a flock (N_u >= N/2, P_u <= 165 m).
baseline: {c1_alpha: 30.0, c1_beta: 100.0, c1_gamma: 0.05, h_beta: 0.5, d_beta: 1.0, r_beta: 1.2}
