# yaml-language-server: $schema=../../missions/mission.schema.json
# A reduced join mission for the tests: the 2 groups of mini.yaml (a 2 x 2 checkerboard of 3 x 3 blocks, free
# flight), and a third group of 9 that takes off at t = 5 s west of the formation and flies into the free
# reserved block (1, 1) at its back (picked by the ground station: the nearest free one).
name: mini-join
seed: 1
method: ltm
structure: {a: 2, b: 2, block_size: [3, 3], spacing: [1.5, 1.5]}
reference: {start_centre: [0.0, 0.0], velocity: [0.24, 0.32]}
areas: {A: [-10, 10, -10, 10], B: [3, 23, 6, 26]}
time: {dt: 0.05, t_end: 50.0, control_period: 0.05, command: setpoint, log_every: 2}
join:
  - {t: 5.0, at: [-9.0, -4.0]}
