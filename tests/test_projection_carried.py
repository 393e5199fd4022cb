"""The projection places objects riding on a held object with their carrier (not at rest)."""

import numpy as np

from rotri_exec.ik import tcp_poses
from rotri_exec.projection.cases import hold_case
from rotri_exec.projection.holds import held_per_step, schedule_for
from rotri_exec.projection.proximity import make_proximity
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import Scene, SceneObject, Shape


def test_rider_on_a_held_bar_is_placed_with_the_bar(dual_model):
    case = hold_case(dual_model, drift=0.0, travel=0.05)
    bar = case.scene.object("bar")
    box_size = (0.02, 0.04, 0.02)
    box_pose = bar.pose.copy()
    box_pose[2] += 0.5 * bar.shape.size[2] + 0.5 * box_size[2] + 0.0005  # resting on the bar's top face
    box = SceneObject("box", Shape("box", box_size), box_pose)
    scene = Scene((bar, box), {"left": "bar", "right": "bar"})
    traj = case.traj
    T = len(traj)
    held = held_per_step(schedule_for(dual_model, traj, scene), T)
    last = T - 1
    assert "box" in held[last].get("carried", {})
    carrier, T_bar_box = held[last]["carried"]["box"]
    assert carrier == "bar"
    np.testing.assert_allclose(T_bar_box, np.linalg.inv(pose_to_matrix(bar.pose)) @ pose_to_matrix(box_pose),
                               atol=1e-9)
    # where the bar and its rider are at the last step
    name, T_tcp_bar = held[last]["left"]
    tcp = pose_to_matrix(tcp_poses(dual_model, traj.q[last:last + 1])[0, 0])
    box_now = tcp @ np.asarray(T_tcp_bar) @ T_bar_box
    moved = np.linalg.norm(box_now[:3, 3] - box_pose[:3])
    assert moved > 0.04  # the hold travels 5 cm
    prox = make_proximity(dual_model, scene)
    pairs = [p for p in prox.nearest_pairs(traj.q[last], held[last], threshold=1.0) if "box" in (p.name_a, p.name_b)]
    assert pairs, "no pair with the rider"
    half = 0.5 * np.asarray(box_size)
    for p in pairs:
        pt = p.point_a if p.name_a == "box" else p.point_b
        local = np.linalg.inv(box_now) @ np.append(pt, 1.0)
        assert np.all(np.abs(local[:3]) <= half + 1e-6), (p.name_a, p.name_b, local[:3])
