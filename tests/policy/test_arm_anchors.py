"""Per-arm anchors (PolicyConfig.arm_anchors): each arm's actions relative to its own object.

Real expert demonstration of put_item_in_drawer (left: item, right: drawer), converted with
``--arm-objects item drawer``; real networks, the closed loop's observer on a real world."""

import json

import h5py
import numpy as np
import pytest
import torch

from policy.configs import get_config
from policy.data import EpisodeDataset, collate, read_episode_arrays
from policy.evaluation.convert import convert_episode
from policy.model import RoTriDiffNet
from policy.sampling import decode_tokens
from rotri_exec.exceptions import EpisodeFormatError, InvalidInput


@pytest.fixture(scope="module")
def converted(drawer_demo, tmp_path_factory):
    raw = next(drawer_demo.glob("*.hdf5"))
    return raw, convert_episode(raw, tmp_path_factory.mktemp("arm") / "arm.hdf5", arm_objects=("item", "drawer"))


def _batch(path, cfg, n=2):
    ep = read_episode_arrays(path, cfg.n_q)
    ds = EpisodeDataset([ep], cfg, steps="decisions")
    return ep, collate([ds[i] for i in range(n)])


def test_convert_writes_each_arms_object_points(converted):
    raw, arm = converted
    with h5py.File(raw, "r") as r, h5py.File(arm, "r") as f:
        np.testing.assert_array_equal(f["obs/arm_f0"][0], r["obs/f0/item"][()])
        np.testing.assert_array_equal(f["obs/arm_f0"][1], r["obs/f0/drawer"][()])
        assert json.loads(f.attrs["arm_objects"]) == ["item", "drawer"] and f.attrs["object"] == "item"
    ep = read_episode_arrays(arm, 200)
    assert ep.arm_objects == ("item", "drawer") and ep.arm_f0.shape == (2, 200, 3)
    with pytest.raises(EpisodeFormatError, match="recorded"):
        convert_episode(raw, arm.parent / "bad.hdf5", arm_objects=("item", "cabinet"))
    cfg = get_config("tiny").replace(arm_anchors=True)
    plain = convert_episode(raw, arm.parent / "plain.hdf5")
    with pytest.raises(EpisodeFormatError, match="arm-objects"):
        _batch(plain, cfg)


def test_arm_anchor_is_each_objects_box_centre_and_decoding_adds_it_per_arm(converted):
    cfg = get_config("tiny").replace(arm_anchors=True)
    _, batch = _batch(converted[1], cfg)
    torch.manual_seed(0)
    net = RoTriDiffNet(cfg).eval()
    nz = net.normalizer
    cache = net.encode(batch)
    for arm in range(2):
        p = nz.pos(batch["arm_f0"][:, arm])
        np.testing.assert_allclose(cache.arm_anchor[:, arm].numpy(), (0.5 * (p.amax(1) + p.amin(1))).numpy(), atol=1e-6)
    # the right's anchor (the drawer) is not the shared one (the item's), the left's is
    assert torch.allclose(cache.arm_anchor[:, 0], cache.anchor, atol=1e-6)
    assert float((cache.arm_anchor[:, 1] - cache.anchor).norm(dim=-1).min()) > 0.1
    x = torch.zeros(2, 2 * cfg.h_k, 10)
    x[..., 3], x[..., 7] = 1.0, 1.0  # identity 6D rotation
    pose, _ = decode_tokens(net, x, cache.arm_anchor)  # zero offsets decode to each arm's anchor
    for arm in range(2):
        np.testing.assert_allclose(pose[:, :, arm, :3].numpy(),
                                   nz.unpos(cache.arm_anchor[:, arm])[:, None].expand(-1, cfg.h_k, -1).numpy(),
                                   atol=1e-5)


def test_with_both_arms_on_the_shared_object_it_is_the_single_anchor_network(converted):
    """arm_f0 = [F0, F0]: every per-arm frame is the shared one, so the same weights give the same
    losses and samples as the network without arm anchors (the frames are the only difference)."""
    base = get_config("tiny")
    _, batch = _batch(converted[1], base.replace(arm_anchors=True))
    batch["arm_f0"] = torch.stack([batch["f0"], batch["f0"]], 1)
    torch.manual_seed(0)
    a = RoTriDiffNet(base.replace(arm_anchors=True)).eval()
    b = RoTriDiffNet(base).eval()
    b.load_state_dict(a.state_dict())
    gen = lambda: torch.Generator().manual_seed(5)
    with torch.no_grad():
        la, lb = a(batch, generator=gen()), b(batch, generator=gen())
    for k in ("L_c", "L_k", "L_pf", "L_rotri"):
        assert torch.allclose(la[k], lb[k], atol=1e-6), k
    # a different right anchor changes the right's targets by exactly the anchor difference
    from policy.losses import targets

    c = a.encode(batch)
    shifted = c.arm_anchor.clone()
    shifted[:, 1] += 0.05
    kp_a, _ = targets(a, batch, c.arm_anchor)
    kp_b, _ = targets(a, batch, shifted)
    d = (kp_a - kp_b).view(2, -1, 2, 10)
    assert torch.allclose(d[:, :, 0], torch.zeros_like(d[:, :, 0]), atol=1e-6)
    assert torch.allclose(d[:, :, 1, :3], torch.full_like(d[:, :, 1, :3], 0.05), atol=1e-6)
    assert torch.allclose(d[:, :, 1, 3:], torch.zeros_like(d[:, :, 1, 3:]), atol=1e-6)


