"""Ray-cast rendering agrees with geometry: known depths, masks on the right surfaces, round trips."""

import coal
import numpy as np
import pinocchio as pin
import pytest

from rotri_exec.spatial import matrix_to_pose, pose_to_matrix, quat_exp
from rotri_exec.tasks.base import box, cylinder, sphere
from rotri_exec.tasks.camera import Camera, default_cameras, look_at
from rotri_exec.tasks.observations import fuse
from rotri_exec.tasks.render import (
    BOX,
    CAPSULE,
    Primitive,
    SceneRenderer,
    depth_to_points,
    render,
    shape_primitive,
)


def down_camera(height=1.0, size=64, fov=0.8727):  # 50 deg
    return Camera("c", size, size, fov, "world", matrix_to_pose(look_at((0, 0, height), (0, 0, 0), up=(1, 0, 0))))


def T(xyz, rotvec=(0, 0, 0)):
    return pose_to_matrix(np.concatenate([xyz, quat_exp(np.asarray(rotvec, float))]))


def test_depth_of_a_box_face_at_a_known_distance():
    cam = down_camera(1.0)
    prim = shape_primitive(box(0.2, 0.2, 0.2), T((0, 0, 0.1)), 5, (1, 0, 0))  # top face at z = 0.2
    f = render(cam, cam.cam_to_world(), [prim])
    c = cam.width // 2
    assert f.depth[c, c] == pytest.approx(0.8, abs=1e-6)
    # every pixel that hits the top face sees the same z-depth (a plane facing the camera)
    face = f.seg == 5
    assert np.allclose(f.depth[face], 0.8, atol=1e-6)
    # the face's footprint: pixels whose ray at depth 0.8 lands inside |x|, |y| <= 0.1 are hits
    pts, idx = depth_to_points(cam, np.full((cam.height, cam.width), 0.8, np.float32), cam.cam_to_world())
    inside = np.all(np.abs(pts[:, :2]) < 0.1 - 1e-3, axis=1)
    outside = np.any(np.abs(pts[:, :2]) > 0.1 + 1e-3, axis=1)
    assert face.reshape(-1)[idx[inside]].all()
    assert not face.reshape(-1)[idx[outside]].any()
    assert np.all(f.depth[~face] == 0.0) and np.all(f.seg[~face] == 0)


def test_depth_of_a_tilted_face_matches_ray_plane_intersection():
    cam = down_camera(1.0)
    R = T((0, 0, 0), (0.3, 0.0, 0.0))
    prim = Primitive(BOX, T((0, 0, 0)) @ R, (0.3, 0.3, 0.05), 3, (0, 1, 0))
    f = render(cam, cam.cam_to_world(), [prim])
    n = R[:3, 2]  # top face normal; face passes through 0.05 n
    dirs = cam.pixel_rays() @ cam.cam_to_world()[:3, :3].T
    o = cam.cam_to_world()[:3, 3]
    t = ((0.05 * n - o) @ n) / (dirs @ n)
    hit = f.seg.reshape(-1) == 3
    expected_depth = t * cam.pixel_rays()[:, 2]
    assert hit.sum() > 100
    assert np.allclose(f.depth.reshape(-1)[hit], expected_depth[hit], atol=1e-5)


@pytest.mark.parametrize("kind", ["sphere", "cylinder", "capsule"])
def test_round_primitives_nearest_point_depth(kind):
    cam = down_camera(1.0, size=65)  # odd size: the centre pixel's ray is the optical axis
    r = 0.1
    if kind == "sphere":
        prim = shape_primitive(sphere(r), T((0, 0, 0)), 4, (1, 1, 1))
        expected = 1.0 - r
    elif kind == "cylinder":  # axis along world x: the camera sees the side
        prim = shape_primitive(cylinder(r, 0.4), T((0, 0, 0), (0, np.pi / 2, 0)), 4, (1, 1, 1))
        expected = 1.0 - r
    else:  # capsule standing up: the camera sees the top cap
        prim = Primitive(CAPSULE, T((0, 0, 0)), (r, 0.15), 4, (1, 1, 1))
        expected = 1.0 - 0.15 - r
    f = render(cam, cam.cam_to_world(), [prim])
    assert f.depth[32, 32] == pytest.approx(expected, abs=1e-6)
    assert f.seg[32, 32] == 4


