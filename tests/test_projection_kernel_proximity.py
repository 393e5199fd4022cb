"""The projection's compiled proximity source against the Coal-based one it replaces.

KernelProximity must give the same close pairs (names, distances, allowed touches) as
HybridProximity / RobotProximity, with and without held objects, and distance gradients
equal to Pinocchio's point Jacobians at the same witness points.
"""

import numpy as np
import pinocchio as pin
import pytest

from rotri_exec.checks import CheckConfig
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.projection import RobotProximity, TrajectoryState
from rotri_exec.projection.cases import graze_case
from rotri_exec.projection.kernel_proximity import KernelProximity
from rotri_exec.projection.proximity import distance_gradient, make_proximity
from rotri_exec.types import Scene, SceneObject, Shape


def _scene(dual_model):
    tcp = dual_model.tcp_poses(dual_model.home)
    box = SceneObject("box", Shape("box", (0.12, 0.1, 0.06)), np.array([tcp[0, 0], 0.15, 0.2, 0, 0, 0, 1.0]))
    can = SceneObject("can", Shape("cylinder", (0.03, 0.1)), np.array([tcp[1, 0], tcp[1, 1], tcp[1, 2] - 0.12,
                                                                       0, 0, 0, 1.0]))
    return Scene((box, can))


def _as_dict(pairs):
    return {(p.name_a, p.name_b): (p.distance, p.allowance) for p in pairs}


def _same_pairs(ref, fast, Q, held, threshold):
    """The kernel source's pairs of each configuration equal the reference's: the same pairs, the
    same distances to 1e-6, the same allowances; yields each configuration's pairs."""
    got = fast.nearest_pairs_batch(Q, None if held is None else [held] * len(Q), threshold)
    for q, g in zip(Q, got):
        want = _as_dict(ref.nearest_pairs(q, held, threshold))
        have = _as_dict(g)
        assert set(have) == set(want)
        for k, (d, allow) in want.items():
            assert abs(have[k][0] - d) < 1e-6, k
            assert have[k][1] == allow
        yield have


@pytest.mark.parametrize("with_scene", [False, True])
def test_same_pairs_and_distances_as_the_coal_source(dual_model, rng, with_scene):
    scene = _scene(dual_model) if with_scene else None
    robot = RobotProximity(dual_model)
    ref = make_proximity(dual_model, scene, robot=robot)
    fast = KernelProximity(robot, CollisionWorld(dual_model, scene))
    Q = dual_model.home + rng.normal(0, 0.3, (40, 12))
    n_pairs = n_obj = 0
    for want in _same_pairs(ref, fast, Q, None, 0.04):
        n_pairs += len(want)
        n_obj += sum("box" in k or "can" in k for k in want)
    assert n_pairs > 0
    assert n_obj > 0 or not with_scene


def test_held_object_pairs_follow_the_grasp_semantics(dual_model, rng):
    """A held box: no pairs with the holding hand; the other arm, the table and the free
    object are checked against it; the same pairs and distances as the hybrid source."""
    scene = _scene(dual_model)
    robot = RobotProximity(dual_model)
    ref = make_proximity(dual_model, scene, robot=robot)
    fast = KernelProximity(robot, CollisionWorld(dual_model, scene))
    T_tcp_obj = np.eye(4)
    T_tcp_obj[2, 3] = 0.05
    held = {"left": ("box", T_tcp_obj), "right": None}
    Q = dual_model.home + rng.normal(0, 0.3, (40, 12))
    seen_box = 0
    for have in _same_pairs(ref, fast, Q, held, 0.06):
        assert not any("box" in k and ("left_finger" in k[0] or "left_gripper" in k[0]) for k in have)
        seen_box += sum("box" in k for k in have)
    assert seen_box > 0


