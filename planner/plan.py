"""Plans: the planner's result, its metrics and the plan JSON (``mrpp-mj/plan/1``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from planner.connectivity import communication_weights, lambda2_series
from planner.errors import InputError
from planner.problem import Problem
from planner.timing import TimedPath

PLAN_SCHEMA = "mrpp-mj/plan/1"
#: Most samples (times x robots) a plan document may hold: about 160 MB of JSON.
MAX_SAMPLES = 2_000_000


@dataclass(frozen=True)
class RobotPlan:
    """One robot's planned motion.

    Attributes:
        name: robot name.
        radius: radius [m].
        vertex_ids: vertices of its visibility graph along the path.
        motion: timed path (waypoints, departures, Ruckig profiles).
    """

    name: str
    radius: float
    vertex_ids: tuple[int, ...]
    motion: TimedPath

    @property
    def waypoints(self) -> np.ndarray:
        """(k+1, 2) path vertices [m]."""
        return self.motion.waypoints

    @property
    def length(self) -> float:
        """Path length [m]."""
        return self.motion.length

    @property
    def arrival_time(self) -> float:
        """Arrival time at the goal [s]."""
        return self.motion.arrival_time

    @cached_property
    def fingerprint(self) -> tuple[str, bytes, bytes]:
        """What the robots planned after it depend on: its name and motion (bytes)."""
        m = self.motion
        return self.name, m.waypoints.tobytes(), m.departures.tobytes()


@dataclass(frozen=True)
class Plan:
    """A multi-robot plan.

    Attributes:
        problem: the problem it solves.
        order: planning (priority) order.
        robots: per-robot plans in scenario order.
        planning_time: wall time spent planning [s].
        connectivity: whether connectivity was enforced.
        info: free-form details (orders tried, graph sizes, ...).
    """

    problem: Problem
    order: tuple[str, ...]
    robots: tuple[RobotPlan, ...]
    planning_time: float = 0.0
    connectivity: bool = True
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def makespan(self) -> float:
        """Latest arrival [s]."""
        return max((r.arrival_time for r in self.robots), default=0.0)

    @property
    def sum_of_arrival_times(self) -> float:
        """Sum of arrival times [s]."""
        return float(sum(r.arrival_time for r in self.robots))

    @property
    def total_length(self) -> float:
        """Sum of path lengths [m]."""
        return float(sum(r.length for r in self.robots))

    def robot(self, name: str) -> RobotPlan:
        """The plan of robot ``name``."""
        for r in self.robots:
            if r.name == name:
                return r
        raise KeyError(name)

    def time_grid(self, dt: float) -> np.ndarray:
        """Times 0, dt, 2 dt, ... and exactly the makespan last [s]."""
        end = self.makespan
        t = np.arange(0.0, end, dt) if end > 0 else np.zeros(1)
        if end > 0 and (len(t) == 0 or end - t[-1] > 1e-9):
            t = np.append(t, end)
        return t

    def positions(self, t: np.ndarray) -> np.ndarray:
        """(T, N, 2) positions of all robots at times ``t`` [m]."""
        return np.stack([r.motion.position(t) for r in self.robots], axis=1)

    def lambda2(self, t: np.ndarray, names: tuple[str, ...] | None = None) -> np.ndarray:
        """λ₂ of the communication graph at times ``t`` (T,)."""
        idx = (
            list(range(len(self.robots)))
            if names is None
            else [self.problem.names.index(n) for n in names]
        )
        pos = self.positions(t)[:, idx]
        return lambda2_series(self._weights(pos))

    def _weights(self, pos: np.ndarray) -> np.ndarray:
        prob = self.problem
        return communication_weights(pos, prob.communication, obstacles=prob.world.obstacles)

    def metrics(self, dt: float = 0.01) -> dict[str, float]:
        """Contract-2 metrics on a fine grid."""
        t = self.time_grid(dt)
        pos = self.positions(t)
        n = len(self.robots)
        slack = np.inf
        if n >= 2:
            r = np.array([x.radius for x in self.robots])
            need = r[:, None] + r[None] + self.problem.clearances([x.name for x in self.robots])
            d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
            iu = np.triu_indices(n, 1)
            slack = float((d[:, iu[0], iu[1]] - need[iu]).min())
        lam = lambda2_series(self._weights(pos))
        return {
            "makespan": self.makespan,
            "sum_of_arrival_times": self.sum_of_arrival_times,
            "total_length": self.total_length,
            "min_lambda2": float(lam.min()) if n >= 2 else 0.0,
            "min_separation_slack": slack if np.isfinite(slack) else 0.0,
            "planning_time": self.planning_time,
        }

    def check_sample_dt(self, sample_dt: float, key: str = "sample_dt") -> None:
        """Check that ``sample_dt`` gives a document of at most :data:`MAX_SAMPLES` samples.

        Raises:
            InputError: naming ``key``, when it does not (or is not a positive number).
        """
        if not (sample_dt > 0 and np.isfinite(sample_dt)):
            raise InputError(f"{key}: must be a positive number, got {sample_dt}")
        times = int(np.ceil(self.makespan / sample_dt)) + 1
        n = times * max(len(self.robots), 1)
        if n > MAX_SAMPLES:
            least = self.makespan * max(len(self.robots), 1) / (MAX_SAMPLES - 1)
            raise InputError(
                f"{key}: {sample_dt:g} s gives {n} samples ({times} times x "
                f"{len(self.robots)} robot(s)) for this {self.makespan:.2f} s plan, more than "
                f"{MAX_SAMPLES}; use at least {least:.2g} s"
            )

    def to_json(self, sample_dt: float = 0.05) -> dict[str, Any]:
        """The plan as a ``mrpp-mj/plan/1`` document.

        A replan whose problem relaxes some clearances (:class:`planner.problem.Relaxed`)
        adds ``relaxed_clearance``: the nominal clearance, the robots' clearances to
        obstacles and the pairs' clearances that are below it.

        Raises:
            InputError: ``sample_dt`` gives too many samples (:meth:`check_sample_dt`).
        """
        self.check_sample_dt(sample_dt)
        t = self.time_grid(sample_dt)
        robots = []
        for r in self.robots:
            p = r.motion.position(t)
            spec = self.problem.robot(r.name)
            robots.append(
                {
                    "name": r.name,
                    "radius": r.radius,
                    "start": list(spec.start),
                    "goal": list(spec.goal),
                    "waypoints": r.waypoints.tolist(),
                    "vertex_ids": list(r.vertex_ids),
                    "length": r.length,
                    "arrival_time": r.arrival_time,
                    "departures": r.motion.departures.tolist(),
                    "model": spec.model,
                    "samples": {
                        "t": t.tolist(),
                        "x": p[:, 0].tolist(),
                        "y": p[:, 1].tolist(),
                        "yaw": r.motion.yaw(t).tolist(),
                    },
                }
            )
        doc = {
            "schema": PLAN_SCHEMA,
            "scenario": self.problem_name,
            "order": list(self.order),
            "sample_dt": sample_dt,
            "connectivity": self.connectivity,
            "robots": robots,
            "metrics": self.metrics(),
        }
        relaxed = self.problem.relaxed
        if relaxed:  # a replan's: min_separation_slack is against these
            doc["relaxed_clearance"] = {
                "nominal": self.problem.settings.clearance,
                "obstacles": {n: c for n, c in relaxed.obstacles},
                "pairs": [{"robots": [a, b], "clearance": c} for a, b, c in relaxed.pairs],
            }
        return doc

    @property
    def problem_name(self) -> str:
        """Scenario name carried in ``info`` (empty if unknown)."""
        return str(self.info.get("scenario", ""))

    def write(self, path: str | Path, sample_dt: float = 0.05) -> None:
        """Write the plan JSON atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(self.to_json(sample_dt), indent=1))
        tmp.replace(path)
