"""Swept collision check: hand-built cases with known answers (real model, Coal, IK)."""

import numpy as np
import pinocchio as pin
import pytest
from hard_cases.helpers import pose, solve, traj

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.geometry.sweep import subdivide, substep_counts
from rotri_exec.types import Scene

WRIST = ("link5", "link6", "gripper_body", "finger1", "finger2")


def pinocchio_min_distance(model, q):
    data = model.model.createData()
    gd = pin.GeometryData(model.geom_model)
    pin.computeDistances(model.model, data, model.geom_model, gd, q)
    d = np.array([r.min_distance for r in gd.distanceResults])
    return d, {g: float(d[p.pairs].min()) for g, p in model.groups.items()}


def test_arms_reaching_to_the_same_point_collide_with_the_right_pair(dual_model):
    target = [0.40, 0.0, 0.25]
    q = solve(dual_model, [[pose(target), pose(target)]])
    rep = FeasibilityChecker(dual_model).evaluate(traj(q))
    c = rep.check("collision")
    assert not rep.feasible and not c.passed
    # both wrists in the same place: the deepest pair is two coincident wrist capsules of
    # radius 0.045, whose signed distance is -(0.045 + 0.045) (segment distance 0)
    assert c.worst == pytest.approx(-0.09, abs=1e-6)
    assert c.where["group"] == "inter_arm"
    a, b = c.where["pair"]
    assert a.split("_")[0] != b.split("_")[0]
    assert a.split("_", 1)[1] == b.split("_", 1)[1]  # the same link of either arm
    assert any(g in a for g in WRIST)
    assert c.details["penetration_depth"] == pytest.approx(-c.worst)
    # self collisions and the table are not involved
    assert c.details["groups"]["table"]["worst"] > 0
    # independent: Pinocchio's own distances agree on the inter-arm minimum
    _, ref = pinocchio_min_distance(dual_model, q[0])
    assert c.details["groups"]["inter_arm"]["worst"] == pytest.approx(ref["inter_arm"], abs=1e-6)


def test_arms_folded_apart_are_free_with_the_exact_distance(dual_model):
    q = dual_model.home.copy()
    q[0], q[6] = 1.2, -1.2  # each arm turned away from the other
    rep = FeasibilityChecker(dual_model).evaluate(traj(q))
    c = rep.check("collision")
    d, ref = pinocchio_min_distance(dual_model, q)
    assert rep.feasible and c.passed and not c.near_miss
    assert c.worst == pytest.approx(d.min(), abs=1e-6)
    for g, v in ref.items():
        assert c.details["groups"][g]["worst"] == pytest.approx(v, abs=1e-6)
    assert c.details["groups"]["inter_arm"]["worst"] > 0.3  # well apart (the bases are 0.6 m apart)


def _plate_scene(model, q_mid, thickness=0.002):
    """A thin vertical plate (normal along y) through the left TCP at q_mid."""
    from rotri_exec.ik import tcp_poses

    p = tcp_poses(model, q_mid[None])[0, 0, :3]
    return Scene.from_dict({"objects": [{"name": "plate", "shape": {"type": "box", "size": [0.12, thickness, 0.06]},
                                         "pose": list(p) + [0, 0, 0, 1]}]})


def test_thin_obstacle_only_a_swept_check_catches(dual_model):
    q0, q1 = dual_model.home.copy(), dual_model.home.copy()
    q0[0], q1[0] = -0.3, 0.3  # the left gripper sweeps 0.2 m sideways through the plate
    scene = _plate_scene(dual_model, dual_model.home)
    tr = traj([q0, q1])
    # the plate is clear of both waypoints ...
    waypoints_only = FeasibilityChecker(dual_model, CheckConfig(swept_resolution=10.0)).evaluate(tr, scene)
    assert waypoints_only.n_configurations == 2
    assert waypoints_only.check("collision").passed
    # ... but not of the motion between them
    rep = FeasibilityChecker(dual_model).evaluate(tr, scene)
    c = rep.check("collision")
    assert not c.passed
    assert c.where["step"] == 0 and c.where["substep"] > 0
    assert "plate" in c.where["pair"] and c.where["group"] == "object"
    # resolution: no point moved more than 5 mm between checked configurations
    assert rep.n_configurations > 0.2 / 0.005


def test_subdivision_bounds_the_motion_of_every_point(dual_model, rng):
    """Dense sampling of the real motion: no geometry point moves more than the resolution per sub-step."""
    from rotri_exec.geometry.world import CollisionWorld, geometry_placements

    world = CollisionWorld(dual_model)
    lay = world.layout()
    q = dual_model.home + np.cumsum(rng.uniform(-0.15, 0.15, (6, 12)), axis=0)
    n = substep_counts(q, lay.lever, 0.005, 10_000)
    Q, step, _ = subdivide(q, n)
    assert len(Q) == n.sum() + 1 and step[-1] == 5
    # sample every sub-step finely; the corners of boxes and capsule ends are the farthest-moving points
    fine = np.concatenate([Q[k] + np.linspace(0, 1, 11)[:, None] * (Q[k + 1] - Q[k]) for k in range(len(Q) - 1)])
    W = geometry_placements(world.fk.joints(fine), lay).reshape(len(Q) - 1, 11, -1, 3, 4)
    geo = world.geometry
    for g in range(geo.n_robot):
        if geo.kind[g] == 1:  # box: corners
            h = geo.params[g]
            pts = np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        else:  # capsule: the segment ends pushed out by the radius in the local x direction (surface points)
            r, hl = geo.params[g, 0], geo.params[g, 1]
            pts = np.array([[r, 0, hl], [-r, 0, -hl], [0, r, hl], [0, -r, -hl]])
        X = np.einsum("skij,pj->skpi", W[:, :, g, :, :3], pts) + W[:, :, g, None, :, 3]  # [S, 11, P, 3]
        moved = np.linalg.norm(X[:, -1] - X[:, 0], axis=-1)
        assert moved.max() <= 0.005 + 1e-12, geo.names[g]


def test_table_penetration_reported_with_depth(dual_model):
    """q = 0 puts the TCP 6 cm below the base plane, i.e. in the table (xarm6.md)."""
    rep = FeasibilityChecker(dual_model).evaluate(traj(np.zeros(12)))
    c = rep.check("collision")
    assert not c.passed and c.details["groups"]["table"]["worst"] < -0.05
    assert "table" in c.details["groups"]["table"]["pair"]


def test_near_miss_reported_below_the_margin(dual_model):
    """A sphere placed 5 mm beyond the tip of a finger: passes, reported as a near miss."""
    from rotri_exec.ik import tcp_poses
    from rotri_exec.spatial import pose_to_matrix

    T = pose_to_matrix(tcp_poses(dual_model, dual_model.home[None])[0, 0])
    # finger1's tip face is 8 mm beyond the TCP (fingers span 0.10..0.18 m along the flange z, the TCP
    # is at 0.172), centred at y = 0.0505 in the TCP frame: put the sphere 5 mm beyond that face
    centre = T[:3, :3] @ [0.0, 0.0505, 0.008 + 0.005 + 0.02] + T[:3, 3]
    scene = Scene.from_dict({"objects": [{"name": "ball", "shape": {"type": "sphere", "radius": 0.02},
                                          "pose": list(centre) + [0, 0, 0, 1]}]})
    rep = FeasibilityChecker(dual_model).evaluate(traj(dual_model.home), scene)
    c = rep.check("collision")
    assert c.passed and c.near_miss and rep.feasible
    assert c.worst == pytest.approx(0.005, abs=1e-6)
    assert [n.name for n in rep.near_misses] == ["collision"]
