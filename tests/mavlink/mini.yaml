# yaml-language-server: $schema=../../missions/mission.schema.json
# A reduced mission for the MAVLink tests: 2 groups of 3x3 (a 2x2 checkerboard of blocks), 50 s, one obstacle.
name: mini
seed: 1
method: ltm
structure: {a: 2, b: 2, block_size: [3, 3], spacing: [1.5, 1.5]}
reference: {start_centre: [0.0, 0.0], velocity: [0.24, 0.32]}
areas: {A: [-10, 10, -10, 10], B: [3, 23, 6, 26]}
time: {dt: 0.05, t_end: 50.0, control_period: 0.05, command: setpoint, log_every: 2}
obstacles:
  circles: [{centre: [3.0, 4.0], radius: 0.8}]
