name: faults-stall
description: >
  Paper scenario 1 with r3, the team's communication bridge, stalled (actuators off) for 4 s at t = 8 s while it crosses the middle.
workspace: {size: [18.0, 12.0]}
obstacles:
  - [[3.0, 2.0], [6.0, 2.0], [4.5, 4.5]]                                # triangle
  - [[8.0, 1.0], [10.0, 1.0], [10.0, 4.0], [8.0, 4.0]]                  # rectangle
  - [[12.0, 2.5], [14.0, 2.5], [14.0, 4.5], [12.0, 4.5]]                # square
  - [[4.0, 7.0], [6.0, 6.5], [7.0, 8.0], [5.5, 9.5], [3.8, 8.8]]        # pentagon
  - [[9.0, 6.0], [10.5, 7.5], [9.0, 9.0], [7.5, 7.5]]                   # diamond
  - [[13.0, 7.0], [15.0, 7.0], [15.8, 8.5], [15.0, 10.0], [13.0, 10.0], [12.4, 8.5]]  # hexagon
robots:
  - {name: r1, start: [1.0, 1.0], goal: [16.5, 11.0]}
  - {name: r2, start: [1.0, 11.0], goal: [16.5, 1.0]}
  - {name: r3, start: [1.0, 6.0], goal: [17.0, 6.0]}
robot_defaults: {radius: 0.25, model: holonomic, max_velocity: 1.0, max_acceleration: 1.0, max_jerk: 5.0}
communication: {range: 8.0, min_lambda2: 0.0, weight: binary}
planner: {clearance: 0.1, order: auto, connectivity: true, time_budget: 10.0}
simulation: {timestep: 0.002, control_rate: 100, monitor_rate: 20, max_time: 200}
faults:
  - {kind: stall, robot: r3, at: 8.0, duration: 4.0}
