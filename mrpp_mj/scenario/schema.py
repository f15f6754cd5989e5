"""Scenario YAML (schema ``mrpp-mj/scenario/1``): loading, validation, resolution.

Every error names the file, the key path (``robots[2].goal``) and the problem;
unknown keys get a close-match hint. YAML is read with the safe loader only.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mrpp_mj.modelinfo import MODELS, SPEED_HEADROOM, model_info, peak_drive_demand
from planner.connectivity import communication_links, components
from planner.errors import GeometryError, ScenarioError
from planner.geometry import configuration_space, normalize_polygon, polygon_outside_workspace
from planner.problem import (
    CommunicationSpec,
    KinematicLimits,
    PlannerSettings,
    Problem,
    RobotSpec,
    World,
)
from planner.timing import rest_to_rest_durations
from planner.worldgen import random_obstacles, random_robot_positions

SCENARIO_SCHEMA = "mrpp-mj/scenario/1"
WEIGHTS = ("binary", "smooth")
ORDER_MODES = ("given", "auto", "best")

TOP_KEYS = (
    "schema",
    "name",
    "description",
    "workspace",
    "obstacles",
    "random_obstacles",
    "robots",
    "random_robots",
    "robot_defaults",
    "communication",
    "planner",
    "simulation",
    "monitor",
    "faults",
)
ROBOT_KEYS = (
    "name",
    "start",
    "goal",
    "radius",
    "model",
    "max_velocity",
    "max_acceleration",
    "max_jerk",
    "start_yaw",
    "max_yaw_rate",
    "max_yaw_acceleration",
    "max_yaw_jerk",
)
TURN_KEYS = ("max_yaw_rate", "max_yaw_acceleration", "max_yaw_jerk")

#: The shortest physics step [s]: 10 µs already simulates paper-s1 at 3× real time
#: on this machine; 1e-12 s asked MuJoCo for 1e10 steps per control tick (a traceback).
MIN_TIMESTEP = 1e-5
#: The slowest control loop [Hz] (1e-9 Hz made the physics steps of one tick overflow).
MIN_CONTROL_RATE = 1.0
#: The longest workspace side [m]: doubles round coordinates of 1e6 m to 1.2e-10 m,
#: below the geometry's 1e-9 m tolerances (1e12 m crashed the run, 1e308 m overflowed).
MAX_WORKSPACE_SIDE = 1e6
#: The longest a robot's limits may make it take to drive straight from its start to
#: its goal, or to turn half a turn in place (rest to rest) [s]. The planner's tables
#: and checks sample every motion finely in time (planner.timing.TABLE_DT): a paper-s1
#: team at 0.005 m/s (a 4 000 s plan) takes 0.6 GB to plan, and at 1e-12 m/s it took
#: all of this machine's 24 GB until the kernel killed it.
MAX_DRIVE_TIME = 3600.0
#: The limits of a robot, as (key, attribute of planner.problem.KinematicLimits).
LIMIT_KEYS = (
    ("max_velocity", "max_velocity"),
    ("max_acceleration", "max_acceleration"),
    ("max_jerk", "max_jerk"),
)
#: ... and of its in-place turns.
TURN_LIMIT_KEYS = (
    ("max_yaw_rate", "max_velocity"),
    ("max_yaw_acceleration", "max_acceleration"),
    ("max_yaw_jerk", "max_jerk"),
)
#: The largest speed, acceleration or jerk limit (in m and s, or rad and s): far
#: beyond any mobile robot, and within Ruckig's range (tested to 1e15; 1e308 made it
#: fail).
MAX_LIMIT = 1e6

DEFAULT_KEYS = (
    "radius",
    "model",
    "max_velocity",
    "max_acceleration",
    "max_jerk",
    "start_yaw",
    *TURN_KEYS,
)
COMM_KEYS = (
    "range",
    "min_lambda2",
    "weight",
    "smooth_from",
    "line_of_sight",
    "range_noise",
    "dropout",
    "link_timeout",
)
FAULT_KINDS = ("stall", "push", "link_drop", "robot_failure")
FAULT_KEYS = {
    "stall": (("kind", "robot", "at", "duration"), ("kind", "robot", "at", "duration")),
    "push": (("kind", "robot", "at", "impulse"), ("kind", "robot", "at", "impulse")),
    "link_drop": (("kind", "robots", "at", "duration"), ("kind", "robots", "at", "duration")),
    "robot_failure": (("kind", "robot", "at"), ("kind", "robot", "at")),
}
PLANNER_KEYS = ("clearance", "order", "connectivity", "time_budget", "headway")
SIM_KEYS = ("timestep", "control_rate", "monitor_rate", "max_time")
RANDOM_OBS_KEYS = (
    "count",
    "seed",
    "min_radius",
    "max_radius",
    "min_vertices",
    "max_vertices",
    "spacing",
)
RANDOM_ROBOT_KEYS = ("count", "seed", "connected")


@dataclass(frozen=True)
class SimulationSpec:
    """Simulation settings (used by the executor).

    Attributes:
        timestep: physics step [s].
        control_rate: controller rate [Hz].
        monitor_rate: connectivity monitor rate [Hz].
        max_time: simulated time limit [s].
    """

    timestep: float = 0.002
    control_rate: float = 100.0
    monitor_rate: float = 20.0
    max_time: float = 300.0


@dataclass(frozen=True)
class MonitorSpec:
    """Online monitor triggers and replanning limits (top-level ``monitor:`` key).

    Attributes:
        lambda2_margin: trigger when λ₂ ≤ ``communication.min_lambda2`` + this.
        horizon: look-ahead for a predicted loss of connectivity along the
            current plan [s] (0 disables the prediction).
        tracking_tolerance: trigger when a robot is this far from its reference [m].
        stall_time: trigger when a robot away from its goal has not moved for this long [s].
        slack_threshold: trigger when the separation slack (distance − r_i − r_j −
            clearance) drops below this [m].
        replan: replan on a trigger (otherwise triggers are only logged).
        min_replan_interval: at least this long between replans [s].
        max_replans: give up (mission failed) when a trigger fires after this many replans.
        seed: seed of the range noise and dropout.
        decentralised_rate: rate of the decentralised λ₂ estimate [Hz] (0: off).
    """

    lambda2_margin: float = 0.0
    horizon: float = 3.0
    tracking_tolerance: float = 0.3
    stall_time: float = 3.0
    slack_threshold: float = -0.05
    replan: bool = True
    min_replan_interval: float = 2.0
    max_replans: int = 10
    seed: int = 0
    decentralised_rate: float = 1.0


#: Keys of the ``monitor:`` mapping: the fields of :class:`MonitorSpec`.
MONITOR_KEYS = tuple(f.name for f in fields(MonitorSpec))


@dataclass(frozen=True)
class Fault:
    """One injected fault (``faults:`` entries).

    Attributes:
        kind: ``stall`` | ``push`` | ``link_drop`` | ``robot_failure``.
        at: start time [s].
        robots: the robot (or, for ``link_drop``, the two robots).
        duration: how long it lasts [s] (``stall``, ``link_drop``; inf otherwise).
        impulse: (2,) impulse [N s] (``push``).
    """

    kind: str
    at: float
    robots: tuple[str, ...]
    duration: float = float("inf")
    impulse: tuple[float, float] = (0.0, 0.0)

    @property
    def end(self) -> float:
        """End time [s] (inf for permanent faults, ``at`` for a push)."""
        return self.at if self.kind == "push" else self.at + self.duration

    def to_dict(self) -> dict[str, Any]:
        """The entry as written in a scenario."""
        out: dict[str, Any] = {"kind": self.kind, "at": self.at}
        if self.kind == "link_drop":
            out["robots"] = list(self.robots)
        else:
            out["robot"] = self.robots[0]
        if self.kind in ("stall", "link_drop"):
            out["duration"] = self.duration
        if self.kind == "push":
            out["impulse"] = list(self.impulse)
        return out


@dataclass(frozen=True)
class Scenario:
    """A validated, fully resolved scenario.

    Attributes:
        name: scenario name.
        description: free text.
        problem: world, robots, communication and planner settings.
        simulation: simulation settings.
        source: file it was read from (for messages).
        monitor: online monitor settings.
        faults: injected faults, by start time.
    """

    name: str
    problem: Problem
    description: str = ""
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    source: str = "<scenario>"
    monitor: MonitorSpec = field(default_factory=MonitorSpec)
    faults: tuple[Fault, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario (random parts expanded) as plain YAML-able data."""
        p = self.problem
        c, s = p.communication, p.settings
        order: Any = list(s.order) if isinstance(s.order, tuple) else s.order
        return {
            "schema": SCENARIO_SCHEMA,
            "name": self.name,
            "description": self.description,
            "workspace": {"size": list(p.world.size)},
            "obstacles": [np.round(o, 6).tolist() for o in p.world.obstacles],
            "robots": [
                {
                    "name": r.name,
                    "start": list(r.start),
                    "goal": list(r.goal),
                    "radius": r.radius,
                    "model": r.model,
                    "max_velocity": r.limits.max_velocity,
                    "max_acceleration": r.limits.max_acceleration,
                    "max_jerk": r.limits.max_jerk,
                    "start_yaw": r.start_yaw,
                    **(
                        {
                            "max_yaw_rate": r.turn_limits.max_velocity,
                            "max_yaw_acceleration": r.turn_limits.max_acceleration,
                            "max_yaw_jerk": r.turn_limits.max_jerk,
                        }
                        if r.turn_limits is not None
                        else {}
                    ),
                }
                for r in p.robots
            ],
            "communication": {
                "range": c.range,
                "min_lambda2": c.min_lambda2,
                "weight": c.weight,
                "smooth_from": c.smooth_from,
                "line_of_sight": c.line_of_sight,
                "range_noise": c.range_noise,
                "dropout": c.dropout,
                "link_timeout": c.link_timeout,
            },
            "planner": {
                "clearance": s.clearance,
                "order": order,
                "connectivity": s.connectivity,
                "time_budget": s.time_budget,
                "headway": s.headway,
            },
            "simulation": {
                "timestep": self.simulation.timestep,
                "control_rate": self.simulation.control_rate,
                "monitor_rate": self.simulation.monitor_rate,
                "max_time": self.simulation.max_time,
            },
            "monitor": {k: getattr(self.monitor, k) for k in MONITOR_KEYS},
            "faults": [f.to_dict() for f in self.faults],
        }

    def dump(self, path: str | Path) -> None:
        """Write the resolved scenario as YAML (atomically)."""
        from mrpp_mj.records import write_text_atomic

        doc = yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)
        write_text_atomic(path, doc)

    def with_model(self, model: str) -> Scenario:
        """A copy with every robot using ``model`` (its defaults re-applied and validated).

        Raises:
            ScenarioError: the robots' limits do not suit the model.
        """
        doc = self.to_dict()
        for r in doc["robots"]:
            r["model"] = model
            for k in TURN_KEYS:
                r.pop(k, None)
        return parse_scenario(doc, f"{self.source} (with model {model})")

    def with_settings(self, **changes: Any) -> Scenario:
        """A copy with planner settings replaced (e.g. ``connectivity=False``)."""
        settings = replace(self.problem.settings, **changes)
        return replace(self, problem=replace(self.problem, settings=settings))


