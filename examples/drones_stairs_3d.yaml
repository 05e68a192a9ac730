# Range-limited drone mission (3-D, 10 drones on the ground, radio range 2 m): the line
# climbs into a staircase to 6 m height, then its first half folds sideways, relayed drone to drone.
name: drones-stairs-3d
dim: 3
max_speed: 2.0
agents:
  1: [0.0, 0.0, 0.0]
  2: [1.2, 0.0, 0.0]
  3: [2.4, 0.0, 0.0]
  4: [3.5999999999999996, 0.0, 0.0]
  5: [4.8, 0.0, 0.0]
  6: [6.0, 0.0, 0.0]
  7: [7.199999999999999, 0.0, 0.0]
  8: [8.4, 0.0, 0.0]
  9: [9.6, 0.0, 0.0]
  10: [10.799999999999999, 0.0, 0.0]
communication:
  range: 2.0
tasks:
  - id: climb                   # the last drone 6 m up and 7 m along from the first
    edge: [1, 10]
    always: [18, 24]
    ball: {center: [7.0, 0.0, 6.0], radius: 1.8}
  - id: fold                    # the middle drone 2 m to the side of the first
    edge: [1, 5]
    always: [30, 36]
    ball: {center: [3.0, 2.0, 2.5], radius: 1.4}
  - id: base
    agent: 1
    always: [0, 36]
    ball: {center: [0.0, 0.0, 0.0], radius: 0.5}
  - id: lookout
    agent: 10
    eventually: [20, 24]
    box: {center: [7.0, 0.0, 6.5], size: [2.0, 2.0, 1.0]}
