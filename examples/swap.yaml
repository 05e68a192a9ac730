name: swap
dim: 2
# Two lines of four robots exchange places: every robot's straight path crosses the path of
# the robot opposite it (offset by 0.3 so that the crossing is not exactly head-on, where a
# barrier controller would deadlock). Without safety_radius they pass through each other
# (metrics.json: min pairwise distance ~0.3); with it they keep 1.0 apart and psi still holds.
max_speed: 2
safety_radius: 1.0
agents:
  L1: [-8, -4.5]
  L2: [-8, -1.5]
  L3: [-8, 1.5]
  L4: [-8, 4.5]
  R1: [8, -4.2]
  R2: [8, -1.2]
  R3: [8, 1.8]
  R4: [8, 4.8]
communication: [[L1, L2], [L2, L3], [L3, L4], [R1, R2], [R2, R3], [R3, R4], [L1, R1]]
tasks:
  - id: L1_to_right
    agent: L1
    always: [14, 16]
    ball: {center: [8, -4.5], radius: 1}
  - id: R1_to_left
    agent: R1
    always: [14, 16]
    ball: {center: [-8, -4.2], radius: 1}
  - id: L2_to_right
    agent: L2
    always: [14, 16]
    ball: {center: [8, -1.5], radius: 1}
  - id: R2_to_left
    agent: R2
    always: [14, 16]
    ball: {center: [-8, -1.2], radius: 1}
  - id: L3_to_right
    agent: L3
    always: [14, 16]
    ball: {center: [8, 1.5], radius: 1}
  - id: R3_to_left
    agent: R3
    always: [14, 16]
    ball: {center: [-8, 1.8], radius: 1}
  - id: L4_to_right
    agent: L4
    always: [14, 16]
    ball: {center: [8, 4.5], radius: 1}
  - id: R4_to_left
    agent: R4
    always: [14, 16]
    ball: {center: [-8, 4.8], radius: 1}
