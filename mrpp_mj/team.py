"""Index arrays that read the robots' state from, and write their controls to, MuJoCo data.

Everything is precomputed once per compiled world so that a control tick is a
handful of vectorised numpy gathers and scatters, not a loop over robots.
Holonomic robots expose world x, y and yaw directly as joint positions (see
:mod:`mrpp_mj.world`); differential-drive robots have a free joint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from mrpp_mj.world import World


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise KeyError(f"{kind.name} {name!r} is not in the world")
    return int(i)


def yaw_from_quat(q: np.ndarray) -> np.ndarray:
    """Heading of the body x axis from (..., 4) quaternions (w, x, y, z) [rad]."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@dataclass
class Team:
    """Where each robot lives in ``qpos``/``qvel``/``ctrl`` and its physical parameters.

    Attributes:
        names: robot names (scenario order).
        radius: (N,) chassis radii [m].
        holonomic: indices (into names) of holonomic robots.
        diff_drive: indices of differential-drive robots.
        qxy: (N, 2) qpos addresses of world x and y.
        vxy: (N, 2) qvel addresses of world x and y velocity.
        chassis: (N,) geom id of each robot's chassis.
        h_qyaw, h_vyaw: qpos/qvel addresses of the holonomic robots' yaw.
        h_ctrl: (H, 3) actuator ids (force x, force y, torque z).
        h_mass, h_inertia: masses [kg] and yaw inertias [kg m^2].
        h_damping: (H, 3) joint damping of x, y, yaw [N s/m, N m s/rad].
        h_max_force, h_max_torque: actuator bounds [N], [N m].
        d_qquat: (D,) qpos address of each free joint's quaternion.
        d_vyaw: (D,) qvel address of its z angular velocity (body frame).
        d_ctrl: (D, 2) actuator ids (left, right wheel).
        d_track, d_wheel_radius, d_wheel_limit: wheel geometry [m] and speed bound [rad/s].
    """

    names: tuple[str, ...]
    radius: np.ndarray
    holonomic: np.ndarray
    diff_drive: np.ndarray
    qxy: np.ndarray
    vxy: np.ndarray
    chassis: np.ndarray
    h_qyaw: np.ndarray
    h_vyaw: np.ndarray
    h_ctrl: np.ndarray
    h_mass: np.ndarray
    h_inertia: np.ndarray
    h_damping: np.ndarray
    h_max_force: np.ndarray
    h_max_torque: np.ndarray
    d_qquat: np.ndarray
    d_vyaw: np.ndarray
    d_ctrl: np.ndarray
    d_track: np.ndarray
    d_wheel_radius: np.ndarray
    d_wheel_limit: np.ndarray

    @staticmethod
    def from_world(world: World) -> Team:
        """Index the robots of a compiled world."""
        m = world.model
        J, B, G, A = (
            mujoco.mjtObj.mjOBJ_JOINT,
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_GEOM,
            mujoco.mjtObj.mjOBJ_ACTUATOR,
        )
        robots = world.scenario.problem.robots
        qxy, vxy, chassis = [], [], []
        hol, dd = [], []
        h: dict[str, list[Any]] = {
            k: [] for k in ("qyaw", "vyaw", "ctrl", "mass", "inertia", "damping", "force", "torque")
        }
        d: dict[str, list[Any]] = {k: [] for k in ("qquat", "vyaw", "ctrl", "track", "wr", "lim")}
        for i, r in enumerate(robots):
            p = f"{r.name}/"
            chassis.append(_id(m, G, p + "chassis"))
            base = _id(m, B, p + "base")
            if r.model == "holonomic":
                hol.append(i)
                jx, jy, jz = (_id(m, J, p + n) for n in ("x", "y", "yaw"))
                qxy.append([m.jnt_qposadr[jx], m.jnt_qposadr[jy]])
                vxy.append([m.jnt_dofadr[jx], m.jnt_dofadr[jy]])
                h["qyaw"].append(m.jnt_qposadr[jz])
                h["vyaw"].append(m.jnt_dofadr[jz])
                ids = [_id(m, A, p + n) for n in ("fx", "fy", "tz")]
                h["ctrl"].append(ids)
                h["mass"].append(m.body_subtreemass[base])
                h["inertia"].append(m.body_inertia[base][2])
                h["damping"].append([m.dof_damping[m.jnt_dofadr[j]] for j in (jx, jy, jz)])
                h["force"].append(min(abs(m.actuator_ctrlrange[k]).min() for k in ids[:2]))
                h["torque"].append(abs(m.actuator_ctrlrange[ids[2]]).min())
            else:
                dd.append(i)
                jr = _id(m, J, p + "root")
                qa, va = m.jnt_qposadr[jr], m.jnt_dofadr[jr]
                qxy.append([qa, qa + 1])
                vxy.append([va, va + 1])
                d["qquat"].append(qa + 3)
                d["vyaw"].append(va + 5)
                ids = [_id(m, A, p + n) for n in ("left", "right")]
                d["ctrl"].append(ids)
                left, right = _id(m, B, p + "left_wheel"), _id(m, B, p + "right_wheel")
                d["track"].append(abs(m.body_pos[left][1] - m.body_pos[right][1]))
                d["wr"].append(m.geom_size[_id(m, G, p + "left_tyre")][0])
                d["lim"].append(abs(m.actuator_ctrlrange[ids[0]]).min())

        def arr(x: list, dtype: type = float, shape: tuple[int, ...] = (0,)) -> np.ndarray:
            return np.array(x, dtype=dtype) if x else np.zeros(shape, dtype=dtype)

        return Team(
            names=tuple(r.name for r in robots),
            radius=np.array([r.radius for r in robots]),
            holonomic=arr(hol, int),
            diff_drive=arr(dd, int),
            qxy=arr(qxy, int, (0, 2)),
            vxy=arr(vxy, int, (0, 2)),
            chassis=arr(chassis, int),
            h_qyaw=arr(h["qyaw"], int),
            h_vyaw=arr(h["vyaw"], int),
            h_ctrl=arr(h["ctrl"], int, (0, 3)),
            h_mass=arr(h["mass"]),
            h_inertia=arr(h["inertia"]),
            h_damping=arr(h["damping"], float, (0, 3)),
            h_max_force=arr(h["force"]),
            h_max_torque=arr(h["torque"]),
            d_qquat=arr(d["qquat"], int),
            d_vyaw=arr(d["vyaw"], int),
            d_ctrl=arr(d["ctrl"], int, (0, 2)),
            d_track=arr(d["track"]),
            d_wheel_radius=arr(d["wr"]),
            d_wheel_limit=arr(d["lim"]),
        )

    @property
    def size(self) -> int:
        """Number of robots."""
        return len(self.names)

    def positions(self, data: mujoco.MjData) -> np.ndarray:
        """(N, 2) world positions of the robot centres [m]."""
        return data.qpos[self.qxy]

    def velocities(self, data: mujoco.MjData) -> np.ndarray:
        """(N, 2) world planar velocities [m/s]."""
        return data.qvel[self.vxy]

    def yaws(self, data: mujoco.MjData) -> np.ndarray:
        """(N,) headings [rad]."""
        out = np.empty(self.size)
        if len(self.holonomic):
            out[self.holonomic] = data.qpos[self.h_qyaw]
        if len(self.diff_drive):
            out[self.diff_drive] = yaw_from_quat(data.qpos[self.d_qquat[:, None] + np.arange(4)])
        return out
