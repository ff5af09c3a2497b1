# yaml-language-server: $schema=./mission.schema.json
# Scenario d: groups that join the formation in flight. The paper reserves the empty blocks of its
# checkerboard structure "to ensure a new group to join at any time"; here four groups of 9 take off
# after the start, from behind and beside area A, while the 360 UAVs of scenario a fly from A to B, and
# fly into free reserved blocks of the structure matrix on its trailing edges (the formation flies
# north-east; rows l = 1 and columns k = 1 are at its back). Three blocks are picked by the ground
# station (the free reserved block nearest to the launch point at the launch time), one is named.
# Each group launches at its `at` (its block's 3 x 3 pattern about that point) with the reference
# velocity, and catches up at up to ~0.9 m/s (v_max = 1 m/s, the formation flies at 0.4 m/s).
name: paper-d-join
description: 360 UAVs / 40 groups fly A -> B; 4 groups of 9 take off at 30, 60, 90, 120 s and join in flight
seed: 1
method: ltm
structure: {a: 8, b: 10, block_size: [3, 3], spacing: [1.5, 1.5]}
reference: {start_centre: [25.0, -5.0], velocity: [0.24, 0.32]}
areas: {A: [0, 50, -30, 20], B: [90, 140, 90, 140]}
time: {dt: 0.05, t_end: 375.0, control_period: 0.05, command: accel, log_every: 2}
join:
  - {t: 30.0, at: [10.0, -40.0]}                  # behind A -> picked: block (1, 1)
  - {t: 60.0, at: [-15.0, -20.0]}                 # beside A (west) -> picked: block (3, 1)
  - {t: 90.0, at: [15.0, -40.0]}                  # behind A -> picked: block (1, 3)
  - {t: 120.0, at: [35.0, -30.0], block: [1, 5]}  # behind A, into a named block
# Olfati-Saber baseline gains as in scenario a (it has no slots: the joiners join the flock)
baseline: {c1_alpha: 10.0, c1_beta: 30.0, c1_gamma: 0.1}
