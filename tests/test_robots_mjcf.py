"""The generated MJCF (robots/dual_xarm6.xml) against the URDF and the description's tables."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

import robots
from robots import mjcf
from robots import xarm6_description as D

XML = robots.HERE / "dual_xarm6.xml"
LINKS = [f"{s}_{link}" for s in ("left", "right") for link in D.LINKS[1:]]
SITES = [f"{s}_{f}" for s in ("left", "right") for f in ("link_eef", "tcp")]


@pytest.fixture(scope="module")
def mj():
    m = mujoco.MjModel.from_xml_path(str(XML))
    return m, mujoco.MjData(m)


@pytest.fixture(scope="module")
def pin_model():
    model = pin.buildModelFromUrdf(str(robots.HERE / "dual_xarm6.urdf"))
    return model, model.createData()


def _arm_qpos(m, q12: np.ndarray) -> np.ndarray:
    qpos = np.zeros(m.nq)
    for k, side in enumerate(("left", "right")):
        for i, j in enumerate(D.JOINTS):
            qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_{j.name}")]] = q12[6 * k + i]
    return qpos


def _pin_q(model, q12):
    q = pin.neutral(model)
    for k, side in enumerate(("left", "right")):
        for i, j in enumerate(D.JOINTS):
            q[model.joints[model.getJointId(f"{side}_{j.name}")].idx_q] = q12[6 * k + i]
    return q


def test_mjcf_and_urdf_agree_on_forward_kinematics(mj, pin_model):
    m, d = mj
    model, data = pin_model
    lower = np.array([j.lower for j in D.JOINTS] * 2)
    upper = np.array([j.upper for j in D.JOINTS] * 2)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(50):
        q12 = rng.uniform(lower, upper)
        d.qpos[:] = _arm_qpos(m, q12)
        mujoco.mj_kinematics(m, d)
        pin.framesForwardKinematics(model, data, _pin_q(model, q12))
        for name in LINKS + SITES:
            M = data.oMf[model.getFrameId(name)]
            if name in SITES:
                i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
                p, R = d.site_xpos[i], d.site_xmat[i].reshape(3, 3)
            else:
                i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
                p, R = d.xpos[i], d.xmat[i].reshape(3, 3)
            worst = max(worst, np.abs(p - M.translation).max(), np.abs(R - M.rotation).max())
    assert worst < 1e-6, worst


def test_every_collision_primitive_is_a_geom_of_the_same_size(mj, dual_model):
    m, _ = mj
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(m.ngeom)}
    robot = {g.name for g in dual_model.geom_model.geometryObjects if not g.name.startswith("table")}
    assert robot <= names, sorted(robot - names)
    for g in dual_model.geom_model.geometryObjects:
        if g.name not in names:
            continue
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g.name)
        shape = g.geometry
        if hasattr(shape, "halfLength") and hasattr(shape, "radius"):  # capsule: radius, half length
            np.testing.assert_allclose(m.geom_size[i][:2], [shape.radius, shape.halfLength], atol=1e-12)
        elif hasattr(shape, "halfSide"):
            np.testing.assert_allclose(m.geom_size[i], shape.halfSide, atol=1e-12)


def test_masses_are_the_published_ones_and_inertias_physical(mj):
    m, _ = mj
    for side in ("left", "right"):
        for link in D.LINKS[1:]:
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{link}")
            assert m.body_mass[b] == pytest.approx(D.LINK_MASSES[link])
            I = m.body_inertia[b]  # principal moments: positive and satisfying the triangle inequality
            assert np.all(I > 0) and np.all(I.sum() - 2 * I >= -1e-12)


def test_the_arms_hold_a_configuration_under_gravity(mj):
    m, _ = mj
    d = mujoco.MjData(m)
    home = np.array([0.0, -0.6, -0.9, 0.0, 1.5, 0.0] * 2)
    d.qpos[:] = _arm_qpos(m, home)
    d.ctrl[:12] = home
    for _ in range(int(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    arm = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{s}_{j.name}")]
           for s in ("left", "right") for j in D.JOINTS]
    assert np.abs(d.qpos[arm] - home).max() < 1e-3


def _pad_gap(m, d, side):
    g1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_finger1_box")
    g2 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_finger2_box")
    return np.linalg.norm(d.geom_xpos[g1] - d.geom_xpos[g2]) - 2 * m.geom_size[g1][1]


@pytest.mark.parametrize("openness, gap", [(1.0, D.GRIPPER_MAX_OPENING), (0.5, D.GRIPPER_MAX_OPENING / 2)])
def test_the_gripper_opens_to_its_stroke(mj, openness, gap):
    m, _ = mj
    d = mujoco.MjData(m)
    d.ctrl[12:] = mjcf.gripper_ctrl(openness)
    for _ in range(int(0.5 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    for side in ("left", "right"):
        assert _pad_gap(m, d, side) == pytest.approx(gap, abs=5e-4)


def test_a_closed_gripper_holds_a_block_by_friction_while_the_arm_lifts():
    """A 200 g, 4 cm block on a pedestal at the left TCP: close, lift 10 cm in 1 s; the block
    follows the TCP (friction of the force-limited pads), the actuator's force is at its limit."""
    home = np.array([0.0, -0.45, -0.96, 0.0, 1.41, 0.0] * 2)
    m0 = mujoco.MjModel.from_xml_path(str(XML))
    d0 = mujoco.MjData(m0)
    d0.qpos[:] = _arm_qpos(m0, home)
    mujoco.mj_kinematics(m0, d0)
    tcp = d0.site_xpos[mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_SITE, "left_tcp")].copy()
    R = d0.site_xmat[mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_SITE, "left_tcp")].reshape(3, 3)
    half = np.array([0.015, 0.02, 0.015])  # 4 cm across the pads (the TCP's y axis)
    quat = mjcf.quat_wxyz(R)
    top = tcp[2] - half[2]
    extra = (f'<body name="block" pos="{mjcf.fmt(tcp)}" quat="{mjcf.fmt(quat)}"><freejoint/>'
             f'<geom type="box" size="{mjcf.fmt(half)}" mass="0.2" friction="1 0.01 0.0002"/></body>'
             f'<geom name="pedestal" type="box" size="0.03 0.03 {top / 2:.6f}" '
             f'pos="{tcp[0]:.6f} {tcp[1]:.6f} {top / 2:.6f}"/>')
    xml = XML.read_text().replace("  </worldbody>", f"    {extra}\n  </worldbody>")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qpos[:16] = _arm_qpos(m0, home)
    d.ctrl[:12] = home
    dt = m.opt.timestep
    block = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "block")
    d.ctrl[12] = mjcf.gripper_ctrl(0.0)  # left closes
    for _ in range(int(0.5 / dt)):
        mujoco.mj_step(m, d)
    act = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "left_gripper")
    assert abs(d.actuator_force[act]) == pytest.approx(mjcf.GRIP_FORCE, rel=1e-3)  # squeezing, force-limited
    assert _pad_gap(m, d, "left") == pytest.approx(2 * half[1], abs=2e-3)  # stopped by the block

    # lift: joint 2 and 3 move the TCP up; the offset between the TCP and the block stays
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "left_tcp")
    offset0 = d.xpos[block] - d.site_xpos[site]
    start = d.site_xpos[site].copy()
    target = home.copy()
    target[1:3] += (-0.08, -0.12)
    for k in range(int(1.0 / dt)):
        s = min(1.0, (k + 1) * dt / 0.8)
        d.ctrl[:12] = home + (target - home) * (3 * s * s - 2 * s ** 3)
        mujoco.mj_step(m, d)
    for _ in range(int(0.3 / dt)):
        mujoco.mj_step(m, d)
    rise = d.site_xpos[site][2] - start[2]
    assert rise > 0.05, rise
    slip = np.linalg.norm(d.xpos[block] - d.site_xpos[site] - offset0)
    assert slip < 0.005, slip
