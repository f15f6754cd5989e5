"""Pure multi-robot planning: geometry, visibility graphs, search, λ₂, timing, prioritised planning.

This package imports no mujoco and no meshcat.
"""

from planner.connectivity import algebraic_connectivity, fiedler, laplacian, link_weights
from planner.errors import (
    GeometryError,
    InputError,
    MissionFailed,
    MrppError,
    PlanningFailed,
    ScenarioError,
    TimingError,
)
from planner.geometry import ConfigurationSpace, configuration_space, normalize_polygon
from planner.plan import Plan, RobotPlan
from planner.prioritized import PrioritizedPlanner
from planner.problem import (
    CommunicationSpec,
    KinematicLimits,
    PlannerSettings,
    Problem,
    RobotSpec,
    World,
)
from planner.roadmap import grow_roadmap
from planner.search import astar, dijkstra, point_to_point, shortest_path
from planner.timing import TimedPath, segment_profile
from planner.verify import Verification, verify_plan, verify_plan_json
from planner.visibility import VisibilityGraph, visibility_graph

__all__ = [
    "CommunicationSpec",
    "ConfigurationSpace",
    "GeometryError",
    "InputError",
    "KinematicLimits",
    "MissionFailed",
    "MrppError",
    "Plan",
    "PlannerSettings",
    "PlanningFailed",
    "PrioritizedPlanner",
    "Problem",
    "RobotPlan",
    "RobotSpec",
    "ScenarioError",
    "TimedPath",
    "TimingError",
    "Verification",
    "VisibilityGraph",
    "World",
    "algebraic_connectivity",
    "astar",
    "configuration_space",
    "dijkstra",
    "fiedler",
    "grow_roadmap",
    "laplacian",
    "link_weights",
    "normalize_polygon",
    "point_to_point",
    "segment_profile",
    "shortest_path",
    "verify_plan",
    "verify_plan_json",
    "visibility_graph",
]
