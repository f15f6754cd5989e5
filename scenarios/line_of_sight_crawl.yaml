name: line-of-sight-crawl
description: >
  Four robots cross a 13 x 16 m hall past two staggered walls, keeping
  line-of-sight connectivity, and swap places in their chain on the way:
  they start in a row a-b-c-d, 3 m apart under a 5 m range (only
  neighbours in range), and end in a row b-d-a-c. No two robots are in
  range of each other at both their starts and their goals, so no priority
  order can keep every robot in range and sight of one planned before it,
  nor can robots move one at a time straight to their goals: the team
  crawls, robots stopping at wall corners as relays for the others
  (planner/relay.py), several moving together where that keeps the team
  connected. (Until stop 39 this was the bench's line-of-sight team of
  seed 61, which priority orders now plan since robots standing still
  count exactly with line of sight too.)
workspace: {size: [13.0, 16.0]}
obstacles:
  - [[1.0, 6.5], [5.5, 6.5], [5.5, 7.5], [1.0, 7.5]]
  - [[7.5, 8.5], [12.0, 8.5], [12.0, 9.5], [7.5, 9.5]]
robots:
  - {name: a, start: [2.0, 2.0], goal: [8.0, 14.0]}
  - {name: b, start: [5.0, 2.0], goal: [2.0, 14.0]}
  - {name: c, start: [8.0, 2.0], goal: [11.0, 14.0]}
  - {name: d, start: [11.0, 2.0], goal: [5.0, 14.0]}
robot_defaults: {radius: 0.25, model: holonomic, max_velocity: 1.0, max_acceleration: 1.0, max_jerk: 5.0}
communication: {range: 5.0, min_lambda2: 0.0, weight: binary, line_of_sight: true}
planner: {clearance: 0.1, order: auto, connectivity: true, time_budget: 3.0}
simulation: {timestep: 0.002, control_rate: 100, monitor_rate: 20, max_time: 200}
