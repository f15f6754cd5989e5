"""MJCF models and worlds built with MjSpec: compile, place, step without warnings."""

import mujoco
import numpy as np
import pytest

from mrpp_mj.modelinfo import MODELS, model_info, model_path, peak_drive_demand
from mrpp_mj.resources import bundled_scenarios
from mrpp_mj.scenario import load_scenario, parse_scenario
from mrpp_mj.team import Team
from mrpp_mj.world import STATIC_CELL, build_world, export_mjcf
from planner.problem import KinematicLimits
from planner.timing import TimedPath


def _step_randomly(model, seconds=1.0, seed=0):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    steps = int(seconds / model.opt.timestep)
    for _ in range(steps // 10):
        data.ctrl[:] = 0.1 * rng.uniform(lo, hi)
        mujoco.mj_step(model, data, nstep=10)
    warnings = {mujoco.mjtWarning(i).name: w.number for i, w in enumerate(data.warning) if w.number}
    assert not warnings, warnings
    assert np.all(np.isfinite(data.qpos))
    return data


@pytest.mark.parametrize("name", MODELS)
def test_every_model_is_standalone_valid_mjcf(name):
    path = model_path(name)
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nu >= 2
    assert (path.parent / f"{name}.README.md").is_file()
    info = model_info(name)
    assert info.nominal_radius == pytest.approx(model.geom("chassis").size[0])
    _step_randomly(model)


@pytest.mark.parametrize("model_name", MODELS)
@pytest.mark.parametrize("scenario", sorted(bundled_scenarios()))
def test_every_bundled_world_compiles_and_steps(scenario, model_name):
    sc = load_scenario(scenario).with_model(model_name)
    world = build_world(sc)
    m = world.model
    team = Team.from_world(world)
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    starts = np.array([r.start for r in sc.problem.robots])
    assert np.allclose(team.positions(data), starts)
    assert np.allclose(m.geom_size[team.chassis, 0], [r.radius for r in sc.problem.robots])
    assert len(world.static_geoms) == 4 + len(sc.problem.world.obstacles)
    # nothing touches at the start except what rests on the floor
    data = _step_randomly(m)
    for c in data.contact[: data.ncon]:
        names = {m.geom(c.geom[0]).name, m.geom(c.geom[1]).name}
        assert "floor" in names, names


@pytest.mark.parametrize("model_name", MODELS)
def test_a_world_step_other_than_the_model_files_compiles_without_a_warning(model_name, recwarn):
    """The robots' model files say 0.002 s; a scenario's 0.003 s is the world's step
    for all (the compiler warned 'parent has 0.003, child has 0.002' before)."""
    sc = load_scenario("paper-s1").with_model(model_name)
    world = build_world(sc, timestep=0.003)
    assert world.model.opt.timestep == 0.003
    assert not [w for w in recwarn if "timestep" in str(w.message)]


def test_obstacle_prisms_match_polygons():
    sc = load_scenario("paper-s1")
    world = build_world(sc, obstacle_height=0.7)
    m = world.model
    for i, poly in enumerate(sc.problem.world.obstacles):
        g = m.geom(f"obstacle_{i}")
        mesh = m.mesh(int(g.dataid[0]))
        adr, n = int(mesh.vertadr[0]), int(mesh.vertnum[0])
        # mesh vertices are stored relative to the mesh frame: map them back to the world
        verts = m.mesh_vert[adr : adr + n]
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        rot = data.geom_xmat[g.id].reshape(3, 3)
        world_v = verts @ rot.T + data.geom_xpos[g.id]
        assert world_v[:, 2].min() == pytest.approx(0.0, abs=1e-6)
        assert world_v[:, 2].max() == pytest.approx(0.7, abs=1e-6)
        top = world_v[world_v[:, 2] > 0.35][:, :2]
        d = np.linalg.norm(top[:, None] - np.asarray(poly)[None], axis=-1)
        assert d.min(axis=1).max() < 1e-5 and d.min(axis=0).max() < 1e-5
        # static: welded to the world, in the body of its 10 m square
        cell = np.floor(np.asarray(poly).mean(axis=0) / STATIC_CELL).astype(int)
        assert m.body(int(g.bodyid[0])).name == f"obstacles_{cell[0]}_{cell[1]}"
        assert m.body_weldid[g.bodyid[0]] == 0


@pytest.mark.parametrize("model_name", MODELS)
def test_start_heading_and_world_readout(model_name):
    doc = {
        "name": "yaw",
        "workspace": {"size": [10.0, 6.0]},
        "robots": [
            {"name": "a", "start": [2.0, 2.0], "goal": [8.0, 2.0], "start_yaw": 0.7},
            {"name": "b", "start": [2.0, 4.0], "goal": [8.0, 4.0], "start_yaw": -2.5},
        ],
        "robot_defaults": {"model": model_name},
    }
    world = build_world(parse_scenario(doc))
    data = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, data)
    team = Team.from_world(world)
    assert np.allclose(team.yaws(data), [0.7, -2.5])
    assert np.allclose(team.positions(data), [[2.0, 2.0], [2.0, 4.0]])
    # the chassis frame agrees with what the team reads
    for i, name in enumerate(["a", "b"]):
        xmat = data.xmat[world.model.body(f"{name}/base").id].reshape(3, 3)
        assert np.arctan2(xmat[1, 0], xmat[0, 0]) == pytest.approx(team.yaws(data)[i])
    if model_name == "holonomic":
        # pushing along world x moves the robot along world x whatever its heading
        data.ctrl[team.h_ctrl[:, 0]] = 5.0
        mujoco.mj_step(world.model, data, nstep=200)
        p = team.positions(data)
        assert np.all(p[:, 0] > 2.01) and np.allclose(p[:, 1], [2.0, 4.0], atol=1e-6)


