# yaml-language-server: $schema=./mission.schema.json
# Paper scenario a (Li et al., Sec. V-B1a): no obstacles; every UAV's speed converges to
# |p^r| = 0.4 m/s and the slot error toward 0 (Fig. 7a, 7b, 7c).
name: paper-a-free
description: 360 UAVs / 40 groups, A -> B, no obstacles
seed: 1
method: ltm
structure: {a: 8, b: 10, block_size: [3, 3], spacing: [1.5, 1.5]}
reference: {start_centre: [25.0, -5.0], velocity: [0.24, 0.32]}
areas: {A: [0, 50, -30, 20], B: [90, 140, 90, 140]}
time: {dt: 0.05, t_end: 375.0, control_period: 0.05, command: accel, log_every: 2}
# Olfati-Saber baseline gains: best of the coarse sweep in docs/reproducing-the-paper.md
# (highest survival among settings that fly A -> B as a flock: N_u >= N/2, P_u <= 165 m).
baseline: {c1_alpha: 10.0, c1_beta: 30.0, c1_gamma: 0.1}
