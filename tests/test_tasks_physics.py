"""The six tasks' scenes under MuJoCo: every body where the task put it, at rest, and each
mechanism (drawer rail, button spring, tight lid) behaving as the task describes."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from robots import xarm6_description as D
from rotri_exec.cli import main
from rotri_exec.tasks import push_buttons as pb
from rotri_exec.tasks import put_item_in_drawer as drawer_task
from rotri_exec.tasks.physics import task_mjcf
from rotri_exec.tasks.registry import get_task, task_names
from rotri_exec.tasks.world import REST_GAP


def _scene(dual_model, name, seed=0):
    task = get_task(name)
    inst = task.sample(seed)
    m = mujoco.MjModel.from_xml_string(task_mjcf(task, inst, dual_model))
    d = mujoco.MjData(m)
    arm = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{s}_{j.name}")]
           for s in ("left", "right") for j in D.JOINTS]
    d.qpos[arm] = dual_model.home
    d.ctrl[:12] = dual_model.home
    for a in range(m.nu):
        if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_BODY:  # adhesion on
            d.ctrl[a] = 1.0
    mujoco.mj_forward(m, d)
    return task, inst, m, d


def _geom_pose(m, d, name):
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
    return d.geom_xpos[g].copy(), d.geom_xmat[g].reshape(3, 3).copy()


def _step(m, d, seconds, before=None):
    for _ in range(int(seconds / m.opt.timestep)):
        if before is not None:
            before()
        mujoco.mj_step(m, d)


@pytest.mark.parametrize("name", task_names())
def test_every_part_starts_where_the_task_put_it_and_the_scene_rests(dual_model, name):
    from rotri_exec.spatial import pose_to_matrix

    for seed in (0, 1):
        _, inst, m, d = _scene(dual_model, name, seed)
        start = {}
        for b in inst.bodies.values():
            for p, P in zip(b.parts, b.part_poses()):
                pos, R = _geom_pose(m, d, p.name)
                T = pose_to_matrix(P)
                np.testing.assert_allclose(pos, T[:3, 3], atol=1e-9)
                np.testing.assert_allclose(R, T[:3, :3], atol=1e-9)
                start[p.name] = pos
        _step(m, d, 0.5)
        # the sampled poses float REST_GAP (1 mm) above each support: a stack of two closes two
        # gaps; nothing else moves, and everything is at rest
        moved = {n: float(np.linalg.norm(_geom_pose(m, d, n)[0] - p)) for n, p in start.items()}
        assert max(moved.values()) < 2 * REST_GAP + 5e-4, (seed, moved)
        bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in inst.bodies]
        vel = np.zeros(6)
        for b in bodies:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
            assert np.linalg.norm(vel[3:]) < 0.01, (seed, mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b), vel)


def test_the_drawer_runs_on_its_rail_and_stops_at_its_travel(dual_model):
    task, inst, m, d = _scene(dual_model, "put_item_in_drawer")
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "drawer")
    x0, R0 = d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()
    rail = R0[:, 0]
    pull = -20.0 * rail + np.array([0.0, 8.0, 5.0])  # towards the robots, with a sideways and upward part

    def push():
        d.xfrc_applied[b, :3] = pull

    _step(m, d, 2.0, push)
    moved = d.xpos[b] - x0
    along = float(moved @ rail)
    assert along == pytest.approx(-drawer_task.TRAVEL, abs=2e-3)  # out to its stop
    assert np.linalg.norm(moved - along * rail) < 1e-6  # nothing across the rail
    np.testing.assert_allclose(d.xmat[b].reshape(3, 3), R0, atol=1e-9)


def test_a_button_cap_presses_down_and_springs_back(dual_model):
    task, inst, m, d = _scene(dual_model, "push_buttons")
    cap = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "button_left_cap")
    z0 = d.xpos[cap][2]

    def press():
        d.xfrc_applied[cap, :3] = (0.0, 0.0, -5.0)

    _step(m, d, 0.5, press)
    depth = z0 - d.xpos[cap][2]
    assert pb.PRESS_DEPTH <= depth <= pb.TRAVEL + 5e-4  # latched, and stopped by its travel
    d.xfrc_applied[cap] = 0.0
    _step(m, d, 0.5)
    assert abs(d.xpos[cap][2] - z0) < 5e-4
    _step(m, d, 0.5, lambda: d.xfrc_applied.__setitem__((cap, slice(0, 3)), (0.0, 0.0, -1.0)))
    assert abs(d.xpos[cap][2] - z0) < 5e-4  # 1 N does not overcome the preload


def test_the_tight_lid_lifts_the_jar_with_it(dual_model):
    task, inst, m, d = _scene(dual_model, "lift_lid")
    lid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "lid")
    jar = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "jar")
    _step(m, d, 0.3)  # the lid settles onto the jar (it is sampled 1 mm above it)
    z_jar = d.xpos[jar][2]
    lift = (m.body_subtreemass[lid] + m.body_subtreemass[jar]) * 9.81 + 2.0

    def pull():
        d.xfrc_applied[lid, :3] = (0.0, 0.0, lift)

    _step(m, d, 0.3, pull)
    assert d.xpos[jar][2] - z_jar > 0.01  # stuck: the jar came up with the lid


def test_export_mjcf_writes_a_loadable_scene(tmp_path, capsys):
    out = tmp_path / "drawer.xml"
    assert main(["tasks", "export-mjcf", "--task", "put_item_in_drawer", "--seed", "3", str(out)]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)}
    assert "drawer_slide" in names and "left_joint1" in names
    assert main(["tasks", "export-mjcf", "--task", "nope", str(out)]) == 2
    assert main(["tasks", "export-mjcf", "--task", "lift_tray", str(tmp_path / "missing" / "x.xml")]) == 2
