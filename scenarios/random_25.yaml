name: random-25
description: Twenty-five robots among thirty random convex obstacles.
workspace: {size: [40.0, 28.0]}
random_obstacles: {count: 30, seed: 5, min_radius: 0.6, max_radius: 1.6, min_vertices: 3, max_vertices: 7, spacing: 1.2}
random_robots: {count: 25, seed: 6, connected: true}
robot_defaults: {radius: 0.25, max_velocity: 1.0, max_acceleration: 1.0, max_jerk: 5.0}
communication: {range: 8.0}
planner: {clearance: 0.1, order: auto, connectivity: true, time_budget: 30.0}
