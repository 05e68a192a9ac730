# The 8-agent example of Marchesini, Liu, Lindemann and Dimarogonas, "Communication-Constrained
# STL Task Decomposition through Convex Optimization", Sec. VI.
# A task on edge [i, j] constrains the relative state e_ij = x_j - x_i.
# Format: docs/scenario.md.  Try:  stldecomp simulate examples/paper_link_loss.yaml --out run/
#
# The paper's example with a scripted loss of link [1, 4] at t = 12, inside G[10,15]: the task
# phi_43 relies on it (path 4-1-3). simulate re-decomposes the affected task from the states
# at t = 12 on the new graph (path 4-6-5-1-3), verifies the new decomposition exactly against
# what remains of ψ, and swaps it into the running controllers (docs/communication.md).
name: paper-link-loss
dim: 2
agents:
  1: [0, 0]
  2: [-10, 11]
  3: [-25, -30]
  4: [0, 20]
  5: [-15, 15]
  6: [15, -30]
  7: [-30, -15]
  8: [11, 0]
communication:
  edges: [[1, 2], [1, 3], [1, 4], [1, 5], [4, 6], [5, 6], [6, 7], [6, 8]]
  events:
    - {at: 12.0, drop: [[1, 4]]}
tasks:
  # G[10,15] on edges; [5,8], [5,2], [4,3] and [4,7] are not communication edges.
  - id: phi_58
    edge: [5, 8]
    always: [10, 15]
    ball: {center: [-15, 15], radius: 3}
  - id: phi_52
    edge: [5, 2]
    always: [10, 15]
    ball: {center: [-15, -15], radius: 3}
  - id: phi_43
    edge: [4, 3]
    always: [10, 15]
    ball: {center: [15, -15], radius: 3}
  - id: phi_47
    edge: [4, 7]
    always: [10, 15]
    ball: {center: [15, 15], radius: 3}
  - id: phi_64
    edge: [6, 4]
    always: [10, 15]
    ball: {center: [10, -10], radius: 2}
  - id: phi_65
    edge: [6, 5]
    always: [10, 15]
    ball: {center: [-10, -10], radius: 2}
  # Independent tasks of agent 6.
  - id: phi_6_y
    agent: 6
    eventually: [10, 15]
    at: 15
    halfspaces: {A: [[0, -1]], b: [0]}    # y >= 0
  - id: phi_6_x
    agent: 6
    eventually: [25, 28]
    at: 27
    halfspaces: {A: [[-1, 0]], b: [-5]}   # x >= 5
  - id: phi_6_y2
    agent: 6
    eventually: [25, 28]
    at: 27
    halfspaces: {A: [[0, -1]], b: [-5]}   # y >= 5
  # Independent tasks of agent 1.
  - id: phi_1_x
    agent: 1
    eventually: [25, 28]
    at: 26
    halfspaces: {A: [[-1, 0]], b: [-5]}   # x >= 5
  - id: phi_1_y
    agent: 1
    eventually: [25, 28]
    at: 26
    halfspaces: {A: [[0, 1]], b: [-5]}    # y <= -5
  # G[25,28] on edges; [2,3] and [8,7] are not communication edges. Radius sqrt(8).
  - id: phi_23
    edge: [2, 3]
    always: [25, 28]
    ball: {center: [16, 0], radius: 2.8284271247461903}
  - id: phi_87
    edge: [8, 7]
    always: [25, 28]
    ball: {center: [16, 0], radius: 2.8284271247461903}
  - id: phi_12
    edge: [1, 2]
    always: [25, 28]
    ball: {center: [-8, -8], radius: 2.8284271247461903}
  - id: phi_68
    edge: [6, 8]
    always: [25, 28]
    ball: {center: [-8, 8], radius: 2.8284271247461903}
