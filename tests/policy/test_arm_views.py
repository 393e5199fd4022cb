"""Arm anchors on an object's *current* view (``--arm-views``): a real handover_item expert
demonstration (the left carries the item to a handover point drawn per episode), its stored
camera images re-fused per frame, the training samples and the closed loop's observer."""

import h5py
import numpy as np
import pytest
from _policy_helpers import expert_demo

from policy.configs import get_config
from policy.data import EpisodeDataset, read_episode_arrays
from policy.evaluation.convert import convert_episode, hold_index
from policy.evaluation.object_views import recorded_views, view_points
from rotri_exec.exceptions import InvalidInput
from rotri_exec.tasks.recording import RecordConfig


@pytest.fixture(scope="module")
def handover(tmp_path_factory):
    d = tmp_path_factory.mktemp("ho")
    raw = expert_demo(d / "raw", "handover_item", 3)
    return raw, convert_episode(raw, d / "views.hdf5", arm_objects=("item", "item"), arm_views=("first", "current"))


def _centre(p):
    return 0.5 * (p.max(0) + p.min(0))


def test_recorded_views_follow_the_carried_item(handover):
    raw, _ = handover
    with h5py.File(raw, "r") as f:
        views = recorded_views(f, "item")
        frames = f["obs/frames"][()]
        pose = f["gt/body_pose/item"][()]
        np.testing.assert_array_equal(views[0], f["obs/f0/item"][()])  # frame 0 is F0 itself
    moved = np.linalg.norm(pose[frames[-1], :3] - pose[0, :3])
    assert moved > 0.1  # the item was carried away from its first view
    for i, t in enumerate(frames):
        # the box centre of the visible points within 1 cm of the item's centre, frame by frame
        assert np.linalg.norm(_centre(views[i]) - pose[t, :3]) < 0.01, (i, t)


def test_current_view_samples_see_the_latest_frame(handover):
    _, conv = handover
    with h5py.File(conv, "r") as f:
        pts = f["obs/arm_pts"][()]
        frames = f["obs/frames"][()]
        np.testing.assert_allclose(pts[:, 0], np.repeat(f["obs/arm_f0"][0][None], len(frames), 0), atol=1e-6)  # first
    ep = read_episode_arrays(conv, 200)
    assert ep.arm_views == ("first", "current") and ep.arm_pts.shape == (len(frames), 2, 200, 3)
    cfg = get_config("tiny").replace(arm_anchors=True)
    ds = EpisodeDataset([ep], cfg, steps="decisions")
    frame_of = hold_index(frames, ep.T)
    seen = set()
    for i, (_, t) in enumerate(ds.index):
        s = ds[i]
        np.testing.assert_allclose(s["arm_f0"][1], pts[frame_of[t], 1], atol=1e-6)
        np.testing.assert_allclose(s["arm_f0"][0], pts[0, 0], atol=1e-6)
        seen.add(int(frame_of[t]))
    assert len(seen) > 3  # several views, not one


def test_a_hidden_object_keeps_its_last_view():
    from rotri_exec.tasks.render import Frame

    cfg = RecordConfig()
    cam = cfg.cameras[0]
    h, w = cam.height, cam.width
    frames = {cam.name: Frame(np.zeros((h, w, 3), np.uint8), np.full((h, w), 0.5, np.float32),
                              np.zeros((h, w), np.uint8), np.eye(4))}  # a view in which id 99 is nowhere
    with pytest.raises(InvalidInput, match="99"):
        view_points((cam,), frames, [99], 5, np.random.default_rng(0), cfg.workspace)
    prev = np.zeros((5, 3))
    assert view_points((cam,), frames, [99], 5, np.random.default_rng(0), cfg.workspace, previous=prev) is prev


def test_the_observer_redraws_a_current_arm_view_each_decision(dual_model):
    from policy.evaluation.observe import WorldObserver
    from rotri_exec.ik import tcp_poses
    from rotri_exec.tasks.registry import get_task
    from rotri_exec.tasks.world import World, WorldConfig

    task = get_task("handover_item")
    inst = task.sample(1000)
    world = World(task, inst.bodies, table_z=dual_model.table_top_z, config=WorldConfig())
    q = dual_model.home.copy()
    world.tcp = tcp_poses(dual_model, q[None])[0]
    world.step(world.tcp, np.ones(2))
    obs = WorldObserver(dual_model, inst, "item", arm_bodies=("item", "item"), arm_views=("first", "current"))
    first = obs.observe(world, q, np.ones(2))
    np.testing.assert_array_equal(first.arm_f0[0], first.f0)
    np.testing.assert_array_equal(first.arm_f0[1], first.f0)
    item = world.bodies["item"]
    item.pose = item.pose.copy()
    item.pose[:2] += (0.04, -0.06)  # the item moved (as if carried) before the next decision
    second = obs.observe(world, q, np.ones(2))
    np.testing.assert_array_equal(second.arm_f0[0], first.f0)  # the first view stays
    np.testing.assert_array_equal(second.f0, first.f0)
    d = _centre(second.arm_f0[1]) - _centre(first.arm_f0[1])
    np.testing.assert_allclose(d[:2], (0.04, -0.06), atol=0.01)  # the current view moved with it


def test_unknown_arm_views_are_refused():
    from policy.evaluation.policies import RoTriDiffLoopPolicy
    from policy.inference import RoTriDiffPolicy
    from policy.model import RoTriDiffNet

    net = RoTriDiffPolicy(RoTriDiffNet(get_config("tiny").replace(arm_anchors=True)))
    with pytest.raises(InvalidInput, match="first"):
        RoTriDiffLoopPolicy(net, arm_bodies=("item", "item"), arm_views=("first", "curent"))
    with pytest.raises(InvalidInput, match="arm_objects"):
        RoTriDiffLoopPolicy(net)  # an arm-anchored network needs its arms' bodies