class _Reader:
    """Typed access to raw YAML data with key-path error messages."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.source, key, problem)

    def mapping(
        self, value: Any, key: str, allowed: tuple[str, ...], required: tuple[str, ...] = ()
    ) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a mapping, got {_kind(value)}")
        for k in value:
            if not isinstance(k, str) or k not in allowed:
                hint = difflib.get_close_matches(str(k), allowed, n=1)
                msg = f"unknown key {k!r}"
                msg += (
                    f"; did you mean {hint[0]!r}?"
                    if hint
                    else f"; valid keys: {', '.join(allowed)}"
                )
                raise self.fail(_join(key, str(k)), msg)
        for k in required:
            if k not in value:
                raise self.fail(_join(key, k), "required key is missing")
        return value

    def number(self, value: Any, key: str, positive: bool = False, nonneg: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {_kind(value)}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(key, f"expected a finite number, got {value}")
        if positive and x <= 0:
            raise self.fail(key, f"must be positive, got {value}")
        if nonneg and x < 0:
            raise self.fail(key, f"must not be negative, got {value}")
        return x

    def integer(self, value: Any, key: str, minimum: int = 0) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {_kind(value)}")
        if value < minimum:
            raise self.fail(key, f"must be at least {minimum}, got {value}")
        return int(value)

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {_kind(value)}")
        return value

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(key, f"expected a non-empty string, got {_kind(value)}")
        return value

    def choice(self, value: Any, key: str, options: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in options:
            hint = difflib.get_close_matches(str(value), options, n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else ""
            raise self.fail(key, f"must be one of {', '.join(options)}, got {value!r}{extra}")
        return value

    def point(self, value: Any, key: str) -> tuple[float, float]:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.fail(key, f"expected a point [x, y], got {_short(value)}")
        return (self.number(value[0], f"{key}[0]"), self.number(value[1], f"{key}[1]"))


def _join(key: str, sub: str) -> str:
    return f"{key}.{sub}" if key else sub


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    names = {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a mapping",
    }
    return f"{names.get(type(value), type(value).__name__)} {_short(value)}"


def _short(value: Any) -> str:
    s = repr(value)
    return s if len(s) <= 40 else s[:37] + "..."


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading ``1e-3`` as a number as YAML 1.2 does.

    PyYAML follows YAML 1.1, where a float needs a dot (``1.0e-3``), and
    returns ``1e-3`` as the string '1e-3'.
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def load_yaml(path: Path) -> Any:
    """Read YAML safely; syntax errors become ScenarioError with the line."""
    try:
        text = path.read_text()
    except OSError as err:
        raise ScenarioError(str(path), "", f"cannot read file: {err.strerror}") from None
    try:
        return yaml.load(text, Loader=_Loader)  # a subclass of the safe loader
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(err, "problem", None) or str(err)
        raise ScenarioError(str(path), "", f"malformed YAML: {where}{problem}") from None


def parse_scenario(data: Any, source: str = "<scenario>") -> Scenario:
    """Validate and resolve raw scenario data (as read from YAML)."""
    rd = _Reader(source)
    top = rd.mapping(data if data is not None else {}, "", TOP_KEYS, ("name", "workspace"))
    if "schema" in top and top["schema"] != SCENARIO_SCHEMA:
        raise rd.fail(
            "schema", f"unsupported schema {top['schema']!r}; expected {SCENARIO_SCHEMA!r}"
        )
    name = rd.string(top["name"], "name")
    description = top.get("description", "") or ""
    if not isinstance(description, str):
        raise rd.fail("description", f"expected text, got {_kind(description)}")
    ws = rd.mapping(top["workspace"], "workspace", ("size",), ("size",))
    size_raw = ws["size"]
    if not isinstance(size_raw, (list, tuple)) or len(size_raw) != 2:
        raise rd.fail("workspace.size", f"expected [width, height], got {_short(size_raw)}")
    size = (
        rd.number(size_raw[0], "workspace.size[0]", positive=True),
        rd.number(size_raw[1], "workspace.size[1]", positive=True),
    )
    for k in (0, 1):
        if size[k] > MAX_WORKSPACE_SIDE:
            raise rd.fail(
                f"workspace.size[{k}]",
                f"{size[k]:g} m is larger than the {MAX_WORKSPACE_SIDE:g} m mrpp-mj plans in "
                "(its geometry keeps tolerances of 1e-9 m, finer than the rounding of "
                "coordinates beyond that)",
            )

    comm = _communication(rd, top.get("communication", {}))
    settings, order_names = _planner(rd, top.get("planner", {}))
    simulation = _simulation(rd, top.get("simulation", {}))
    monitor = _monitor(rd, top.get("monitor", {}))

    obstacles = _obstacles(rd, top.get("obstacles", []), size)
    if "random_obstacles" in top:
        obstacles += _random_obstacles(rd, top["random_obstacles"], size, obstacles)

    defaults = _robot_defaults(rd, top.get("robot_defaults", {}))
    if "robots" not in top and "random_robots" not in top:
        raise rd.fail("robots", "required key is missing (give robots or random_robots)")
    robots_raw = top.get("robots", [])
    if robots_raw is None:
        robots_raw = []
    if not isinstance(robots_raw, list):
        raise rd.fail("robots", f"expected a list of robots, got {_kind(robots_raw)}")
    robots = [_robot(rd, r, f"robots[{i}]", defaults, size) for i, r in enumerate(robots_raw)]
    world = World(size, tuple(obstacles))
    if "random_robots" in top:
        robots += _random_robots(rd, top["random_robots"], world, defaults, settings, comm, robots)
    if not robots:
        raise rd.fail("robots", "the team is empty")
    for r in robots:
        longest = model_info(r.model).numerics.get("max_timestep")
        if longest is not None and simulation.timestep > longest + 1e-12:
            raise rd.fail(
                "simulation.timestep",
                f"{simulation.timestep:g} s is longer than model {r.model} (robot {r.name}) "
                f"is driven with: at most {longest:g} s",
            )
    _check_robots(rd, robots, world, settings, comm)
    if order_names is not None:
        names = [r.name for r in robots]
        if sorted(order_names) != sorted(names):
            missing = sorted(set(names) - set(order_names))
            unknown = sorted(set(order_names) - set(names))
            dup = sorted({n for n in order_names if order_names.count(n) > 1})
            parts = []
            if missing:
                parts.append(f"missing {', '.join(missing)}")
            if unknown:
                parts.append(f"unknown {', '.join(unknown)}")
            if dup:
                parts.append(f"repeated {', '.join(dup)}")
            raise rd.fail(
                "planner.order", "must list every robot exactly once: " + "; ".join(parts)
            )
    problem = Problem(world, tuple(robots), comm, settings)
    faults = _faults(rd, top.get("faults", []), [r.name for r in robots], simulation)
    return Scenario(name, problem, description, simulation, source, monitor, faults)


def _communication(rd: _Reader, raw: Any) -> CommunicationSpec:
    m = rd.mapping(raw if raw is not None else {}, "communication", COMM_KEYS)
    d = CommunicationSpec()
    spec = CommunicationSpec(
        range=rd.number(m.get("range", d.range), "communication.range", positive=True),
        min_lambda2=rd.number(
            m.get("min_lambda2", d.min_lambda2), "communication.min_lambda2", nonneg=True
        ),
        weight=rd.choice(m.get("weight", d.weight), "communication.weight", WEIGHTS),  # type: ignore[arg-type]
        smooth_from=rd.number(m.get("smooth_from", d.smooth_from), "communication.smooth_from"),
        line_of_sight=rd.boolean(
            m.get("line_of_sight", d.line_of_sight), "communication.line_of_sight"
        ),
    )
    if not 0.0 <= spec.smooth_from < 1.0:
        raise rd.fail("communication.smooth_from", f"must be in [0, 1), got {spec.smooth_from}")
    noise = rd.number(m.get("range_noise", 0.0), "communication.range_noise", nonneg=True)
    dropout = rd.number(m.get("dropout", 0.0), "communication.dropout", nonneg=True)
    if dropout >= 1.0:
        raise rd.fail("communication.dropout", f"must be a probability below 1, got {dropout}")
    timeout = rd.number(
        m.get("link_timeout", d.link_timeout), "communication.link_timeout", nonneg=True
    )
    return replace(spec, range_noise=noise, dropout=dropout, link_timeout=timeout)


def _monitor(rd: _Reader, raw: Any) -> MonitorSpec:
    m = rd.mapping(raw if raw is not None else {}, "monitor", MONITOR_KEYS)
    d = MonitorSpec()

    def num(k: str, **kw: bool) -> float:
        return rd.number(m.get(k, getattr(d, k)), f"monitor.{k}", **kw)

    return MonitorSpec(
        lambda2_margin=num("lambda2_margin", nonneg=True),
        horizon=num("horizon", nonneg=True),
        tracking_tolerance=num("tracking_tolerance", positive=True),
        stall_time=num("stall_time", positive=True),
        slack_threshold=num("slack_threshold"),
        replan=rd.boolean(m.get("replan", d.replan), "monitor.replan"),
        min_replan_interval=num("min_replan_interval", nonneg=True),
        max_replans=rd.integer(m.get("max_replans", d.max_replans), "monitor.max_replans"),
        seed=rd.integer(m.get("seed", d.seed), "monitor.seed"),
        decentralised_rate=num("decentralised_rate", nonneg=True),
    )


def _faults(rd: _Reader, raw: Any, names: list[str], sim: SimulationSpec) -> tuple[Fault, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise rd.fail("faults", f"expected a list of faults, got {_kind(raw)}")
    out = []
    for i, entry in enumerate(raw):
        key = f"faults[{i}]"
        if not isinstance(entry, Mapping):
            raise rd.fail(key, f"expected a mapping with a kind, got {_kind(entry)}")
        if "kind" not in entry:
            raise rd.fail(
                f"{key}.kind", f"required key is missing (one of {', '.join(FAULT_KINDS)})"
            )
        kind = rd.choice(entry["kind"], f"{key}.kind", FAULT_KINDS)
        allowed, required = FAULT_KEYS[kind]
        m = rd.mapping(entry, key, allowed, required)

        def robot(value: Any, k: str) -> str:
            name = str(value) if isinstance(value, int) and not isinstance(value, bool) else value
            name = rd.string(name, k)
            if name not in names:
                hint = difflib.get_close_matches(name, names, n=1)
                extra = f"; did you mean {hint[0]!r}?" if hint else ""
                raise rd.fail(k, f"no robot named {name!r}{extra}")
            return name

        at = rd.number(m["at"], f"{key}.at", nonneg=True)
        if at >= sim.max_time:
            raise rd.fail(
                f"{key}.at", f"{at:g} s is not before simulation.max_time {sim.max_time:g} s"
            )
        if kind == "link_drop":
            pair = m["robots"]
            if not isinstance(pair, list) or len(pair) != 2:
                raise rd.fail(f"{key}.robots", f"expected two robot names, got {_short(pair)}")
            robots = tuple(robot(x, f"{key}.robots[{j}]") for j, x in enumerate(pair))
            if robots[0] == robots[1]:
                raise rd.fail(
                    f"{key}.robots", f"a link needs two different robots, got {robots[0]} twice"
                )
        else:
            robots = (robot(m["robot"], f"{key}.robot"),)
        fault = Fault(kind, at, robots)
        if "duration" in m:
            fault = replace(
                fault, duration=rd.number(m["duration"], f"{key}.duration", positive=True)
            )
        if kind == "push":
            fault = replace(fault, impulse=rd.point(m["impulse"], f"{key}.impulse"))
        out.append(fault)
    failed = [f.robots[0] for f in out if f.kind == "robot_failure"]
    dup = sorted({n for n in failed if failed.count(n) > 1})
    if dup:
        raise rd.fail("faults", f"robot {dup[0]} fails more than once")
    if failed and len(set(failed)) >= len(names):
        raise rd.fail("faults", "every robot fails: no team is left to complete the mission")
    return tuple(sorted(out, key=lambda f: f.at))


def _planner(rd: _Reader, raw: Any) -> tuple[PlannerSettings, list[str] | None]:
    m = rd.mapping(raw if raw is not None else {}, "planner", PLANNER_KEYS)
    d = PlannerSettings()
    order_raw = m.get("order", d.order)
    order: Any
    names = None
    if isinstance(order_raw, list):
        names = [rd.string(x, f"planner.order[{i}]") for i, x in enumerate(order_raw)]
        order = tuple(names)
    else:
        order = rd.choice(order_raw, "planner.order", ORDER_MODES)
    settings = PlannerSettings(
        clearance=rd.number(m.get("clearance", d.clearance), "planner.clearance", nonneg=True),
        order=order,
        connectivity=rd.boolean(m.get("connectivity", d.connectivity), "planner.connectivity"),
        time_budget=rd.number(
            m.get("time_budget", d.time_budget), "planner.time_budget", positive=True
        ),
        headway=rd.number(m.get("headway", d.headway), "planner.headway", nonneg=True),
    )
    return settings, names


def _simulation(rd: _Reader, raw: Any) -> SimulationSpec:
    m = rd.mapping(raw if raw is not None else {}, "simulation", SIM_KEYS)
    d = SimulationSpec()
    s = SimulationSpec(
        timestep=rd.number(m.get("timestep", d.timestep), "simulation.timestep", positive=True),
        control_rate=rd.number(
            m.get("control_rate", d.control_rate), "simulation.control_rate", positive=True
        ),
        monitor_rate=rd.number(
            m.get("monitor_rate", d.monitor_rate), "simulation.monitor_rate", positive=True
        ),
        max_time=rd.number(m.get("max_time", d.max_time), "simulation.max_time", positive=True),
    )
    if s.timestep < MIN_TIMESTEP:
        raise rd.fail(
            "simulation.timestep",
            f"{s.timestep:g} s is shorter than the {MIN_TIMESTEP:g} s mrpp-mj simulates with "
            f"(simulation.max_time {s.max_time:g} s would take {s.max_time / s.timestep:.3g} "
            "physics steps)",
        )
    if s.control_rate < MIN_CONTROL_RATE:
        raise rd.fail(
            "simulation.control_rate",
            f"{s.control_rate:g} Hz is slower than the {MIN_CONTROL_RATE:g} Hz the controllers "
            "run at least",
        )
    if s.control_rate * s.timestep > 1.0 + 1e-9:
        raise rd.fail(
            "simulation.control_rate",
            f"{s.control_rate} Hz is faster than the physics rate {1 / s.timestep:g} Hz",
        )
    if s.monitor_rate * s.timestep > 1.0 + 1e-9:
        raise rd.fail(
            "simulation.monitor_rate",
            f"{s.monitor_rate} Hz is faster than the physics rate {1 / s.timestep:g} Hz",
        )
    return s


def _obstacles(rd: _Reader, raw: Any, size: tuple[float, float]) -> list[np.ndarray]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise rd.fail("obstacles", f"expected a list of polygons, got {_kind(raw)}")
    out = []
    for i, poly in enumerate(raw):
        key = f"obstacles[{i}]"
        if not isinstance(poly, list) or not all(isinstance(p, (list, tuple)) for p in poly):
            raise rd.fail(key, f"expected a list of [x, y] points, got {_short(poly)}")
        pts = [rd.point(p, f"{key}[{j}]") for j, p in enumerate(poly)]
        try:
            norm = normalize_polygon(pts, f"obstacle {i}")
        except GeometryError as err:
            raise rd.fail(key, str(err)) from None
        bad = polygon_outside_workspace(norm, size)
        if bad:
            raise rd.fail(
                key,
                f"obstacle {i} has vertices outside the {size[0]:g} x {size[1]:g} m workspace: "
                + ", ".join(str(norm[j].round(3).tolist()) for j in bad),
            )
        out.append(norm)
    return out


#: Smallest circumradius of a random obstacle [m].
MIN_OBSTACLE_RADIUS = 0.001
#: Most vertices of a random obstacle.
MAX_OBSTACLE_VERTICES = 64


def _random_obstacles(
    rd: _Reader, raw: Any, size: tuple[float, float], existing: list[np.ndarray]
) -> list[np.ndarray]:
    key = "random_obstacles"
    m = rd.mapping(raw, key, RANDOM_OBS_KEYS, ("count", "seed"))
    count = rd.integer(m["count"], f"{key}.count")
    seed = rd.integer(m["seed"], f"{key}.seed")
    min_r = rd.number(m.get("min_radius", 0.5), f"{key}.min_radius", positive=True)
    max_r = rd.number(m.get("max_radius", 1.5), f"{key}.max_radius", positive=True)
    min_v = rd.integer(m.get("min_vertices", 3), f"{key}.min_vertices", minimum=3)
    max_v = rd.integer(m.get("max_vertices", 7), f"{key}.max_vertices", minimum=3)
    spacing = rd.number(m.get("spacing", 0.8), f"{key}.spacing", nonneg=True)
    if min_r < MIN_OBSTACLE_RADIUS:
        raise rd.fail(
            f"{key}.min_radius",
            f"must be at least {MIN_OBSTACLE_RADIUS} m (smaller random obstacles are "
            f"degenerate), got {min_r:g}",
        )
    if max_r < min_r:
        raise rd.fail(f"{key}.max_radius", f"must be >= min_radius ({min_r}), got {max_r}")
    if max_v > MAX_OBSTACLE_VERTICES:
        raise rd.fail(
            f"{key}.max_vertices", f"must be at most {MAX_OBSTACLE_VERTICES}, got {max_v}"
        )
    if max_v < min_v:
        raise rd.fail(f"{key}.max_vertices", f"must be >= min_vertices ({min_v}), got {max_v}")
    import shapely

    fixed = [shapely.Polygon(o) for o in existing]

    def keep_out(g: shapely.Polygon) -> bool:
        return any(g.distance(o) < spacing for o in fixed)

    try:
        return random_obstacles(size, count, seed, min_r, max_r, min_v, max_v, spacing, keep_out)
    except GeometryError as err:
        raise rd.fail(key, str(err)) from None


def _at_most(rd: _Reader, key: str, value: float) -> None:
    """Refuse a kinematic limit above :data:`MAX_LIMIT`."""
    if value > MAX_LIMIT:
        raise rd.fail(key, f"{value:g} is larger than the {MAX_LIMIT:g} mrpp-mj times motions with")


def _drive_time(
    rd: _Reader,
    src: Callable[[str], str],
    limits: KinematicLimits,
    keys: tuple[tuple[str, str], ...],
    length: float,
    who: str,
    what: str,
) -> None:
    """Refuse limits that make a rest-to-rest move of ``length`` longer than MAX_DRIVE_TIME.

    The key named is the limit that sets the time: the one that alone (the
    others unbounded) needs the longest.
    """
    t = float(rest_to_rest_durations(np.array([length]), limits)[0])
    if t <= MAX_DRIVE_TIME:
        return
    free = KinematicLimits(1e12, 1e12, 1e12)
    alone = {
        k: float(
            rest_to_rest_durations(np.array([length]), replace(free, **{a: getattr(limits, a)}))[0]
        )
        for k, a in keys
    }
    k = max(alone, key=lambda n: alone[n])
    value = getattr(limits, dict(keys)[k])
    raise rd.fail(
        src(k),
        f"{value:g} is too small: {who} would need {t:.3g} s to {what}, more than the "
        f"{MAX_DRIVE_TIME:g} s mrpp-mj plans a move for (the planner samples every motion "
        "finely in time)",
    )


def _drive_demand(
    rd: _Reader,
    src: Callable[[str], str],
    limits: KinematicLimits,
    model: str,
    authority: float,
    loss: float,
) -> None:
    """Refuse limits whose moves would ask the model's drive for more than it has.

    The drive must give the acceleration and overcome its losses at the speed
    reached (:func:`~mrpp_mj.modelinfo.peak_drive_demand`); beyond that the
    robot falls behind its plan (paper-s1 at 3 m/s and 3 m/s² ran 0.24 m off).
    The key named is max_velocity when the losses at that speed alone take the
    whole drive, else max_acceleration, with the most it may be at that speed.
    """
    v, a, j = limits.max_velocity, limits.max_acceleration, limits.max_jerk
    need = peak_drive_demand(v, a, j, loss)
    if need <= authority * (1 + 1e-9):
        return
    where = f"(models/{model}.README.md)"
    if loss * v >= authority:
        raise rd.fail(
            src("max_velocity"),
            f"{v:g} m/s is faster than model {model}'s drive can hold: its losses at that "
            f"speed take {loss * v:.3g} m/s^2 of the {authority:g} m/s^2 it gives {where}",
        )
    lo, hi = 0.0, a  # the largest acceleration the drive allows at this speed and jerk
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if peak_drive_demand(v, mid, j, loss) <= authority else (lo, mid)
    raise rd.fail(
        src("max_acceleration"),
        f"{a:g} m/s^2 asks model {model}'s drive for up to {need:.3g} m/s^2 (acceleration plus "
        f"{loss:g}/s x speed against its losses, at max_velocity {v:g} m/s and max_jerk "
        f"{j:g} m/s^3); it gives {authority:g} m/s^2, enough for at most {lo:.3g} m/s^2 "
        f"at that speed {where}",
    )


def _robot_defaults(rd: _Reader, raw: Any) -> dict[str, Any]:
    m = rd.mapping(raw if raw is not None else {}, "robot_defaults", DEFAULT_KEYS)
    return dict(m)


def _robot(
    rd: _Reader, raw: Any, key: str, defaults: dict[str, Any], size: tuple[float, float]
) -> RobotSpec:
    """A robot of the scenario, its limits checked (:data:`MAX_DRIVE_TIME`) for its move."""
    m = rd.mapping(raw, key, ROBOT_KEYS, ("name", "start", "goal"))
    merged = {**defaults, **m}

    def src(k: str) -> str:
        return f"{key}.{k}" if k in m else f"robot_defaults.{k}"

    d = KinematicLimits()
    limits = KinematicLimits(
        max_velocity=rd.number(
            merged.get("max_velocity", d.max_velocity), src("max_velocity"), positive=True
        ),
        max_acceleration=rd.number(
            merged.get("max_acceleration", d.max_acceleration),
            src("max_acceleration"),
            positive=True,
        ),
        max_jerk=rd.number(merged.get("max_jerk", d.max_jerk), src("max_jerk"), positive=True),
    )
    for k, a in LIMIT_KEYS:
        _at_most(rd, src(k), getattr(limits, a))
    model = rd.choice(merged.get("model", "holonomic"), src("model"), MODELS)
    info = model_info(model)
    turn_limits = None
    if info.turns_in_place:
        vals = [
            rd.number(merged.get(k, info.numerics[k]), src(k), positive=True) for k in TURN_KEYS
        ]
        turn_limits = KinematicLimits(*vals)
        for k, v in zip(TURN_KEYS, vals, strict=True):
            _at_most(rd, src(k), v)
        if limits.max_velocity > info.max_speed + 1e-12:
            raise rd.fail(
                src("max_velocity"),
                f"{limits.max_velocity:g} m/s is faster than model {model} can drive "
                f"({info.max_speed:g} m/s: {SPEED_HEADROOM:g} of its top wheel speed)",
            )
    else:
        for k in TURN_KEYS:
            if k in m:
                raise rd.fail(
                    f"{key}.{k}", f"applies only to robots that turn in place, not to model {model}"
                )
    if info.drive is not None:
        _drive_demand(rd, src, limits, model, *info.drive)
    start_yaw = rd.number(merged.get("start_yaw", 0.0), src("start_yaw"))
    radius = rd.number(merged.get("radius", 0.25), src("radius"), positive=True)
    if 2 * radius >= min(size):
        raise rd.fail(
            src("radius"),
            f"{radius:g} m is too large: the robot does not fit in the {size[0]:g} x "
            f"{size[1]:g} m workspace",
        )
    if radius < info.min_radius:
        raise rd.fail(
            src("radius"),
            f"{radius:g} m is smaller than model {model} is built at (at least "
            f"{info.min_radius:g} m; models/{model}.README.md)",
        )
    name = m["name"]
    if isinstance(name, int) and not isinstance(name, bool):
        name = str(name)
    name = rd.string(name, f"{key}.name")
    start, goal = rd.point(m["start"], f"{key}.start"), rd.point(m["goal"], f"{key}.goal")
    length = math.dist(start, goal)
    way = f"drive straight from its start to its goal ({length:.3g} m)"
    _drive_time(rd, src, limits, LIMIT_KEYS, length, f"robot {name}", way)
    if turn_limits is not None:
        _drive_time(
            rd, src, turn_limits, TURN_LIMIT_KEYS, math.pi, f"robot {name}", "turn half a turn"
        )
    return RobotSpec(
        name=name,
        start=start,
        goal=goal,
        radius=radius,
        model=model,  # type: ignore[arg-type]
        limits=limits,
        turn_limits=turn_limits,
        start_yaw=start_yaw,
    )


def _random_robots(
    rd: _Reader,
    raw: Any,
    world: World,
    defaults: dict[str, Any],
    settings: PlannerSettings,
    comm: CommunicationSpec,
    existing: list[RobotSpec],
) -> list[RobotSpec]:
    key = "random_robots"
    m = rd.mapping(raw, key, RANDOM_ROBOT_KEYS, ("count", "seed"))
    count = rd.integer(m["count"], f"{key}.count", minimum=1)
    seed = rd.integer(m["seed"], f"{key}.seed")
    connected = rd.boolean(m.get("connected", settings.connectivity), f"{key}.connected")
    proto = _robot(
        rd, {"name": "x", "start": [0, 0], "goal": [0, 0]}, "robot_defaults", defaults, world.size
    )
    # a random robot may start and end anywhere: its limits must do with the diagonal
    diag = math.hypot(*world.size)
    way = f"drive straight across the workspace ({diag:.3g} m)"
    _drive_time(
        rd, "robot_defaults.{}".format, proto.limits, LIMIT_KEYS, diag, "a random robot", way
    )
    cs = configuration_space(world.size, world.obstacles, proto.radius + settings.clearance)
    taken = np.array([p for r in existing for p in (r.start, r.goal)]).reshape(-1, 2)
    sep = 2 * proto.radius + settings.clearance + 0.05

    def clearance(p: np.ndarray) -> np.ndarray:
        c = cs.point_clearance(p) - 0.02
        if len(taken):
            c = np.minimum(
                c, np.min(np.linalg.norm(p[:, None] - taken[None], axis=2), axis=1) - sep
            )
        return c

    # a goal in another part of the free space than its start (walled off) is drawn again
    def reachable(start: np.ndarray, goal: np.ndarray) -> bool:
        return cs.free_part(start) == cs.free_part(goal) >= 0

    try:
        starts, goals = random_robot_positions(
            clearance,
            world.size,
            count,
            seed,
            sep,
            comm.range if connected else None,
            reachable=reachable,
        )
    except GeometryError as err:
        raise rd.fail(key, str(err)) from None
    first = len(existing) + 1
    return [
        replace(
            proto,
            name=f"r{first + i}",
            start=(float(s[0]), float(s[1])),
            goal=(float(g[0]), float(g[1])),
        )
        for i, (s, g) in enumerate(zip(starts, goals, strict=True))
    ]


def _check_robots(
    rd: _Reader,
    robots: list[RobotSpec],
    world: World,
    settings: PlannerSettings,
    comm: CommunicationSpec,
) -> None:
    seen: dict[str, int] = {}
    for i, r in enumerate(robots):
        if r.name in seen:
            raise rd.fail(
                f"robots[{i}].name",
                f"duplicate robot name {r.name!r} (also robots[{seen[r.name]}])",
            )
        seen[r.name] = i
    w, h = world.size
    for i, r in enumerate(robots):
        infl = r.radius + settings.clearance
        cs = configuration_space(world.size, world.obstacles, infl)
        for which in ("start", "goal"):
            p = np.array(getattr(r, which))
            key = f"robots[{i}].{which}"
            wall = min(p[0], p[1], w - p[0], h - p[1])
            if wall < infl - 1e-9:
                where = (
                    "outside the workspace"
                    if wall < 0
                    else f"{wall:.3f} m from the workspace boundary"
                )
                raise rd.fail(
                    key,
                    f"{r.name} at {p.round(3).tolist()} is {where}; it needs "
                    f"at least {infl:.3f} m (radius + clearance)",
                )
            k = cs.obstacle_containing(p)
            if k is not None:
                depth = -float(cs.point_clearance(p[None])[0])
                raise rd.fail(
                    key,
                    f"{r.name} at {p.round(3).tolist()} is inside obstacle {k} "
                    f"inflated by {infl:.3f} m (radius + clearance): {depth:.3f} m too deep",
                )
    for which in ("start", "goal"):
        pts = np.array([getattr(r, which) for r in robots])
        rad = np.array([r.radius for r in robots])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        need = rad[:, None] + rad[None] + settings.clearance
        bad = np.argwhere(np.triu(d < need - 1e-9, 1))
        if len(bad):
            i, j = (int(x) for x in bad[0])
            raise rd.fail(
                f"robots[{j}].{which}",
                f"{robots[j].name} overlaps {robots[i].name} (robots[{i}]) at {which}: "
                f"centres {d[i, j]:.3f} m apart, need at least {need[i, j]:.3f} m "
                "(r_i + r_j + clearance)",
            )
        if settings.connectivity and len(robots) > 1:
            linked = communication_links(pts, comm, world.obstacles)
            comps = components(linked, [r.name for r in robots])
            if len(comps) > 1:
                text = " and ".join("{" + ", ".join(c) + "}" for c in comps)
                sight = " with line of sight" if comm.line_of_sight else ""
                raise rd.fail(
                    "communication.range",
                    f"connectivity is required but the {which} configuration is "
                    f"disconnected under range {comm.range:g} m{sight}: components {text}",
                )


def load_scenario(spec: str | Path) -> Scenario:
    """Load a scenario from a file path or a bundled name (e.g. ``paper-s1``).

    Raises:
        ScenarioError: unknown name, unreadable file or invalid content.
    """
    from mrpp_mj.resources import bundled_scenarios

    path = Path(spec)
    if not path.is_file():
        bundled = bundled_scenarios()
        key = str(spec).replace("_", "-").removesuffix(".yaml")
        if key in bundled:
            path = bundled[key]
        else:
            hint = difflib.get_close_matches(key, list(bundled), n=3)
            extra = f"; did you mean {', '.join(hint)}?" if hint else ""
            raise ScenarioError(
                str(spec),
                "",
                f"no such file or bundled scenario{extra} (bundled: {', '.join(bundled)})",
            )
    return parse_scenario(load_yaml(path), str(path))
