"""Every linearised term of the projection against finite differences or exact algebra."""

import numpy as np
import pinocchio as pin
import pytest

from rotri_exec.projection import (
    ClosureEquality,
    CollisionAvoidance,
    CorrectionSmoothness,
    EETracking,
    JointLimitBox,
    RobotProximity,
    TrajectoryState,
    VelocityLimit,
    closure_error,
    closure_jacobian,
)
from rotri_exec.projection.cases import graze_case
from rotri_exec.projection.proximity import distance_gradient
from rotri_exec.projection.swept import segment_samples
from rotri_exec.spatial import pose_to_matrix

EPS = 1e-6


@pytest.fixture(scope="module")
def graze(dual_model):
    return graze_case(dual_model, T=9, penetration=0.005)


def _pair_index(model, name_a, name_b):
    for k in range(model.n_pairs):
        if model.pair_names(k) == (name_a, name_b):
            return k
    raise KeyError((name_a, name_b))


def _one_sided(prox, q, k):
    """Forward and backward differences of pair k's distance: [2, 12]."""
    d0 = prox.distances(q)[k]
    fwd = np.array([(prox.distances(q + EPS * e)[k] - d0) / EPS for e in np.eye(12)])
    bwd = np.array([(d0 - prox.distances(q - EPS * e)[k]) / EPS for e in np.eye(12)])
    return np.stack([fwd, bwd])


def test_distance_gradient_matches_finite_differences(dual_model, graze):
    """grad d = n^T (J_p(b) - J_p(a)) for penetrating and free pairs (box-box, box-capsule).

    Pairs with a unique witness (capsule-capsule, capsule-box) must agree with central
    differences. Parallel box faces touch along a whole face: the witness point Coal
    (GJK/EPA) returns is one point of the patch, so the distance has kinks and the
    gradient may differ from a difference quotient by the patch size times the rotation
    rate; there the test asks for agreement within that (1 cm/rad) and the sign pattern.
    """
    prox = RobotProximity(dual_model)
    q = graze.traj.q[graze.info["contact_step"]]
    pairs = prox.nearest_pairs(q, threshold=0.03)
    assert any(p.distance < 0 for p in pairs) and any(p.distance > 0 for p in pairs)
    data = dual_model.model.createData()
    pin.computeJointJacobians(dual_model.model, data, q)
    pin.updateFramePlacements(dual_model.model, data)
    smooth = 0
    for p in pairs:
        k = _pair_index(dual_model, p.name_a, p.name_b)
        fb = _one_sided(prox, q, k)
        g = distance_gradient(dual_model.model, data, p)
        if "box" in p.name_a and "box" in p.name_b:
            assert np.all(np.abs(g - fb.mean(0)) <= 0.5 * np.abs(fb[0] - fb[1]) + 0.01), f"{p.name_a}/{p.name_b}"
        else:
            smooth += 1
            np.testing.assert_allclose(g, fb.mean(0), atol=2e-5, err_msg=f"{p.name_a}/{p.name_b}")
    assert smooth >= 2


def test_world_proximity_gradient_with_scene_object(dual_model):
    """The checks' CollisionWorld pairs (a gripper near a scene box) give the same FD agreement."""
    from rotri_exec.geometry.world import CollisionWorld
    from rotri_exec.types import Scene, SceneObject, Shape

    q = dual_model.home.copy()
    tcp = dual_model.tcp_poses(q)[0]
    box = SceneObject("box", Shape("box", (0.05, 0.05, 0.05)), np.array([tcp[0], tcp[1], tcp[2] - 0.04, 0, 0, 0, 1.0]))
    world = CollisionWorld(dual_model, Scene((box,)))
    pairs = [p for p in world.nearest_pairs(q, threshold=0.03) if "box" in (p.name_a, p.name_b)]
    assert pairs
    data = dual_model.model.createData()
    pin.computeJointJacobians(dual_model.model, data, q)
    pin.updateFramePlacements(dual_model.model, data)

    def dist(qq, p):
        for r in world.nearest_pairs(qq, threshold=0.2):
            if (r.name_a, r.name_b) == (p.name_a, p.name_b):
                return r.distance
        raise KeyError(p.name_a)

    for p in pairs:
        fd = np.array([(dist(q + EPS * e, p) - dist(q - EPS * e, p)) / (2 * EPS) for e in np.eye(12)])
        np.testing.assert_allclose(distance_gradient(dual_model.model, data, p), fd, atol=5e-5)


