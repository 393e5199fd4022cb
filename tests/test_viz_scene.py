"""viz: the robot, the scene, shapes and the RoTri triangle give the right meshcat tree.

Everything is read back from the viewer's scene tree (the same data the static page
replays), so these pin what a browser draws: node paths, world transforms, vertices.
"""

import coal
import numpy as np
import pinocchio as pin
import pytest

from rotri_exec.exceptions import InvalidInput, ShapeError
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.state import RobotState
from rotri_exec.types import Scene
from rotri_exec.viz import (
    offline_viewer,
    scene_nodes,
    scene_paths,
    show_robot,
    show_rotri_triangle,
    show_scene,
)
from rotri_exec.viz.held import object_trajectories
from rotri_exec.viz.overlays import rotri_placements
from rotri_exec.viz.placements import matrix
from rotri_exec.viz.shapes import capsule_mesh, segment_matrix, tube_mesh
from rotri_exec.viz.viewer import node_matrix


def vertices(node: dict) -> np.ndarray:
    """[V, 3] float32 vertices of a lowered TriangularMeshGeometry node."""
    attr = node["object"]["object"]["geometries"][0]["data"]["attributes"]["position"]
    return np.frombuffer(attr["array"].data, np.float32).reshape(-1, 3).astype(float)


def world(nodes: dict, path: str) -> np.ndarray:
    """Compose the transforms from below /meshcat down to ``path`` (as three.js does)."""
    T = np.eye(4)
    parts = path.strip("/").split("/")
    for k in range(1, len(parts) + 1):
        M = node_matrix(nodes["/meshcat/" + "/".join(parts[:k])])
        if M is not None:
            T = T @ M
    return T


@pytest.fixture
def vis():
    return offline_viewer()


def test_robot_tree_has_every_primitive_at_its_placement(vis, dual_model):
    q = dual_model.home + np.linspace(-0.3, 0.3, 12)
    show_robot(vis, dual_model, q)
    nodes = scene_nodes(vis)
    geoms = dual_model.geom_model.geometryObjects
    names = [g.name for g in geoms][:dual_model.n_robot_geoms]
    assert len(names) == 28 and "table" not in names
    assert {f"/robot/{n}" for n in names} == {p for p in scene_paths(vis) if p.startswith("/robot/")}
    # independent placement: pinocchio's own geometry placements for the same q
    data, gdata = dual_model.model.createData(), pin.GeometryData(dual_model.geom_model)
    pin.updateGeometryPlacements(dual_model.model, data, dual_model.geom_model, gdata, q)
    for i, n in enumerate(names):
        np.testing.assert_allclose(world(nodes, f"robot/{n}"), gdata.oMg[i].homogeneous, atol=1e-12)
    # a capsule's mesh lies on its coal surface: distance to the segment = radius
    i = names.index("left_link3_capsule1")
    cap = geoms[i].geometry
    V = vertices(nodes["/meshcat/robot/left_link3_capsule1"])
    z = np.clip(V[:, 2], -cap.halfLength, cap.halfLength)
    d = np.linalg.norm(V - np.stack([0 * z, 0 * z, z], 1), axis=1)
    np.testing.assert_allclose(d, cap.radius, atol=1e-6)
    # boxes: the gripper body has coal's full extents
    box = nodes["/meshcat/robot/left_gripper_body_box"]["object"]["object"]["geometries"][0]
    j = names.index("left_gripper_body_box")
    np.testing.assert_allclose([box["width"], box["height"], box["depth"]], 2 * geoms[j].geometry.halfSide)


def test_skeleton_runs_through_the_joint_origins(vis, dual_model):
    q = dual_model.home
    show_robot(vis, dual_model, q, collision=False)
    nodes = scene_nodes(vis)
    assert not any(p.startswith("/robot/left_link") for p in scene_paths(vis))
    st = RobotState(dual_model, q)
    frames = ["right_link_base"] + [f"right_link{k}" for k in range(1, 7)] + ["right_tcp"]
    for k in range(len(frames) - 1):
        W = world(nodes, f"robot/skeleton/right/{k}")
        # the unit rod runs from (0,0,0) to (1,0,0); a zero-length link keeps 1 um
        np.testing.assert_allclose(W @ [0, 0, 0, 1], np.append(st.frame_placement(frames[k])[:3, 3], 1), atol=1e-9)
        np.testing.assert_allclose(W @ [1, 0, 0, 1], np.append(st.frame_placement(frames[k + 1])[:3, 3], 1),
                                   atol=2e-6)


