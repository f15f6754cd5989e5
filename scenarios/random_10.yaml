name: random-10
description: Ten robots among twelve random convex obstacles; connected start and goal groups.
workspace: {size: [24.0, 16.0]}
random_obstacles: {count: 12, seed: 3, min_radius: 0.6, max_radius: 1.4, min_vertices: 3, max_vertices: 7, spacing: 1.0}
random_robots: {count: 10, seed: 4, connected: true}
robot_defaults: {radius: 0.25, max_velocity: 1.0, max_acceleration: 1.0, max_jerk: 5.0}
communication: {range: 6.0}
planner: {clearance: 0.1, order: auto, connectivity: true, time_budget: 20.0}
