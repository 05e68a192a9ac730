# Range-limited drone mission (2-D, 10 drones on a ring, radio range 2 m, ring links only):
# the ring opens from radius 2 m to 3.3 m. Tasks between opposite drones are relayed around the
# ring; every relied-on link stays within range while the ring expands.
name: drones-ring-2d
dim: 2
max_speed: 2.0
agents:
  1: [2.0, 0.0]
  2: [1.618, 1.1756]
  3: [0.618, 1.9021]
  4: [-0.618, 1.9021]
  5: [-1.618, 1.1756]
  6: [-2.0, 0.0]
  7: [-1.618, -1.1756]
  8: [-0.618, -1.9021]
  9: [0.618, -1.9021]
  10: [1.618, -1.1756]
communication:
  edges: [[1, 2], [2, 3], [3, 4], [4, 5], [5, 6], [6, 7], [7, 8], [8, 9], [9, 10], [10, 1]]
  range: 2.0
tasks:
  - id: open_1_6
    edge: [1, 6]
    always: [16, 24]
    ball: {center: [-6.6, 0.0], radius: 0.9}
  - id: open_6_8
    edge: [6, 8]
    always: [16, 24]
    ball: {center: [2.2802, -3.1385], radius: 0.9}
  - id: open_8_10
    edge: [8, 10]
    always: [16, 24]
    ball: {center: [3.6895, 1.1988], radius: 0.9}
  - id: hub
    agent: 1
    always: [0, 24]
    ball: {center: [3.0, 0.0], radius: 1.2}
  - id: east
    agent: 6
    eventually: [16, 24]
    ball: {center: [-3.0, 0.0], radius: 0.6}
