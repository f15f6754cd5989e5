name: paper-s2
description: >
  Scenario 2 of the paper (Section 4): an 18 x 12 m workspace with five convex
  obstacles and three robots crossing it diagonally.
workspace: {size: [18.0, 12.0]}
obstacles:
  - [[3.0, 3.0], [5.0, 3.0], [5.0, 5.0], [3.0, 5.0]]                    # square
  - [[7.0, 7.0], [10.0, 7.0], [8.5, 9.5]]                               # triangle
  - [[11.0, 2.0], [13.0, 1.5], [14.0, 3.0], [12.5, 4.5], [11.0, 4.0]]   # pentagon
  - [[6.0, 1.0], [7.5, 1.0], [7.5, 4.0], [6.0, 4.0]]                    # rectangle
  - [[13.0, 7.0], [15.5, 8.0], [14.5, 10.5], [12.5, 9.5]]               # quadrilateral
robots:
  - {name: r1, start: [1.0, 2.0], goal: [16.5, 10.5]}
  - {name: r2, start: [2.0, 10.0], goal: [16.5, 3.5]}
  - {name: r3, start: [1.0, 6.5], goal: [11.0, 11.0]}
robot_defaults: {radius: 0.25, model: holonomic, max_velocity: 1.0, max_acceleration: 1.0, max_jerk: 5.0}
communication: {range: 8.0, min_lambda2: 0.0, weight: binary, line_of_sight: false}
planner: {clearance: 0.1, order: auto, connectivity: true, time_budget: 10.0}
