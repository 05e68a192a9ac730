# Range-limited drone mission (2-D, 10 drones, radio range 1.5 m): two rows of five spread
# out to 5.4 m long lines. With a static graph the decomposition would stretch the grid links
# beyond radio range; with `range` every relied-on link stays within 0.95 R (docs/communication.md).
name: drones-relay-2d
dim: 2
max_speed: 1.0
agents:
  1: [0.0, 0.0]
  6: [0.0, 1.2]
  2: [1.2, 0.0]
  7: [1.2, 1.2]
  3: [2.4, 0.0]
  8: [2.4, 1.2]
  4: [3.5999999999999996, 0.0]
  9: [3.5999999999999996, 1.2]
  5: [4.8, 0.0]
  10: [4.8, 1.2]
communication:
  range: 1.5                    # every pair within 1.5 m can talk
tasks:
  - id: spread_top              # x_5 - x_1 near (5.4, 0): a relay over 1-2-3-4-5
    edge: [1, 5]
    always: [10, 20]
    ball: {center: [5.4, 0.0], radius: 0.4}
  - id: spread_bottom
    edge: [6, 10]
    always: [10, 20]
    ball: {center: [5.4, 0.0], radius: 0.4}
  - id: corner                  # the far corner relative to agent 1
    edge: [1, 10]
    always: [12, 20]
    ball: {center: [5.4, 1.2], radius: 0.6}
  - id: rows                    # the rows stay 1.2 m apart at the left end
    edge: [1, 6]
    always: [10, 20]
    ball: {center: [0.0, 1.2], radius: 0.25}
  - id: anchor                  # agent 1 holds its position
    agent: 1
    always: [0, 20]
    ball: {center: [0.0, 0.0], radius: 0.5}
