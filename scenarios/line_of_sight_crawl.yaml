name: line-of-sight-crawl
description: >
  Five robots leave a tight cluster for goals spread over the map, keeping
  line-of-sight connectivity among twelve obstacles (the bench's
  line-of-sight team, seed 61). No priority order keeps every robot in
  range and sight of one planned before it, nor does moving one robot at a
  time straight to its goal keep the others connected: the team crawls,
  robots stopping at obstacle corners as relays for the others
  (planner/relay.py), several moving together where that keeps the team
  connected.
workspace: {size: [24.0, 16.0]}
random_obstacles: {count: 12, seed: 61, spacing: 1.0}
random_robots: {count: 5, seed: 64, connected: true}
robot_defaults: {radius: 0.25, model: holonomic, max_velocity: 1.0, max_acceleration: 1.0, max_jerk: 5.0}
communication: {range: 10.0, min_lambda2: 0.0, weight: binary, line_of_sight: true}
planner: {clearance: 0.1, order: auto, connectivity: true, time_budget: 3.0}
simulation: {timestep: 0.002, control_rate: 100, monitor_rate: 20, max_time: 200}