def test_scene_table_and_objects(vis, dual_model):
    scene = Scene.from_dict({"objects": [
        {"name": "tray", "shape": {"type": "box", "size": [0.3, 0.2, 0.03]}, "pose": [0.45, 0, 0.015, 0, 0, 0, 1]},
        {"name": "can", "shape": {"type": "cylinder", "radius": 0.03, "length": 0.12},
         "pose": [0.4, 0.2, 0.06, 0, 0, 0.3826834, 0.9238795]}]})
    show_scene(vis, dual_model, scene)
    nodes = scene_nodes(vis)
    assert {"/scene/table", "/scene/objects/tray", "/scene/objects/can/shape"} <= scene_paths(vis)
    tbl = dual_model.scene_data["table"]
    np.testing.assert_allclose(world(nodes, "scene/table"), pose_to_matrix(np.array(tbl["pose"])), atol=1e-12)
    g = nodes["/meshcat/scene/table"]["object"]["object"]["geometries"][0]
    np.testing.assert_allclose([g["width"], g["height"], g["depth"]], tbl["size"])
    # a three.js cylinder runs along its y: the drawn axis must be the object's z
    W = world(nodes, "scene/objects/can/shape")
    Rz = pose_to_matrix(scene.object("can").pose)[:3, 2]
    np.testing.assert_allclose(W[:3, 1], Rz, atol=1e-6)


def test_default_scene_is_the_robots(vis, dual_model):
    drawn = show_scene(vis, dual_model)
    assert drawn.names == tuple(o["name"] for o in dual_model.scene_data["objects"])
    assert "/scene/objects/tray" in scene_paths(vis)


@pytest.mark.parametrize("seed", range(5))
def test_rotri_triangle_maps_onto_the_three_points(seed):
    rng = np.random.default_rng(seed)
    L, R, O = rng.normal(size=(3, 3)) * 0.4
    P = rotri_placements(L, R, O)
    # every node must be a rotation times a positive diagonal scale (three.js decomposes exactly)
    for path in ("rotri/triangle", "rotri/triangle/face"):
        M = matrix(P[path])[:3, :3]
        s = np.linalg.norm(M, axis=0)
        Rn = M / s
        np.testing.assert_allclose(Rn.T @ Rn, np.eye(3), atol=1e-9)
        assert np.linalg.det(Rn) > 0 and np.all(s > 0)
    W = matrix(P["rotri/triangle"]) @ matrix(P["rotri/triangle/face"])
    for unit, target in (([0, 0, 0], L), ([1, 0, 0], R), ([0, 1, 0], O)):
        np.testing.assert_allclose((W @ [*unit, 1])[:3], target, atol=1e-9)
    for name, (a, b) in {"left_right": (L, R), "left_object": (L, O), "right_object": (R, O)}.items():
        E = matrix(P[f"rotri/edges/{name}"])
        np.testing.assert_allclose((E @ [0, 0, 0, 1])[:3], a, atol=1e-9)
        np.testing.assert_allclose((E @ [1, 0, 0, 1])[:3], b, atol=1e-9)


def test_rotri_triangle_tree(vis):
    show_rotri_triangle(vis, [0.3, 0.2, 0.3], [0.3, -0.2, 0.3], [0.45, 0.0, 0.05, 0, 0, 0, 1])
    paths = scene_paths(vis)
    assert {"/rotri/triangle/face", "/rotri/edges/left_right", "/rotri/vertices/object"} <= paths
    nodes = scene_nodes(vis)
    W = world(nodes, "rotri/triangle/face")
    V = vertices(nodes["/meshcat/rotri/triangle/face"])
    got = (W @ np.c_[V, np.ones(3)].T).T[:, :3]
    np.testing.assert_allclose(got, [[0.3, 0.2, 0.3], [0.3, -0.2, 0.3], [0.45, 0.0, 0.05]], atol=1e-6)