def test_collision_rows_of_a_substep_act_on_both_neighbours(dual_model, graze):
    """A sample at alpha between steps t and t+1: its row is -(1-alpha) grad on t, -alpha grad on t+1."""
    prox = RobotProximity(dual_model)
    c = graze.info["contact_step"]
    q = graze.traj.q
    st = TrajectoryState(dual_model, prox, trigger=0.05).update(q, [(c - 1, 0.3)])
    s = st.samples[-1]
    assert (s.t0, s.t1, s.alpha) == (c - 1, c, 0.3) and len(s.distance)
    rows = CollisionAvoidance(margin=0.002).compute_qp_inequalities(st)
    G = rows.G[-len(s.distance):]
    r = next(i for i, names in enumerate(s.pairs) if any("capsule" in n for n in names))  # a smooth pair
    k = _pair_index(dual_model, *s.pairs[r])
    for t, w in ((c - 1, 0.7), (c, 0.3)):
        fd = np.zeros(12)
        for i in range(12):
            qp, qm = q.copy(), q.copy()
            qp[t, i] += EPS
            qm[t, i] -= EPS
            sp = 0.7 * qp[c - 1] + 0.3 * qp[c]
            sm = 0.7 * qm[c - 1] + 0.3 * qm[c]
            fd[i] = (prox.distances(sp)[k] - prox.distances(sm)[k]) / (2 * EPS)
        np.testing.assert_allclose(-G[r, 12 * t:12 * t + 12], fd, atol=2e-5)
        np.testing.assert_allclose(-G[r, 12 * t:12 * t + 12], w * s.gradient[r], atol=1e-12)


def test_collision_row_bound_is_the_damper(dual_model, graze):
    st = TrajectoryState(dual_model, RobotProximity(dual_model), trigger=0.03).update(graze.traj.q)
    rows = CollisionAvoidance(margin=0.002, gain=0.5, max_push=0.004).compute_qp_inequalities(st)
    d = np.concatenate([s.distance for s in st.samples])
    gap = d - 0.002
    np.testing.assert_allclose(rows.h, np.where(gap > 0, 0.5 * gap, np.maximum(gap, -0.004)))


def test_closure_jacobian_matches_finite_differences(dual_model, rng):
    data = dual_model.model.createData()
    fl, fr = dual_model.tcp_frame_ids
    T_lr0 = pose_to_matrix(np.array([0.01, -0.2, 0.02, 0.1, 0.0, 0.0, 0.995]))

    def tcps(q):
        pin.framesForwardKinematics(dual_model.model, data, q)
        return data.oMf[fl].homogeneous.copy(), data.oMf[fr].homogeneous.copy()

    for _ in range(3):
        q = dual_model.home + rng.normal(0, 0.3, 12)
        pin.computeJointJacobians(dual_model.model, data, q)
        pin.updateFramePlacements(dual_model.model, data)
        Jl = pin.getFrameJacobian(dual_model.model, data, fl, pin.LOCAL_WORLD_ALIGNED)
        Jr = pin.getFrameJacobian(dual_model.model, data, fr, pin.LOCAL_WORLD_ALIGNED)
        Tl, Tr = tcps(q)
        T_rel = np.linalg.inv(Tl) @ Tr  # zero error: the log's Jacobian is the identity
        J = closure_jacobian(Tl, Tr, Jl, Jr)
        fd = np.zeros((6, 12))
        for i in range(12):
            e = np.zeros(12)
            e[i] = EPS
            fd[:, i] = (closure_error(*tcps(q + e), T_rel) - closure_error(*tcps(q - e), T_rel)) / (2 * EPS)
        np.testing.assert_allclose(J, fd, atol=1e-6)
        # with a drift the equality removes it to first order
        eq = ClosureEquality([0], T_lr0)
        st = TrajectoryState(dual_model, RobotProximity(dual_model), 0.0).update(q[None])
        lin = eq.compute_qp_equalities(st)
        np.testing.assert_allclose(lin.b, -closure_error(Tl, Tr, T_lr0), atol=1e-12)


