"""Immutable description of a planning problem: world, robots and settings.

The application layer (:mod:`mrpp_mj.scenario`) builds these from YAML; the
planner only ever sees these dataclasses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

WeightKind = Literal["binary", "smooth"]
OrderMode = Literal["given", "auto", "best"]
RobotModel = Literal["holonomic", "diff_drive"]


@dataclass(frozen=True)
class KinematicLimits:
    """Bounds on the norm of the planar motion derivatives.

    Attributes:
        max_velocity: speed bound [m/s].
        max_acceleration: acceleration-norm bound [m/s^2].
        max_jerk: jerk-norm bound [m/s^3].
    """

    max_velocity: float = 1.0
    max_acceleration: float = 1.0
    max_jerk: float = 5.0


@dataclass(frozen=True)
class RobotSpec:
    """One robot of the team.

    Attributes:
        name: unique name.
        start: start position (2,) [m].
        goal: goal position (2,) [m].
        radius: disc radius [m].
        model: robot model name (file in ``models/``).
        limits: kinematic limits.
        turn_limits: limits of in-place turns (yaw rate [rad/s], yaw
            acceleration [rad/s^2], yaw jerk [rad/s^3]) for robots that must
            face their direction of travel (``diff_drive``); ``None`` for
            robots that move in any direction (``holonomic``).
        start_yaw: heading at the start [rad].
    """

    name: str
    start: tuple[float, float]
    goal: tuple[float, float]
    radius: float = 0.25
    model: RobotModel = "holonomic"
    limits: KinematicLimits = field(default_factory=KinematicLimits)
    turn_limits: KinematicLimits | None = None
    start_yaw: float = 0.0


@dataclass(frozen=True)
class CommunicationSpec:
    """Communication model (see DESIGN.md, geometry conventions).

    Attributes:
        range: communication range R [m].
        min_lambda2: λ₂ must stay strictly above this value.
        weight: ``binary`` (1 inside range) or ``smooth`` (falls to 0 at R).
        smooth_from: fraction of R where the smooth weight starts to fall.
        line_of_sight: links also need a segment free of obstacles.
        range_noise: standard deviation of measured ranges [m] (monitor only).
        dropout: probability that a link is lost at one monitor sample (monitor only).
        link_timeout: a link whose packet was lost by ``dropout`` still counts, with
            its last measured weight, until this long after it was last heard [s]
            (a neighbour table's timeout; monitor only). Range, line of sight and
            link faults cut a link at once.
    """

    range: float = 8.0
    min_lambda2: float = 0.0
    weight: WeightKind = "binary"
    smooth_from: float = 0.8
    line_of_sight: bool = False
    range_noise: float = 0.0
    dropout: float = 0.0
    link_timeout: float = 0.25


@dataclass(frozen=True)
class PlannerSettings:
    """Planner options.

    Attributes:
        clearance: the paper's ε, extra distance to obstacles and robots [m].
        order: ``given``, ``auto``, ``best`` or an explicit list of names.
        connectivity: keep the communication graph connected while moving.
        time_budget: wall-clock budget for order search [s].
        headway: time headway [s]: a robot moving at speed v keeps the
            required separation from the others over the ``headway * v``
            ahead of it (up to where its segment ends), so that it can brake
            for a robot that stops dead in front of it (0: off).
    """

    clearance: float = 0.1
    order: OrderMode | tuple[str, ...] = "auto"
    connectivity: bool = True
    time_budget: float = 10.0
    headway: float = 0.0


@dataclass(frozen=True)
class World:
    """Static 2D world.

    Attributes:
        size: workspace (width, height) [m]; origin at the lower-left corner.
        obstacles: convex CCW polygons, each an (n_i, 2) array [m].
    """

    size: tuple[float, float]
    obstacles: tuple[np.ndarray, ...] = ()

    def __hash__(self) -> int:
        return hash((self.size, tuple(o.tobytes() for o in self.obstacles)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, World):
            return NotImplemented
        return (
            self.size == other.size
            and len(self.obstacles) == len(other.obstacles)
            and all(
                np.array_equal(a, b) for a, b in zip(self.obstacles, other.obstacles, strict=True)
            )
        )


@dataclass(frozen=True)
class Relaxed:
    """Clearances below ``planner.clearance`` for some robots and pairs only.

    A replan from where the robots stopped (:mod:`mrpp_mj.replan`) needs them
    where a stop point is closer than the clearance to an obstacle or to
    another robot; every other robot and pair keeps the nominal clearance.

    Attributes:
        obstacles: (robot, its clearance to obstacles and the workspace edge [m]).
        pairs: (robot a, robot b, the clearance between the two [m]).
    """

    obstacles: tuple[tuple[str, float], ...] = ()
    pairs: tuple[tuple[str, str, float], ...] = ()

    def __bool__(self) -> bool:
        return bool(self.obstacles or self.pairs)


@dataclass(frozen=True)
class Problem:
    """Everything the planner needs.

    Attributes:
        relaxed: clearances below the nominal one for a few robots and pairs (a
            replan's; none from a scenario).
    """

    world: World
    robots: tuple[RobotSpec, ...]
    communication: CommunicationSpec = field(default_factory=CommunicationSpec)
    settings: PlannerSettings = field(default_factory=PlannerSettings)
    relaxed: Relaxed = field(default_factory=Relaxed)

    def __post_init__(self) -> None:
        names = set(self.names)
        c = self.settings.clearance
        for name, value in self.relaxed.obstacles:
            if name not in names or not 0.0 <= value <= c:
                raise ValueError(f"relaxed obstacle clearance {name}: {value} (nominal {c})")
        for a, b, value in self.relaxed.pairs:
            if a not in names or b not in names or a == b or not 0.0 <= value <= c:
                raise ValueError(f"relaxed clearance {a}-{b}: {value} (nominal {c})")

    def obstacle_clearance(self, name: str) -> float:
        """The clearance robot ``name`` keeps from obstacles and the workspace edge [m]."""
        for n, value in self.relaxed.obstacles:
            if n == name:
                return value
        return self.settings.clearance

    def clearances(self, names: Sequence[str] | None = None) -> np.ndarray:
        """(N, N) clearance kept between each pair of robots [m] (scenario order by default).

        The diagonal holds the nominal clearance.
        """
        names = self.names if names is None else tuple(names)
        out = np.full((len(names), len(names)), self.settings.clearance)
        if self.relaxed.pairs:
            at = {n: i for i, n in enumerate(names)}
            for a, b, value in self.relaxed.pairs:
                if a in at and b in at:
                    out[at[a], at[b]] = out[at[b], at[a]] = value
        return out

    @property
    def names(self) -> tuple[str, ...]:
        """Robot names in scenario order."""
        return tuple(r.name for r in self.robots)

    def robot(self, name: str) -> RobotSpec:
        """Return the robot called ``name``."""
        for r in self.robots:
            if r.name == name:
                return r
        raise KeyError(name)