def test_nearer_object_occludes_and_masks_lie_on_their_objects():
    cam = down_camera(1.2, size=96)
    near = shape_primitive(box(0.1, 0.1, 0.1), T((0.03, 0.0, 0.3)), 7, (1, 0, 0))
    far = shape_primitive(box(0.3, 0.3, 0.1), T((0.0, 0.0, 0.0)), 8, (0, 0, 1))
    f = render(cam, cam.cam_to_world(), [far, near])
    pts, idx = depth_to_points(cam, f.depth, cam.cam_to_world())
    seg = f.seg.reshape(-1)[idx]
    for prim, sid in ((near, 7), (far, 8)):
        p = pts[seg == sid]
        assert len(p) > 50
        local = (p - prim.T[:3, 3]) @ prim.T[:3, :3]
        # box signed distance of every back-projected pixel is ~0: it lies on that box's surface
        q = np.abs(local) - np.asarray(prim.params)
        sdf = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0)
        assert np.abs(sdf).max() < 1e-5
    # the near box's pixels are not seen as the far box: its footprint is occluded
    assert not np.any((seg == 8) & (np.abs(pts[:, 0] - 0.03) < 0.04) & (np.abs(pts[:, 1]) < 0.04))


def test_robot_pixels_lie_on_the_robot_collision_geometry(dual_model):
    """Every pixel segmented as an arm back-projects onto one of that arm's capsules or boxes."""
    ren = SceneRenderer(dual_model, [])
    q = dual_model.home
    cams = default_cameras(64)
    frames = ren.render_all(cams, q, dual_model.tcp_poses(q), [])
    data = dual_model.model.createData()
    gdata = pin.GeometryData(dual_model.geom_model)
    pin.forwardKinematics(dual_model.model, data, q)
    pin.updateGeometryPlacements(dual_model.model, data, dual_model.geom_model, gdata)
    geoms = [(i, g) for i, g in enumerate(dual_model.geom_model.geometryObjects) if g.name != "table"]
    n_checked = 0
    for cam in cams:
        fr = frames[cam.name]
        pts, idx = depth_to_points(cam, fr.depth, fr.cam_to_world)
        seg = fr.seg.reshape(-1)[idx]
        for arm, sid in (("left", 2), ("right", 3)):
            p = pts[seg == sid]
            if not len(p):
                continue
            best = np.full(len(p), np.inf)
            for i, g in geoms:
                if dual_model.arm_of(dual_model.link_of(i)) != arm:
                    continue
                M = gdata.oMg[i].homogeneous
                local = (p - M[:3, 3]) @ M[:3, :3]
                geo = g.geometry
                if isinstance(geo, coal.Capsule):
                    z = np.clip(local[:, 2], -geo.halfLength, geo.halfLength)
                    d = np.linalg.norm(local - np.stack([0 * z, 0 * z, z], 1), axis=1) - geo.radius
                else:
                    qq = np.abs(local) - np.asarray(geo.halfSide)
                    d = np.linalg.norm(np.maximum(qq, 0), axis=1) + np.minimum(qq.max(1), 0)
                best = np.minimum(best, np.abs(d))
            assert best.max() < 1e-5, f"{cam.name}: {arm} pixel off its geometry by {best.max()}"
            n_checked += len(p)
    assert n_checked > 200


def test_intrinsics_and_extrinsics_project_points_back_to_their_pixels():
    cam = Camera("c", 40, 30, np.deg2rad(60), "world", matrix_to_pose(look_at((0.8, 0.3, 0.6), (0, 0, 0))))
    prim = shape_primitive(box(0.4, 0.4, 0.2), T((0, 0, 0)), 9, (1, 1, 1))
    f = render(cam, cam.cam_to_world(), [prim])
    pts, idx = depth_to_points(cam, f.depth, cam.cam_to_world())
    W2C = np.linalg.inv(cam.cam_to_world())
    pc = pts @ W2C[:3, :3].T + W2C[:3, 3]
    uv = (pc @ cam.K.T)[:, :2] / pc[:, 2:3]
    v, u = np.divmod(idx, cam.width)
    assert np.allclose(uv[:, 0], u + 0.5, atol=1e-3) and np.allclose(uv[:, 1], v + 0.5, atol=1e-3)


def test_wrist_camera_moves_with_its_tcp_and_fused_cloud_is_cropped(dual_model):
    cams = default_cameras(32)
    tcp = dual_model.tcp_poses(dual_model.home)
    wrist = cams[1]
    M = wrist.cam_to_world(tcp)
    assert np.allclose(M, pose_to_matrix(tcp[0]) @ pose_to_matrix(wrist.offset))
    moved = tcp.copy()
    moved[0, 0] += 0.1
    assert np.allclose(wrist.cam_to_world(moved)[:3, 3], M[:3, 3] + [0.1, 0, 0])
    ren = SceneRenderer(dual_model, [])
    frames = ren.render_all(cams, dual_model.home, tcp, [])
    xyz, rgb, seg = fuse(cams, frames)
    assert len(xyz) > 100 and xyz[:, 0].min() >= 0.0 and xyz[:, 0].max() <= 0.9 and xyz[:, 2].min() >= -0.005
    assert rgb.dtype == np.uint8 and set(np.unique(seg)) <= {1, 2, 3}
