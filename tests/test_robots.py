"""The robot description: generated files, joint table, collision geometry, pairs."""

import math
import xml.etree.ElementTree as ET

import coal
import numpy as np
import pinocchio as pin
import pytest

import robots
from robots import generate
from robots import xarm6_description as xd
from rotri_exec.model import DualArmModel, count_urdf_collisions


def test_committed_files_match_generator():
    for name, text in generate.default_files().items():
        assert (robots.HERE / name).read_text() == text, f"robots/{name} is stale: run python -m robots.generate"


def test_single_arm_fk_at_zero_flange_position_and_z_down():
    desc = robots.load("xarm6")
    model = pin.buildModelFromUrdf(str(desc.urdf_path))
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(6))
    M = data.oMf[model.getFrameId("link_eef")]
    np.testing.assert_allclose(M.translation, [0.207, 0.0, 0.112], atol=1e-12)
    np.testing.assert_allclose(M.rotation[:, 2], [0, 0, -1], atol=1e-12)
    tcp = data.oMf[model.getFrameId("tcp")].translation
    np.testing.assert_allclose(tcp, [0.207, 0.0, 0.112 - 0.172], atol=1e-12)


def test_dual_model_names_limits_and_frames(dual_model):
    desc = dual_model.description
    assert desc.joint_names == tuple(f"{a}_joint{i}" for a in ("left", "right") for i in range(1, 7))
    assert dual_model.model.nq == 12
    for arm in ("left", "right"):
        for f in ["link_base", *[f"link{i}" for i in range(1, 7)], "link_eef", "tcp"]:
            assert dual_model.model.existFrame(f"{arm}_{f}")
    lo = np.array([j.lower for j in xd.JOINTS] * 2)
    up = np.array([j.upper for j in xd.JOINTS] * 2)
    np.testing.assert_allclose(dual_model.lower, lo)
    np.testing.assert_allclose(dual_model.upper, up)
    np.testing.assert_allclose(desc.lower, lo)
    np.testing.assert_allclose(dual_model.velocity, np.full(12, math.pi))


def test_every_collision_primitive_is_loaded(dual_model):
    urdf = dual_model.description.urdf_path
    n_urdf = count_urdf_collisions(urdf)
    n_table = 1
    assert n_urdf == 2 * (len(xd.CAPSULES_AT_ZERO) + len(xd.GRIPPER_BOXES))
    assert len(dual_model.geom_model.geometryObjects) == n_urdf + n_table
    geoms = dual_model.geom_model.geometryObjects
    n_caps = sum(isinstance(g.geometry, coal.Capsule) for g in geoms)
    n_box = sum(isinstance(g.geometry, coal.Box) for g in geoms)
    assert n_caps == 2 * len(xd.CAPSULES_AT_ZERO)
    assert n_box == 2 * len(xd.GRIPPER_BOXES) + n_table
    assert not any(isinstance(g.geometry, coal.Cylinder) for g in geoms)


def test_capsule_end_points_at_zero_match_the_table(dual_model):
    """Each capsule's segment, placed by pinocchio at q = 0, lies where the table says."""
    from rotri_exec.state import RobotState

    state = RobotState(dual_model, np.zeros(12))
    base = dual_model.base_placements["left"]
    caps = [g for g in dual_model.geom_model.geometryObjects
            if g.name.startswith("left_") and isinstance(g.geometry, coal.Capsule)]
    for (link, a, b, r), g in zip(xd.CAPSULES_AT_ZERO, caps):
        M = state.geom_data.oMg[dual_model.geom_model.getGeometryId(g.name)]
        h = g.geometry.halfLength
        ends = {tuple(np.round(M.act(np.array([0, 0, s * h])), 9)) for s in (-1, 1)}
        want = {tuple(np.round((base @ np.array([*p, 1.0]))[:3], 9)) for p in (a, b)}
        assert ends == want, g.name
        assert g.geometry.radius == pytest.approx(r)


def test_disabled_pairs_include_adjacent_links(dual_model):
    root = ET.parse(dual_model.description.srdf_path).getroot()
    disabled = {frozenset((e.get("link1"), e.get("link2"))) for e in root.findall("disable_collisions")}
    for arm in ("left", "right"):
        chain = [f"{arm}_link_base"] + [f"{arm}_link{i}" for i in range(1, 7)]
        for a, b in zip(chain, chain[1:]):
            assert frozenset((a, b)) in disabled
    for k in range(dual_model.n_pairs):
        a, b = dual_model.pair_links(k)
        assert frozenset((a, b)) not in disabled
    # every left link against every right link is checked
    assert len(dual_model.groups["inter_arm"].pairs) == (len(xd.CAPSULES_AT_ZERO) + 3) ** 2


def test_home_is_collision_free_and_above_table(dual_model):
    from rotri_exec.state import RobotState

    s = RobotState(dual_model)
    assert s.compute_distances().min() > 0.05
    assert np.all(s.tcp_poses()[:, 2] > 0.2)


def test_custom_base_placement_scene(tmp_path):
    import yaml

    data = yaml.safe_load(robots.DEFAULT_SCENE.read_text())
    data["bases"]["right"] = [0.0, -0.5, 0.0, 0.0, 0.0, 0.0, 1.0]
    m = DualArmModel.load(scene=data)
    np.testing.assert_allclose(m.base_placements["right"][:3, 3], [0, -0.5, 0])


def test_bad_scene_and_robot_name():
    with pytest.raises(robots.UnknownRobot, match="dual_xarm6"):
        robots.load("ur5")
    with pytest.raises(robots.SceneFileError, match="bases.right"):
        robots.load("dual_xarm6", scene={"format": "rotri-scene/1", "bases": {"left": [0] * 6 + [1]},
                                         "table": {"size": [1, 1, 1], "pose": [0] * 6 + [1]}})