def test_export_roundtrip(tmp_path):
    sc = load_scenario("paper-s2")
    out = export_mjcf(sc, tmp_path / "world.xml")
    m2 = mujoco.MjModel.from_xml_path(str(out))
    m1 = build_world(sc).model
    assert (m2.nbody, m2.ngeom, m2.nu, m2.nq) == (m1.nbody, m1.ngeom, m1.nu, m1.nq)
    assert np.allclose(m2.qpos0, m1.qpos0)
    assert m2.camera("top").id >= 0


def test_holonomic_drive_metadata_matches_the_compiled_robot_at_every_size():
    """mrpp_drive_acceleration / mrpp_drive_loss (checked against scenario limits) are the
    force limit and the damping per unit of mass, rounded to the safe side."""
    authority, loss = model_info("holonomic").drive
    for radius in (0.01, 0.25, 0.5):
        doc = load_scenario("paper-s1").to_dict()
        for r in doc["robots"]:
            r["radius"] = radius
        world = build_world(parse_scenario(doc))
        m = world.model
        mass = m.body_subtreemass[m.body("r1/base").id]
        force = m.actuator_ctrlrange[m.actuator("r1/fx").id, 1]
        damping = m.dof_damping[m.joint("r1/x").dofadr[0]]
        assert force / mass * 0.99 < authority <= force / mass
        assert damping / mass <= loss < damping / mass * 1.01
    assert model_info("diff_drive").drive is None


@pytest.mark.parametrize(
    ("v", "a", "j", "loss", "length"),
    [
        (1.0, 1.0, 5.0, 1.0, 20.0),  # the bundled limits
        (2.0, 3.0, 50.0, 1.0, 20.0),  # acceleration held, peak at the end of its hold
        (1.0, 6.0, 5.0, 1.0, 20.0),  # acceleration never reached (sqrt(v j) < a)
        (1.0, 1.0, 0.5, 1.0, 20.0),  # slow jerk: the peak is inside the ramp-down
        (1.0, 2.0, 5.0, 0.0, 20.0),  # lossless: the acceleration alone
        (2.0, 3.0, 50.0, 1.0, 0.5),  # too short to reach max_velocity: less than the bound
    ],
)
def test_peak_drive_demand_bounds_the_sampled_ruckig_motion(v, a, j, loss, length):
    limits = KinematicLimits(max_velocity=v, max_acceleration=a, max_jerk=j)
    motion = TimedPath.build(np.array([[0.0, 0.0], [length, 0.0]]), [0.0], limits)
    t = np.linspace(0.0, motion.arrival_time, 200_001)
    sampled = np.max(motion.acceleration(t)[:, 0] + loss * motion.velocity(t)[:, 0])
    bound = peak_drive_demand(v, a, j, loss)
    assert sampled <= bound + 1e-9
    if length > 5:
        # reached, to within the sampling (1e-4 s at a slope of at most j + loss a)
        assert sampled > bound - 1e-4 * (j + loss * a)
    else:
        assert sampled < bound - 0.1
