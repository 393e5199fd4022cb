"""Exact signed distances: the compiled kernel and the Coal engine against independent answers.

Independent references: closed-form geometry of hand-placed shapes, Pinocchio's own
``computeDistances`` over the model's pairs, and direct ``coal.distance`` calls.
"""

import itertools

import coal
import numpy as np
import pinocchio as pin
import pytest

from rotri_exec.checks import CheckConfig
from rotri_exec.geometry.sets import GROUPS
from rotri_exec.geometry.world import CollisionWorld, distance_request, geometry_placements
from rotri_exec.types import Scene

BASE_L = np.array([0.0, 0.3, 0.105])  # left base capsule centre (world-fixed), radius 0.065, half length 0.045


def scene_with(*objs):
    return Scene.from_dict({"objects": [
        {"name": n, "shape": s, "pose": list(p) + [0.0, 0.0, 0.0, 1.0]} for n, s, p in objs]})


def test_segment_distance_closed_form():
    kernels = pytest.importorskip("rotri_exec.geometry.kernels")  # the compiled kernel needs numba
    d = kernels.seg_seg_dist
    # skew perpendicular segments 0.3 apart along z
    assert d(-1, 0, 0, 1, 0, 0, 0, -1, 0.3, 0, 1, 0.3) == pytest.approx(0.3, abs=1e-15)
    # parallel, overlapping: the gap between the lines
    assert d(0, 0, 0, 1, 0, 0, 0.5, 0.2, 0, 2, 0.2, 0) == pytest.approx(0.2, abs=1e-15)
    # collinear, apart end to end
    assert d(0, 0, 0, 1, 0, 0, 1.25, 0, 0, 2, 0, 0) == pytest.approx(0.25, abs=1e-15)
    # endpoint to interior: (1, 1, 0) to the segment x in [0, 2]
    assert d(0, 0, 0, 2, 0, 0, 1, 1, 0, 1, 3, 0) == pytest.approx(1.0, abs=1e-15)
    # degenerate segments (points)
    assert d(0, 0, 0, 0, 0, 0, 3, 4, 0, 3, 4, 0) == pytest.approx(5.0, abs=1e-15)
    # crossing segments
    assert d(-1, 0, 0, 1, 0, 0, 0, -1, 0, 0, 1, 0) == 0.0


def test_two_capsules_at_known_distance_and_sign(dual_model):
    """A capsule object 0.2 m beside the left base capsule (parallel axes): d = 0.2 - r1 - r2."""
    for gap, r in ((0.3, 0.05), (0.2, 0.03), (0.1, 0.05), (0.08, 0.05)):
        shape = {"type": "cylinder", "radius": r, "length": 0.09}
        # the base capsule is a capsule; the object a cylinder of the same height, side by side
        sc = scene_with(("c", shape, BASE_L + [gap, 0, 0]))
        world = CollisionWorld(dual_model, sc, CheckConfig())
        d, lay = world.all_distances(dual_model.home)
        names = world.geometry.names
        k = [i for i, (a, b) in enumerate(lay.pairs) if {names[a], names[b]} == {"left_link_base_capsule0", "c"}]
        expected = gap - 0.065 - r
        assert d[k[0]] == pytest.approx(expected, abs=1e-6)
        # positive = free, negative = penetration depth
        assert (d[k[0]] > 0) == (expected > 0)


def test_sphere_penetration_depth_is_negative(dual_model):
    sc = scene_with(("ball", {"type": "sphere", "radius": 0.05}, BASE_L + [0.1, 0, 0]))
    for fast in (True, False):
        world = CollisionWorld(dual_model, sc, CheckConfig(fast=fast))
        pairs = world.nearest_pairs(dual_model.home, None, threshold=0.0)
        base = [p for p in pairs if {p.name_a, p.name_b} == {"left_link_base_capsule0", "ball"}]
        assert len(base) == 1
        assert base[0].distance == pytest.approx(0.1 - 0.065 - 0.05, abs=1e-6)  # -1.5 cm
        dmin, _ = world.group_minima(dual_model.home[None], world.layout())
        assert dmin[0, GROUPS.index("object")] == pytest.approx(-0.015, abs=1e-6)


