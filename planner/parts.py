"""What the order search and the improvement rounds use of the prioritised planner.

:class:`planner.prioritized.PrioritizedPlanner` provides it; the mixins
(:class:`planner.orders.OrderSearch`, :class:`planner.rounds.PlanImprovement`)
declare it here once, for the type checker only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    import numpy as np

    from planner.plan import Plan, RobotPlan
    from planner.problem import KinematicLimits, Problem, RobotSpec
    from planner.search import GraphPath
    from planner.sight import Sight
    from planner.sipp import EdgeProfiles
    from planner.visibility import VisibilityGraph


class PlannerParts:
    """The planner's attributes and methods its mixins call (declarations only)."""

    if TYPE_CHECKING:  # provided by the planner
        problem: Problem
        scenario: str
        held: frozenset[str]
        _least: dict[str, float]
        _blocking: dict[bool, dict[str, int]]
        _links_at_ends: tuple[np.ndarray, np.ndarray] | None
        _work: int

        @property
        def immovable(self) -> frozenset[str]: ...  # noqa: D102

        def graph(self, robot: RobotSpec, detours: bool = False) -> VisibilityGraph: ...  # noqa: D102
        def _edge_profiles(
            self, graph: VisibilityGraph, limits: KinematicLimits
        ) -> EdgeProfiles: ...

        def solo_arrivals(self) -> dict[str, float]: ...  # noqa: D102
        def score(self, plan: Plan) -> float: ...  # noqa: D102
        def shortest_path(self, robot: RobotSpec) -> GraphPath: ...  # noqa: D102
        def tether_links(self, points: np.ndarray) -> np.ndarray: ...  # noqa: D102
        def _sight(self) -> tuple[Sight, Sight] | tuple[None, None]: ...
        def _still_sight(self) -> tuple[Sight, Sight] | tuple[None, None]: ...
        def _checked(self, plan: Plan) -> Plan: ...
        def solo_plan(self, robot: RobotSpec) -> RobotPlan: ...  # noqa: D102
        def _plan_robot(
            self,
            name: str,
            planned: dict[str, RobotPlan],
            conn: bool,
            passes: tuple[tuple[bool | Literal["near"], bool], ...] = ...,
            before: float = ...,
            deadline: float = ...,
            *,
            protected: frozenset[str] | None = ...,
            release: float = ...,
            all_tethers: bool = ...,
            tether_waiting: bool = ...,
        ) -> tuple[RobotPlan, int]: ...
        def plan_order(  # noqa: D102
            self,
            order: tuple[str, ...],
            connectivity: bool | None = ...,
            check: bool = ...,
            bound: float | None = ...,
            deadline: float | None = ...,
            protect: Literal["lazy", "all"] = ...,
            release: dict[str, float] | None = ...,
        ) -> Plan: ...
