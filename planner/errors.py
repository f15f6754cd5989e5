"""Exception hierarchy shared by ``planner``, ``controllers`` and ``mrpp_mj``.

Every error the toolkit raises on purpose derives from :class:`MrppError`. The
command line maps :class:`InputError` subclasses to exit code 2 (bad input) and
:class:`MissionFailed` subclasses to exit code 1 (the mission failed).
"""

from __future__ import annotations

from collections.abc import Sequence


class MrppError(Exception):
    """Root of all mrpp-mj errors."""


class InputError(MrppError):
    """The user's input is invalid (exit code 2)."""


class MissionFailed(MrppError):
    """The input is valid but the mission could not be accomplished (exit code 1)."""


class GeometryError(InputError):
    """Invalid geometry (non-convex, degenerate or misplaced polygon, point in collision)."""


class ScenarioError(InputError):
    """A scenario file is invalid; the message names the file and the key path."""

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")


class PlanningFailed(MissionFailed):
    """No plan satisfying every constraint was found.

    Attributes:
        robot: name of the robot that could not be planned (``None`` if global).
        reason: human-readable reason.
        conflicts: names of robots involved in the failure.
    """

    def __init__(self, robot: str | None, reason: str, conflicts: Sequence[str] = ()) -> None:
        self.robot = robot
        self.reason = reason
        self.conflicts = tuple(conflicts)
        who = f"robot {robot}: " if robot else ""
        extra = f" (involving {', '.join(self.conflicts)})" if self.conflicts else ""
        super().__init__(f"{who}{reason}{extra}")


class Unreachable(PlanningFailed):
    """A goal cannot be reached in the free space at all, whatever the others do."""


class EndpointFailed(PlanningFailed):
    """A robot cannot stand at its start at t=0 or at its goal for good.

    Given the robots planned before it: their positions then, not their
    timing, decide it, so holding them back changes nothing.
    """


class LeftTooSoon(PlanningFailed):
    """A robot's start is in range of the robots before it only while they stand there.

    At t=0 it is within the range of robots planned before it that are still
    at their starts (counted exactly: :attr:`planner.sipp.SafeIntervalPlanner._standing`),
    but they leave before it can set off: held at their starts a while longer
    (:meth:`planner.orders.OrderSearch._held_orders`), they may keep it in range.
    """


class SearchGaveUp(PlanningFailed):
    """A search stopped at its effort limit (not a proof that no plan exists)."""


class TimingError(MrppError):
    """Ruckig failed to time a path segment."""


class OutOfTime(SearchGaveUp):
    """A search stopped at its deadline (the order search's time budget)."""