def test_trained_arm_anchored_checkpoint_drives_the_loop_observer(converted, tmp_path, capsys):
    from policy.evaluation.loop import ClosedLoop, world_scene
    from policy.evaluation.policies import RoTriDiffLoopPolicy
    from rotri_exec.cli import main
    from rotri_exec.ik import tcp_poses
    from rotri_exec.tasks.registry import get_task
    from rotri_exec.tasks.world import World, WorldConfig

    data = tmp_path / "data"
    data.mkdir()
    (data / "e.hdf5").symlink_to(converted[1])
    run = tmp_path / "run"
    assert main(["train", "--data", str(data), "--config", "tiny", "--out", str(run), "--steps", "1",
                 "--batch-size", "2", "--val-every", "1", "--no-progress", "--threads", "1",
                 "--set", "arm_anchors=true"]) == 0
    meta = json.loads((run / "best" / "meta.json").read_text())
    assert meta["arm_objects"] == ["item", "drawer"] and meta["object"] == "item"
    pol = RoTriDiffLoopPolicy.from_checkpoint(run / "best")
    assert pol.arm_bodies == ("item", "drawer")
    task = get_task("put_item_in_drawer")
    loop = ClosedLoop(task)
    inst = task.sample(1000)
    m = loop.model
    world = World(task, inst.bodies, table_z=m.table_top_z, config=WorldConfig())
    q, grip = m.home.copy(), np.ones(2)
    world.tcp = tcp_poses(m, q[None])[0]
    world.step(world.tcp, grip)
    pol.reset(loop, inst, world)
    obs = pol.observer.observe(world, q, grip, scene=world_scene(world))
    np.testing.assert_array_equal(obs.arm_f0[0], obs.f0)  # the left's object is the shared one
    drawer = world.bodies["drawer"].pose[:3]
    assert np.all(np.abs(obs.arm_f0[1][:, :2] - drawer[:2]) < 0.13)  # the right's points lie on the drawer
    out = pol.policy.predict(obs, noise=np.zeros(pol.policy.noise_shape))
    assert np.all(np.isfinite(out.kp_pose))
    with pytest.raises(InvalidInput, match="arm_f0"):
        pol.policy.batch(obs.__class__(**{**obs.__dict__, "arm_f0": None}))


def test_arm_shift_puts_every_action_token_at_its_shared_frame_position(converted):
    """With two different arm anchors: a token relative to its arm's anchor plus arm_shift is the same
    token relative to the shared anchor (step-major, left then right: the order actions() reshapes to)."""
    cfg = get_config("tiny").replace(arm_anchors=True)
    _, batch = _batch(converted[1], cfg)
    torch.manual_seed(0)
    net = RoTriDiffNet(cfg).eval()
    cache = net.encode(batch)
    assert float((cache.arm_anchor[:, 0] - cache.arm_anchor[:, 1]).norm(dim=-1).min()) > 0.1
    B = batch["kp_tcp"].shape[0]
    own = net.actions(batch["kp_tcp"], batch["kp_gripper"], cache.arm_anchor).reshape(B, -1, 10)
    shared = net.actions(batch["kp_tcp"], batch["kp_gripper"], cache.anchor).reshape(B, -1, 10)
    shift = net.arm_shift(cache, own.shape[1])
    torch.testing.assert_close(own[..., :3] + shift, shared[..., :3], atol=1e-6, rtol=0)
    torch.testing.assert_close(own[..., 3:], shared[..., 3:])
    # and decoding the per-arm tokens with the per-arm anchors gives the metric poses back
    pose, _ = decode_tokens(net, own, cache.arm_anchor)
    np.testing.assert_allclose(pose[..., :3].numpy(), batch["kp_tcp"][..., :3].numpy(), atol=1e-5)


def test_bad_arm_arguments_are_refused_before_anything_is_written(converted, tmp_path):
    raw = converted[0]
    dst = tmp_path / "x.hdf5"
    with pytest.raises(InvalidInput, match="needs --arm-objects"):
        convert_episode(raw, dst, arm_views=("first", "current"))
    with pytest.raises(InvalidInput, match="two of"):
        convert_episode(raw, dst, arm_objects=("item", "drawer"), arm_views=("first", "latest"))
    with pytest.raises(EpisodeFormatError):  # fails half-way (no such body): neither the copy nor a temporary stays
        convert_episode(raw, dst, arm_objects=("item", "cupboard"))
    assert list(tmp_path.iterdir()) == []
