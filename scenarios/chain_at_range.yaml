name: chain-at-range
description: >
  Six robots leave a row at one end of a 40 x 12 m hall and spread into a
  36 m chain along it, neighbours 5.99 m apart under a 6 m communication
  range: at the goals each link is 1 cm short of the range. A tether robot
  standing still (at its start until it leaves, at its goal from its
  arrival) counts in range exactly, up to the checker's few micrometres,
  so a priority order keeps the chain connected all the way (the searches'
  0.02 m margin for robots on the move ruled every order out before
  stop 38, and crawling by relay moves found no plan either).
workspace: {size: [40.0, 12.0]}
obstacles:
  - [[12.0, 2.0], [15.0, 2.0], [15.0, 5.0], [12.0, 5.0]]
robots:
  - {name: r1, start: [2.0, 8.0], goal: [20.0, 8.0]}
  - {name: r2, start: [3.5, 8.0], goal: [25.99, 8.0]}
  - {name: r3, start: [5.0, 8.0], goal: [14.01, 8.0]}
  - {name: r4, start: [6.5, 8.0], goal: [31.98, 8.0]}
  - {name: r5, start: [8.0, 8.0], goal: [8.02, 8.0]}
  - {name: r6, start: [2.0, 10.0], goal: [37.97, 8.0]}
robot_defaults: {radius: 0.25, model: holonomic, max_velocity: 1.0, max_acceleration: 1.0, max_jerk: 5.0}
communication: {range: 6.0, min_lambda2: 0.0, weight: binary}
planner: {clearance: 0.1, order: auto, connectivity: true, time_budget: 5.0}
simulation: {timestep: 0.002, control_rate: 100, monitor_rate: 20, max_time: 120}