def test_ee_tracking_residual_jacobian_and_gradient(dual_model, rng):
    """d e / d q = -J at zero error (FD), and the QP gradient is the cost's gradient."""
    from rotri_exec.ik import tcp_poses

    q = dual_model.home + rng.normal(0, 0.2, (3, 12))
    prox = RobotProximity(dual_model)
    st = TrajectoryState(dual_model, prox, 0.0).update(q)
    cost = EETracking(tcp_poses(dual_model, q), 1.0, 0.3)
    for i in range(12):
        qp, qm = q.copy(), q.copy()
        qp[1, i] += EPS
        qm[1, i] -= EPS
        ep = cost.residuals(TrajectoryState(dual_model, prox, 0.0).update(qp))[1]
        em = cost.residuals(TrajectoryState(dual_model, prox, 0.0).update(qm))[1]
        np.testing.assert_allclose((ep - em) / (2 * EPS), -st.tcp_jacobian[1, :, :, i], atol=1e-6)
    # at a small error, g equals the FD gradient of sum W |e|^2
    targets = tcp_poses(dual_model, q + 0.01)
    cost = EETracking(targets, 1.0, 0.3)
    W = np.array([1.0] * 3 + [0.3] * 3)

    def f(qq):
        e = cost.residuals(TrajectoryState(dual_model, prox, 0.0).update(qq))
        return float(np.sum(W * e * e))

    g = cost.compute_qp_objective(st).g.reshape(3, 12)
    for i in range(12):
        qp, qm = q.copy(), q.copy()
        qp[2, i] += EPS
        qm[2, i] -= EPS
        assert abs((f(qp) - f(qm)) / (2 * EPS) - g[2, i]) < 2e-4 * max(1.0, abs(g[2, i]))


def test_velocity_rows_are_exact(dual_model, rng):
    T = 6
    q = dual_model.home + np.cumsum(rng.normal(0, 0.03, (T, 12)), axis=0)
    q_before = q[0] - 0.01
    st = TrajectoryState(dual_model, RobotProximity(dual_model), 0.0).update(q)
    vl = VelocityLimit(2.0, 0.05, q_before).compute_qp_inequalities(st)
    for _ in range(50):
        d = rng.normal(0, 0.08, T * 12)
        q2 = q + d.reshape(T, 12)
        steps = np.abs(np.diff(np.vstack([q_before, q2]), axis=0))
        y = vl.G @ d
        inside = bool(np.all(y <= vl.h + 1e-12) and np.all(y >= vl.l - 1e-12))
        assert inside == bool(np.all(steps <= 0.1 + 1e-12))


def test_joint_box_is_limits_and_trust_region(dual_model):
    q = dual_model.home.copy()
    q[2] = dual_model.upper[2] - 0.01
    st = TrajectoryState(dual_model, RobotProximity(dual_model), 0.0).update(q[None])
    box = JointLimitBox(dual_model.lower, dual_model.upper, margin=0.001, max_step=0.1).compute_qp_box(st)
    np.testing.assert_allclose(q + box.upper, np.minimum(dual_model.upper - 0.001, q + 0.1))
    np.testing.assert_allclose(q + box.lower, np.maximum(dual_model.lower + 0.001, q - 0.1))


def test_correction_smoothness_is_its_quadratic(dual_model, rng):
    T = 7
    q_ref = dual_model.home + rng.normal(0, 0.1, (T, 12))
    q = q_ref + rng.normal(0, 0.05, (T, 12))
    st = TrajectoryState(dual_model, RobotProximity(dual_model), 0.0).update(q)
    c = CorrectionSmoothness(q_ref, 0.3).compute_qp_objective(st)

    def f(qq):
        d2 = (qq - q_ref)[2:] - 2 * (qq - q_ref)[1:-1] + (qq - q_ref)[:-2]
        return 0.3 * float(np.sum(d2 * d2))

    for _ in range(5):
        d = rng.normal(0, 0.1, T * 12)
        assert abs(0.5 * d @ c.H @ d + c.g @ d - (f(q + d.reshape(T, 12)) - f(q))) < 1e-10


