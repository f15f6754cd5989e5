name: line-of-sight
description: >
  Three robots pass a 4 x 4 m block that hides them from each other. With
  communication.line_of_sight a link needs an unobstructed segment, so the
  planner keeps the team on one side of the block (planned on range alone,
  the team splits around it and loses line-of-sight connectivity for about
  4 s). The monitor measures the same links with MuJoCo ray casts.
workspace: {size: [14.0, 9.0]}
obstacles:
  - [[5.0, 2.5], [9.0, 2.5], [9.0, 6.5], [5.0, 6.5]]                    # the block
robots:
  - {name: a, start: [3.0, 4.5], goal: [11.0, 4.5]}
  - {name: b, start: [2.0, 6.0], goal: [12.0, 3.0]}
  - {name: c, start: [2.0, 3.0], goal: [12.0, 6.0]}
robot_defaults: {radius: 0.25, model: holonomic, max_velocity: 1.0, max_acceleration: 1.0, max_jerk: 5.0}
communication: {range: 7.0, min_lambda2: 0.0, weight: binary, line_of_sight: true}
planner: {clearance: 0.1, order: auto, connectivity: true, time_budget: 10.0}
simulation: {timestep: 0.002, control_rate: 100, monitor_rate: 20, max_time: 120}