def _random_configs(model, rng, n):
    lo, hi = np.maximum(model.lower, -np.pi), np.minimum(model.upper, np.pi)
    q = rng.uniform(lo, hi, (n, 12))
    q[: n // 2] = model.home + rng.uniform(-0.6, 0.6, (n // 2, 12))  # half of them near home (mostly free)
    return np.clip(q, model.lower, model.upper)


def test_kernel_matches_pinocchio_compute_distances(dual_model, rng):
    """Per-group minimum of the kernel vs pin.computeDistances (304 pairs) on random configurations."""
    pytest.importorskip("numba")
    world = CollisionWorld(dual_model, None, CheckConfig())
    assert world.fast
    q = _random_configs(dual_model, rng, 300)
    dmin, arg = world.group_minima(q, world.layout())
    data = dual_model.model.createData()
    gd = pin.GeometryData(dual_model.geom_model)
    for b in range(len(q)):
        pin.computeDistances(dual_model.model, data, dual_model.geom_model, gd, q[b])
        d = np.array([r.min_distance for r in gd.distanceResults])
        for gname, grp in dual_model.groups.items():
            g = GROUPS.index(gname)
            assert dmin[b, g] == pytest.approx(d[grp.pairs].min(), abs=1e-6), (b, gname)
            # the reported pair attains the minimum
            assert d[arg[b, g]] == pytest.approx(dmin[b, g], abs=1e-6)


def test_kernel_matches_coal_with_scene_and_held_objects(dual_model, rng):
    """Boxes, cylinders, spheres and a held box: kernel vs direct coal.distance on every pair."""
    sc = scene_with(("tray", {"type": "box", "size": [0.3, 0.2, 0.03]}, [0.45, 0.0, 0.015]),
                    ("can", {"type": "cylinder", "radius": 0.03, "length": 0.12}, [0.35, 0.2, 0.06]),
                    ("ball", {"type": "sphere", "radius": 0.04}, [0.35, -0.2, 0.04]))
    world = CollisionWorld(dual_model, sc, CheckConfig())
    T_grasp = np.eye(4)
    T_grasp[:3, 3] = [0.0, 0.0, 0.05]
    for held in (None, {"left": ("can", T_grasp), "right": None}, {"left": ("tray", T_grasp), "right": ("tray", T_grasp)}):
        lay = world.layout(held)
        q = _random_configs(dual_model, rng, 120)
        dmin, _ = world.group_minima(q, lay)
        W = geometry_placements(world.fk.joints(q), lay)
        geoms = world.geometry.geoms
        req = distance_request()  # Coal's default tolerance (1e-6) is looser than the test's
        for b in range(len(q)):
            ref = np.full(len(GROUPS), np.inf)
            for (i, j), g in zip(lay.pairs, lay.group):
                tf = [coal.Transform3s(W[b, k, :, :3].copy(), W[b, k, :, 3].copy()) for k in (i, j)]
                d = coal.distance(geoms[i], tf[0], geoms[j], tf[1], req, coal.DistanceResult())
                ref[g] = min(ref[g], d)
            np.testing.assert_allclose(dmin[b], ref, atol=1e-6, err_msg=f"config {b}, held {held}")


def test_coal_engine_equals_kernel(dual_model, rng):
    pytest.importorskip("numba")
    world = CollisionWorld(dual_model, None, CheckConfig())
    q = _random_configs(dual_model, rng, 40)
    a, _ = world.group_minima(q, world.layout(), engine="kernel")
    b, _ = world.group_minima(q, world.layout(), engine="coal")
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_dense_path_cache_is_exact(dual_model, rng):
    """The kernel reuses bounds between consecutive configurations: a dense path must still be exact."""
    world = CollisionWorld(dual_model, None, CheckConfig())
    q0, q1 = dual_model.home, dual_model.home + rng.uniform(-1.0, 1.0, 12)
    Q = q0 + np.linspace(0, 1, 400)[:, None] * (q1 - q0)
    dense, _ = world.group_minima(Q, world.layout())
    single = np.stack([world.group_minima(Q[i:i + 1], world.layout())[0][0] for i in range(0, 400, 7)])
    np.testing.assert_allclose(dense[::7], single, atol=1e-9)


def test_nearest_pairs_geometry(dual_model):
    """Nearest points, normals and frames: p_b - p_a = d n, |n| = 1, distances as Pinocchio's."""
    world = CollisionWorld(dual_model, None, CheckConfig())
    q = dual_model.home.copy()
    q[0], q[6] = -0.5, 0.5  # turn the arms towards each other
    pairs = world.nearest_pairs(q, None, threshold=0.2)
    assert pairs and all(a.distance <= b.distance for a, b in itertools.pairwise(pairs))
    data = dual_model.model.createData()
    gd = pin.GeometryData(dual_model.geom_model)
    pin.computeDistances(dual_model.model, data, dual_model.geom_model, gd, q)
    ref = {dual_model.pair_names(k): r.min_distance for k, r in enumerate(gd.distanceResults)}
    for p in pairs:
        np.testing.assert_allclose(p.point_b - p.point_a, p.distance * p.normal, atol=1e-6)
        assert np.linalg.norm(p.normal) == pytest.approx(1.0, abs=1e-9)
        key = (p.name_a, p.name_b) if (p.name_a, p.name_b) in ref else (p.name_b, p.name_a)
        assert ref[key] == pytest.approx(p.distance, abs=1e-6)
        for name, frame in ((p.name_a, p.frame_a), (p.name_b, p.frame_b)):
            if name == "table":
                assert frame is None
            else:
                link = dual_model.model.frames[frame].name
                assert name.startswith(link)
    assert min(p.distance for p in pairs) > 0


def test_batch_queries_agree_with_single_ones(dual_model, rng):
    world = CollisionWorld(dual_model, None, CheckConfig())
    Q = dual_model.home + rng.uniform(-0.4, 0.4, (12, 12))
    batch = world.nearest_pairs_batch(Q, None, threshold=0.1)
    for q, ps in zip(Q, batch):
        single = world.nearest_pairs(q, None, threshold=0.1)
        assert [(p.name_a, p.name_b) for p in ps] == [(p.name_a, p.name_b) for p in single]
        np.testing.assert_allclose([p.distance for p in ps], [p.distance for p in single])
    dmin = world.min_distances(Q)
    ref = [min(d for d in world.all_distances(q)[0]) for q in Q]
    np.testing.assert_allclose(dmin, ref, atol=1e-6)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@pytest.mark.parametrize("case", ["vertex_face", "edge_face", "random_rotations", "segment_box", "cylinder_box", "overlap"])
def test_gjk_and_face_test_on_hand_built_shapes(case):
    """Known distances: unit boxes, a segment core and a cylinder core, through GJK and the face test."""
    kernels = pytest.importorskip("rotri_exec.geometry.kernels")
    h = 0.5
    kind = np.array([kernels.BOX, kernels.BOX])
    prm = np.array([[h, h, h], [h, h, h]])
    Rw = np.stack([np.eye(3), np.eye(3)])
    tw = np.zeros((2, 3))
    if case == "vertex_face":  # B turned 45 deg about z: its edge at x = 2 - h sqrt(2) faces A's +x face
        Rw[1], tw[1] = _rz(np.pi / 4), [2.0, 0.0, 0.0]
        expected = 2.0 - h * np.sqrt(2) - h
    elif case == "edge_face":  # B turned 45 deg about z at (1.5, 1.5): its face (normal -(1, 1)/sqrt 2,
        # h from its centre) faces A's vertical edge at (h, h): distance (1 + 1) / sqrt(2) - h
        Rw[1], tw[1] = _rz(np.pi / 4), [1.5, 1.5, 0.0]
        expected = 2.0 / np.sqrt(2) - h
    elif case == "random_rotations":  # general position: Coal is the reference
        rng = np.random.default_rng(7)
        for k in range(2):
            qq = rng.normal(size=4)
            from rotri_exec.spatial import quat_to_matrix
            Rw[k] = quat_to_matrix(qq / np.linalg.norm(qq))
        tw[1] = [1.1, 0.9, -0.4]
        expected = None
    elif case == "segment_box":  # a vertical segment of half length 0.2 beside the +y face
        kind[1], prm[1] = kernels.CAPSULE, [0.0, 0.2, 0.0]
        tw[1] = [0.1, 1.3, 0.3]
        expected = 1.3 - h
    elif case == "cylinder_box":  # a cylinder lying along x above the box: its lowest line 0.25 above the top
        kind[1], prm[1] = kernels.CYLINDER, [0.1, 0.3, 0.0]
        Rw[1] = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])  # z axis along world x
        tw[1] = [0.0, 0.2, h + 0.25 + 0.1]
        expected = 0.25
    else:
        tw[1] = [0.6, 0.2, 0.0]
        expected = 0.0
    S, v, tmp = np.empty((7, 3)), np.empty(3), np.empty(3)
    d, status = kernels.gjk_core_distance(kind, prm, Rw, tw, 0, 1, S, v, tmp, 0.0, 0.0, 0.0)
    if expected is None:  # reference: coal
        geoms = [coal.Box(1.0, 1.0, 1.0), coal.Box(1.0, 1.0, 1.0)]
        tf = [coal.Transform3s(Rw[k].copy(), tw[k].copy()) for k in range(2)]
        expected = coal.distance(geoms[0], tf[0], geoms[1], tf[1], distance_request(), coal.DistanceResult())
    if case == "overlap":
        assert status == 1  # intersecting cores go to Coal's EPA, never a guessed depth
        return
    assert status == 0 and d == pytest.approx(expected, abs=1e-9)
    ok = False
    for gb, ga in ((0, 1), (1, 0)):  # the kernel tries the faces of either box
        if kind[gb] == kernels.BOX:
            df, ok_k = kernels.box_face_distance(kind, prm, Rw, tw, gb, ga)
            if ok_k:
                assert df == pytest.approx(expected, abs=1e-12)
            ok = ok or ok_k
    if case in ("vertex_face", "edge_face", "segment_box", "cylinder_box"):
        assert ok  # a face is the closest feature of the box: the exact shortcut applies