def test_batched_gradients_equal_pinocchio_point_jacobians(dual_model):
    """pair_gradients (joint axes and origins) == n^T (J_p(b) - J_p(a)) from Pinocchio,
    also on a grazing (penetrating) configuration and through TrajectoryState."""
    graze = graze_case(dual_model, T=9, penetration=0.005)
    q = graze.traj.q[graze.info["contact_step"]]
    robot = RobotProximity(dual_model)
    fast = KernelProximity(robot, CollisionWorld(dual_model, None, CheckConfig()))
    pairs = list(fast.nearest_pairs(q, None, 0.05))
    assert any(p.distance < 0 for p in pairs) and any(p.distance > 0 for p in pairs)
    got = fast.pair_gradients(pairs)
    data = dual_model.model.createData()
    pin.computeJointJacobians(dual_model.model, data, q)
    pin.updateFramePlacements(dual_model.model, data)
    want = np.array([distance_gradient(dual_model.model, data, p) for p in pairs])
    np.testing.assert_allclose(got, want, atol=1e-9)
    # the state's batched rows equal each sample's own gradient
    st = TrajectoryState(dual_model, fast, trigger=0.05).update(graze.traj.q)
    items = [(s, k) for s in st.samples for k in range(len(s.distance))]
    assert items
    rows = st.pair_gradients(items)
    np.testing.assert_allclose(rows, np.array([s.gradient[k] for s, k in items]), atol=1e-12)


def test_gradient_of_a_held_object_pair_matches_finite_differences(dual_model, rng):
    """A held object moves with its TCP: its pairs' gradients act on the holding arm's joints."""
    scene = _scene(dual_model)
    world = CollisionWorld(dual_model, scene)
    fast = KernelProximity(RobotProximity(dual_model), world)
    T_tcp_obj = np.eye(4)
    T_tcp_obj[2, 3] = 0.05
    held = {"left": ("box", T_tcp_obj), "right": None}
    checked = 0
    for _ in range(30):
        q = dual_model.home + rng.normal(0, 0.3, 12)
        pairs = [p for p in fast.nearest_pairs(q, held, 0.1) if p.name_b == "box" or p.name_a == "box"]
        pairs = [p for p in pairs if p.distance > 0.005]  # unique witnesses (free, not touching)
        if not pairs:
            continue
        g = fast.pair_gradients(pairs)
        eps = 1e-6
        for k, p in enumerate(pairs):
            fd = []
            for e in np.eye(12):
                d = [next(x.distance for x in fast.nearest_pairs(q + s * eps * e, held, 1.0)
                          if (x.name_a, x.name_b) == (p.name_a, p.name_b)) for s in (1, -1)]
                fd.append((d[0] - d[1]) / (2 * eps))
            np.testing.assert_allclose(g[k], fd, atol=2e-4)
            checked += 1
        if checked >= 4:
            break
    assert checked > 0



def test_penetrating_parallel_faces_take_the_patch_centroid_as_witness():
    """Two boxes face to face: the witness is the centre of the overlap of the two faces
    (EPA returns one point of the patch, which one depends on its iterations)."""
    from rotri_exec.projection.kernel_proximity import _face_patch_centroid

    Wa = np.hstack([np.eye(3), [[0.0], [0.0], [0.0]]])
    Wb = np.hstack([np.eye(3), [[0.05], [0.02], [0.19]]])  # 1 cm into a's top face, shifted in x and y
    ha, hb = np.array([0.1, 0.1, 0.1]), np.array([0.1, 0.1, 0.1])
    n = np.array([0.0, 0.0, 1.0])
    c = _face_patch_centroid(Wa, ha, Wb, hb, np.array([0.07, -0.09, 0.1]), n)
    # overlap in x: [-0.05, 0.1], in y: [-0.08, 0.1] -> centre (0.025, 0.01) on a's top face
    np.testing.assert_allclose(c, [0.025, 0.01, 0.1], atol=1e-12)
    # a tilted box: no parallel faces, EPA's witness stays
    t = 0.3
    R = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    assert _face_patch_centroid(Wa, ha, np.hstack([R, [[0.0], [0.0], [0.19]]]), hb, np.zeros(3), n) is None
    # faces parallel but side by side: no overlap in an area
    Wc = np.hstack([np.eye(3), [[0.5], [0.0], [0.19]]])
    assert _face_patch_centroid(Wa, ha, Wc, hb, np.zeros(3), n) is None
