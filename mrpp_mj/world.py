"""Build the MuJoCo world of a scenario with ``mujoco.MjSpec`` (no XML pasting).

The world is a ground plane, four walls just outside the workspace, every
obstacle as a prism (a mesh geom whose vertices are the polygon at z=0 and at
``obstacle_height``; the obstacles of each 10 m square share one static
body, each wall is one), a light, a top-down camera ``top`` and one robot per
scenario robot, attached from its model file in ``models/`` with the prefix
``"<name>/"``, resized to its radius and placed at its start pose so that the
compiled model's ``qpos0`` *is* the start state (a user opening the exported
file in the MuJoCo viewer sees the team at its starts).

Contact bits (``contype``/``conaffinity``) shared with the model files:
1 floor, 2 static world (obstacles, walls), 4 robot bodies. Robot bodies touch
static geometry and each other; what touches the floor is set per model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mrpp_mj.modelinfo import model_info
from mrpp_mj.scenario import Scenario
from planner.problem import RobotSpec

#: Default obstacle and wall height [m].
OBSTACLE_HEIGHT = 0.5
WALL_THICKNESS = 0.2

FLOOR_BIT, STATIC_BIT, ROBOT_BIT = 1, 2, 4
#: Side of the squares whose obstacles share one static body [m]. Fewer bodies make the
#: kinematics and the broad phase cheaper, larger bodies' boxes meet more robots; 10 m
#: was the fastest of 5-40 m on the 30-obstacle bench world (bench/simulation.py).
STATIC_CELL = 10.0
#: Geom group of obstacles and walls (line-of-sight ray casts see only this group).
STATIC_GROUP = 3

_PALETTE = np.array(
    [
        [0.12, 0.47, 0.71],
        [1.00, 0.50, 0.05],
        [0.17, 0.63, 0.17],
        [0.84, 0.15, 0.16],
        [0.58, 0.40, 0.74],
        [0.55, 0.34, 0.29],
        [0.89, 0.47, 0.76],
        [0.50, 0.50, 0.50],
        [0.74, 0.74, 0.13],
        [0.09, 0.75, 0.81],
    ]
)


def robot_color(i: int) -> list[float]:
    """RGBA colour of the i-th robot (matplotlib's tab10 cycle)."""
    return [*_PALETTE[i % len(_PALETTE)].tolist(), 1.0]


@dataclass
class World:
    """A compiled world and the spec it came from.

    Attributes:
        scenario: the scenario it was built from.
        spec: the MjSpec (kept alive: the model's names refer to it).
        model: the compiled model.
        robots: robot names in scenario order (prefix ``"<name>/"``).
        static_geoms: ids of obstacle and wall geoms.
        obstacle_height: prism height [m].
        cache: tables derived from the world, kept for later runs on it (the contact
            gate's clearance table).
    """

    scenario: Scenario
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    robots: tuple[str, ...]
    static_geoms: np.ndarray
    obstacle_height: float
    cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def to_xml(self) -> str:
        """The world as one standalone MJCF document."""
        return str(self.spec.to_xml())


def _yaw_quat(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


def _robot_spec(robot: RobotSpec, index: int) -> mujoco.MjSpec:
    """The robot's model file, resized to its radius and coloured."""
    info = model_info(robot.model)
    child = mujoco.MjSpec.from_file(str(info.path))
    scale = robot.radius / info.nominal_radius
    area = scale**2
    chassis = child.geom("chassis")
    chassis.size[0] = robot.radius
    chassis.rgba = robot_color(index)
    mark = child.geom("heading")
    mark.pos[0] *= scale
    mark.size[0] *= scale
    if robot.model == "holonomic":
        for act in child.actuators:
            act.ctrlrange = [act.ctrlrange[0] * area, act.ctrlrange[1] * area]
        # the drive's losses scale with what they brake: the mass (x, y; ∝ area) and the
        # inertia (yaw; ∝ area · radius²), so that every size coasts to rest as the nominal
        # one does (before, a 0.1 m robot's unscaled 10 N s/m took 10 N at 1 m/s from its
        # 6.4 N drive: it could not go faster than 0.64 m/s and fell behind its plan)
        for j in ("x", "y"):
            child.joint(j).damping = child.joint(j).damping * area
        child.joint("yaw").damping = child.joint("yaw").damping * area * scale**2
        yaw = robot.start_yaw
        # the body is rotated to the start heading; its slide axes are counter-rotated so
        # that they stay world x and y, and every joint's ref is the start value: qpos0 is
        # then the start state and qpos reads world x, y and yaw directly
        c, s = np.cos(yaw), np.sin(yaw)
        child.joint("x").axis = [c, -s, 0.0]
        child.joint("y").axis = [s, c, 0.0]
        child.joint("x").ref = robot.start[0]
        child.joint("y").ref = robot.start[1]
        child.joint("yaw").ref = yaw
    elif robot.model == "diff_drive":
        chassis.mass = chassis.mass * area
        battery = child.geom("battery")
        battery.mass = battery.mass * area
        battery.pos[0] *= scale
        frac = info.numerics["track_fraction"]
        child.body("left_wheel").pos[1] = frac * robot.radius
        child.body("right_wheel").pos[1] = -frac * robot.radius
        child.geom("caster_front").pos[0] = 0.7 * robot.radius
        child.geom("caster_back").pos[0] = -0.7 * robot.radius
        for act in child.actuators:
            act.forcerange = [act.forcerange[0] * area, act.forcerange[1] * area]
    else:  # pragma: no cover - the scenario schema only admits the bundled models
        raise ValueError(f"unknown robot model {robot.model!r}")
    return child


def build_world(
    scenario: Scenario, obstacle_height: float = OBSTACLE_HEIGHT, timestep: float | None = None
) -> World:
    """Build and compile the world of ``scenario``.

    Args:
        scenario: a validated scenario.
        obstacle_height: height of the obstacle prisms and walls [m].
        timestep: physics step [s]; default ``scenario.simulation.timestep``.
    """
    prob = scenario.problem
    w, h = prob.world.size
    spec = mujoco.MjSpec()
    spec.modelname = scenario.name
    spec.compiler.degree = False
    spec.option.timestep = scenario.simulation.timestep if timestep is None else timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.headlight.ambient = [0.4, 0.4, 0.4]
    spec.stat.center = [w / 2, h / 2, 0.0]
    spec.stat.extent = float(max(w, h))

    world = spec.worldbody
    grid = spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.92, 0.92, 0.92],
        rgb2=[0.85, 0.85, 0.85],
        width=300,
        height=300,
    )
    floor_mat = spec.add_material(name="floor", texrepeat=[w, h], texuniform=False)
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = grid.name
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=[w / 2, h / 2, 0.0],
        size=[w / 2 + WALL_THICKNESS, h / 2 + WALL_THICKNESS, 0.05],
        material="floor",
        contype=FLOOR_BIT,
        conaffinity=0,
        condim=3,
    )
    static: list[str] = []
    hz = obstacle_height / 2
    t = WALL_THICKNESS / 2
    walls = {
        "wall_south": ([w / 2, -t, hz], [w / 2 + 2 * t, t, hz]),
        "wall_north": ([w / 2, h + t, hz], [w / 2 + 2 * t, t, hz]),
        "wall_west": ([-t, h / 2, hz], [t, h / 2, hz]),
        "wall_east": ([w + t, h / 2, hz], [t, h / 2, hz]),
    }
    for name, (pos, size) in walls.items():
        # static bodies, not geoms of the world body: the broad phase prunes bodies by their
        # bounding boxes, and the world body's box is the whole world
        world.add_body(name=name, pos=pos).add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=size,
            rgba=[0.45, 0.45, 0.5, 1.0],
            contype=STATIC_BIT,
            conaffinity=ROBOT_BIT,
            group=STATIC_GROUP,
        )
        static.append(name)
    cells: dict[tuple[int, int], mujoco.MjsBody] = {}
    for i, poly in enumerate(prob.world.obstacles):
        pts = np.asarray(poly, dtype=float)
        verts = np.concatenate(
            [np.c_[pts, np.zeros(len(pts))], np.c_[pts, np.full(len(pts), obstacle_height)]]
        )
        mesh = spec.add_mesh(name=f"obstacle_{i}")
        mesh.uservert = verts.ravel().tolist()
        # obstacles grouped into one body per STATIC_CELL square (by centroid)
        cx, cy = (int(v) for v in np.floor(pts.mean(axis=0) / STATIC_CELL))
        if (cx, cy) not in cells:
            cells[cx, cy] = world.add_body(name=f"obstacles_{cx}_{cy}")
        cells[cx, cy].add_geom(
            name=f"obstacle_{i}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh.name,
            rgba=[0.35, 0.35, 0.4, 1.0],
            contype=STATIC_BIT,
            conaffinity=ROBOT_BIT,
            group=STATIC_GROUP,
        )
        static.append(f"obstacle_{i}")
    world.add_light(
        name="sun",
        pos=[w / 2, h / 2, 3 * max(w, h)],
        dir=[0.0, 0.0, -1.0],
        diffuse=[0.7, 0.7, 0.7],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        castshadow=False,
    )
    fovy = 45.0
    height = 1.08 * max(w, h * 1.0) / 2 / np.tan(np.radians(fovy) / 2)
    world.add_camera(name="top", pos=[w / 2, h / 2, height], fovy=fovy)

    for i, robot in enumerate(prob.robots):
        frame = world.add_frame(
            pos=[robot.start[0], robot.start[1], 0.0], quat=_yaw_quat(robot.start_yaw)
        )
        child = _robot_spec(robot, i)
        # the world's step for all (a different one in the model file makes the compiler warn)
        child.option.timestep = spec.option.timestep
        spec.attach(child, prefix=f"{robot.name}/", frame=frame)

    model = spec.compile()
    static_ids = np.array(
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in static], dtype=int
    )
    return World(scenario, spec, model, prob.names, static_ids, obstacle_height)


def export_mjcf(scenario: Scenario, path: str | Path, **kwargs: float) -> Path:
    """Write the scenario's world as a standalone MJCF file (atomic) and return its path."""
    from mrpp_mj.records import write_text_atomic

    world = build_world(scenario, **kwargs)
    out = Path(path)
    write_text_atomic(out, world.to_xml())
    return out