def test_broadphase_lower_bounds_and_swept_certificate(dual_model, rng):
    """Lower bounds never exceed Coal's distance; along random segments no densely sampled
    distance falls below the certificate min(d0, d1) - M / 2."""
    prox = RobotProximity(dual_model)
    from rotri_exec.state import RobotState

    s = RobotState(dual_model)
    for _ in range(15):
        a = dual_model.home + rng.normal(0, 0.5, 12)
        s.update(a)
        exact = s.compute_distances()
        lb = prox.lower_bounds(a[None])[0]
        assert np.all(lb <= exact + 1e-9)
        close = exact < 0.05
        np.testing.assert_allclose(prox.distances(a, 0.05)[close], exact[close], atol=1e-9)
        b = a + rng.normal(0, 0.05, 12)
        M = prox.segment_motion(np.stack([a, b]))[0]
        d0, d1 = (prox.distances(x).min() for x in (a, b))
        dense = [prox.distances(a + t * (b - a)).min() for t in np.linspace(0, 1, 21)]
        assert min(dense) >= min(d0, d1) - 0.5 * M - 1e-9
    # the certificate sampler: uncertified segments get samples spaced <= resolution
    q = np.stack([dual_model.home, dual_model.home + 0.05])
    samples = segment_samples(q, np.array([0.0, 0.0]), 0.005, threshold=0.0, motion=np.array([0.02]))
    assert [round(a, 6) for _, a in samples] == [0.25, 0.5, 0.75]


def test_hybrid_proximity_matches_the_collision_world(dual_model, rng):
    """Robot and free-object pairs from the hybrid source equal CollisionWorld's (names and
    distances), and a held object's pairs come from the world with its grasp semantics."""
    from rotri_exec.geometry.world import CollisionWorld
    from rotri_exec.projection.proximity import make_proximity
    from rotri_exec.types import Scene, SceneObject, Shape

    tcp = dual_model.tcp_poses(dual_model.home)
    box = SceneObject("box", Shape("box", (0.12, 0.1, 0.06)), np.array([tcp[0, 0], 0.15, 0.2, 0, 0, 0, 1.0]))
    scene = Scene((box,))
    world = CollisionWorld(dual_model, scene)
    hybrid = make_proximity(dual_model, scene)
    n_obj = 0
    for _ in range(25):
        q = dual_model.home + rng.normal(0, 0.25, 12)
        got = {(p.name_a, p.name_b): p.distance for p in hybrid.nearest_pairs(q, None, 0.04)}
        want = {(p.name_a, p.name_b): p.distance for p in world.nearest_pairs(q, None, 0.04)}
        assert set(got) == set(want)
        for k, d in want.items():
            assert abs(got[k] - d) < 1e-6, k
        n_obj += sum("box" in k for k in want)
    assert n_obj > 0


def test_object_pairs_keep_the_object_margin(dual_model):
    """Rows with a scene object use object_margin (0: a grasp may touch), robot rows the margin."""
    from rotri_exec.projection.proximity import make_proximity
    from rotri_exec.types import Scene, SceneObject, Shape

    q = dual_model.home
    tcp = dual_model.tcp_poses(q)[0]
    box = SceneObject("box", Shape("box", (0.05, 0.05, 0.05)), np.array([tcp[0], tcp[1], tcp[2] - 0.045, 0, 0, 0, 1.0]))
    scene = Scene((box,))
    st = TrajectoryState(dual_model, make_proximity(dual_model, scene), trigger=0.2).update(q[None])
    rows = CollisionAvoidance(0.01, gain=1.0, object_names={"box"}, object_margin=0.0).compute_qp_inequalities(st)
    s = st.samples[0]
    is_obj = np.array(["box" in p for p in s.pairs])
    assert is_obj.any() and (~is_obj).any()
    np.testing.assert_allclose(rows.h[is_obj], s.distance[is_obj])
    np.testing.assert_allclose(rows.h[~is_obj], s.distance[~is_obj] - 0.01)