def test_segment_and_tube_geometry():
    a, b = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.5, -0.1])
    T, s = segment_matrix(a, b)
    M = T @ np.diag([*s, 1.0])
    np.testing.assert_allclose((M @ [1, 0, 0, 1])[:3], b, atol=1e-12)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    pts = np.stack([np.linspace(0, 1, 7), np.sin(np.linspace(0, 3, 7)), np.zeros(7)], 1)
    tube = tube_mesh(pts, 0.01, sides=6)
    V = tube.vertices.reshape(7, 6, 3)
    np.testing.assert_allclose(np.linalg.norm(V - pts[:, None].astype(np.float32), axis=-1), 0.01, atol=1e-6)
    with pytest.raises(InvalidInput):
        tube_mesh(pts[:1], 0.01)
    with pytest.raises(InvalidInput):
        capsule_mesh(-0.01, 0.1)


def test_held_object_follows_its_gripper_until_it_opens(dual_model):
    scene = Scene.from_dict({"objects": [{"name": "tray", "shape": {"type": "box", "size": [0.3, 0.2, 0.03]},
                                          "pose": [0.45, 0, 0.2, 0, 0, 0, 1]}], "held": {"left": "tray"}})
    N = 6
    tcp = np.zeros((N, 2, 7))
    tcp[:, :, 6] = 1.0
    tcp[:, 0, :3] = np.stack([0.4 + 0.02 * np.arange(N), np.full(N, 0.1), np.full(N, 0.3)], 1)
    tcp[:, 1, :3] = [0.4, -0.3, 0.3]
    grip = np.zeros((N, 2))
    grip[4:, 0] = 1.0  # the left gripper opens at step 4
    poses, holder = object_trajectories(scene, tcp, grip)
    rel = poses["tray"][:, :3] - tcp[:, 0, :3]
    np.testing.assert_allclose(rel[:4], np.repeat(rel[:1], 4, 0), atol=1e-12)  # rigid while held
    np.testing.assert_allclose(poses["tray"][4:, :3], np.repeat(poses["tray"][3:4, :3], 2, 0))  # released
    assert holder[:4, 0].tolist() == [0] * 4 and holder[4:, 0].tolist() == [-1, -1]


def test_closing_gripper_grasps_a_free_object_in_reach():
    scene = Scene.from_dict({"objects": [{"name": "cube", "shape": {"type": "box", "size": [0.04, 0.04, 0.04]},
                                          "pose": [0.5, -0.1, 0.02, 0, 0, 0, 1]}]})
    N = 5
    tcp = np.zeros((N, 2, 7))
    tcp[..., 6] = 1.0
    tcp[:, 0, :3] = [0.3, 0.3, 0.3]
    tcp[:, 1, :3] = np.stack([np.full(N, 0.5), np.full(N, -0.1), 0.02 + 0.05 * np.arange(N)], 1)
    grip = np.ones((N, 2))
    grip[1:, 1] = 0.0  # right closes at step 1 on the cube (TCP at its centre + 5 cm)
    poses, holder = object_trajectories(scene, tcp, grip)
    assert holder[:, 0].tolist() == [-1, 1, 1, 1, 1]
    np.testing.assert_allclose(poses["cube"][1:, 2] - tcp[1:, 1, 2], -0.05, atol=1e-12)
    # the left gripper closing far away grasps nothing
    grip2 = np.ones((N, 2))
    grip2[1:, 0] = 0.0
    _, holder2 = object_trajectories(scene, tcp, grip2)
    assert np.all(holder2 == -1)


def test_bad_shapes_are_typed_errors(vis, dual_model):
    from rotri_exec.viz import show_keyposes, show_paths

    with pytest.raises(ShapeError):
        show_paths(vis, proposed=np.zeros((5, 3)))
    with pytest.raises(ShapeError):
        show_keyposes(vis, np.zeros((2, 7)))
    with pytest.raises(ShapeError):
        show_robot(vis, dual_model, np.zeros(11))
    assert isinstance(dual_model.geom_model.geometryObjects[4].geometry, coal.Capsule)
