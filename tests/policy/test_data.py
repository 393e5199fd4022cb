"""The dataset over rotri-episode/1 files: targets, padding, pointflow, RoTri, normaliser."""

import numpy as np
import pytest
import torch

from policy.configs import get_config
from policy.data import (
    EpisodeDataset,
    continuous_quats,
    fit_arrays,
    read_episode_arrays,
    sample_primitive_surface,
    sample_steps,
    split_episodes,
)
from policy.normalizer import Normalizer
from rotri_exec.episodes import read_episode
from rotri_exec.exceptions import InvalidInput
from rotri_exec.rotri import rotri_vector
from rotri_exec.spatial import quat_to_matrix
from rotri_exec.types import Shape


def _sample(syn_dir, syn_episodes, t, cfg=None):
    cfg = cfg or get_config("tiny")
    ds = EpisodeDataset(syn_episodes[:1], cfg)
    ep = read_episode(min(syn_dir.glob("*.h5")))
    return ds[t], ep, cfg


def test_dense_and_keypose_targets_with_padding(syn_dir, syn_episodes):
    s, ep, _cfg = _sample(syn_dir, syn_episodes, 30)
    T = ep.T  # 60, keyposes [18, 45, 59]
    steps = np.minimum(np.arange(31, 81), T - 1)
    assert np.allclose(s["dense_tcp"], ep.tcp[steps], atol=1e-6)
    assert np.array_equal(s["dense_mask"], np.arange(31, 81) <= T - 1)
    assert s["kp_offset"].tolist() == [45 - 30, 59 - 30, 59 - 30, 59 - 30]  # padded with the last keypose
    assert np.allclose(s["kp_tcp"][0], ep.tcp[45], atol=1e-6)
    assert np.allclose(s["kp_gripper"][1], ep.gripper[59])


def test_pointflow_is_the_rigid_motion_of_f0(syn_dir, syn_episodes):
    s, ep, _ = _sample(syn_dir, syn_episodes, 10)
    box = ep.objects["box"].pose
    f0 = s["f0"].astype(float)
    for j, k in enumerate([18, 45, 59, 59]):
        R0, Rk = quat_to_matrix(box[0, 3:]), quat_to_matrix(box[k, 3:])
        expected = (f0 - box[0, :3]) @ R0 @ Rk.T + box[k, :3]
        assert np.allclose(s["pointflow"][j], expected, atol=1e-5)
    # and the box really moved between the keyposes (lifted 0.2 m)
    assert abs(s["pointflow"][1][:, 2].mean() - f0[:, 2].mean() - 0.2) < 1e-3


def test_rotri_targets_are_the_episode_rotri(syn_dir, syn_episodes):
    s, ep, _cfg = _sample(syn_dir, syn_episodes, 12)
    box = ep.objects["box"].pose

    def same(r, ref):  # equal up to the sign of each quaternion
        for k in range(3):
            a, b = r[7 * k:7 * k + 7], ref[7 * k:7 * k + 7]
            assert np.allclose(a[:3], b[:3], atol=1e-5)
            assert abs(abs(np.dot(a[3:], b[3:])) - 1) < 1e-5

    same(s["r_cur"], rotri_vector(ep.tcp[12, 0], ep.tcp[12, 1], box[12]))
    same(s["rotri"][9], rotri_vector(ep.tcp[22, 0], ep.tcp[22, 1], box[22]))
    same(s["r0"][0], rotri_vector(ep.tcp[0, 0], ep.tcp[0, 1], box[0]))
    assert s["r0_mask"].tolist() == [True, False, False, False]
    assert np.allclose(s["drotri"].sum(0), s["rotri"][-1] - s["r_cur"], atol=1e-5)


def test_sign_continuity_removes_quaternion_flips(rng):
    r = np.tile(np.array([0, 0, 0, 0, 0, 0, 1.0] * 3), (10, 1))
    ang = np.linspace(0, 1.5 * np.pi, 10)
    r[:, 3:7] = np.column_stack([np.zeros(10), np.zeros(10), np.sin(ang / 2), np.cos(ang / 2)])
    canon = r.copy()
    canon[:, 3:7] *= np.sign(canon[:, 6:7])  # canonicalised: flips where qw crosses 0
    cont = continuous_quats(canon)
    assert np.abs(np.diff(cont[:, 3:7], axis=0)).max() < 0.5 < np.abs(np.diff(canon[:, 3:7], axis=0)).max()


def test_normaliser_maps_workspace_to_unit_box(syn_episodes):
    cfg = get_config("tiny")
    n = Normalizer.fit(*fit_arrays(syn_episodes, cfg))
    n.check()
    tcp = torch.as_tensor(np.concatenate([e.tcp[:, :, :3].reshape(-1, 3) for e in syn_episodes]))
    x = n.pos(tcp.float())
    assert x.min() >= -1 and x.max() <= 1
    assert torch.allclose(n.unpos(x), tcp.float(), atol=1e-5)
    d = torch.randn(5, 21)
    assert torch.allclose(n.undrotri(n.drotri(d)), d, atol=1e-6)


def test_split_is_by_episode_and_deterministic(syn_dir):
    paths = sorted(syn_dir.glob("*.h5"))
    a = split_episodes(paths, 0.25, seed=3)
    assert a == split_episodes(paths, 0.25, seed=3)
    assert len(a[1]) == 2 and not set(a[0]) & set(a[1]) and len(a[0]) + len(a[1]) == 8


def test_f0_fallback_lies_on_the_primitive(rng):
    shape = Shape.from_dict({"type": "box", "size": [0.2, 0.1, 0.4]})
    pose = np.array([0.3, -0.1, 0.2, 0.0, 0.0, np.sin(0.3), np.cos(0.3)])
    p = sample_primitive_surface(shape, pose, 300, rng)
    local = (p - pose[:3]) @ quat_to_matrix(pose[3:])
    half = np.array([0.1, 0.05, 0.2])
    assert np.all(np.abs(local) <= half + 1e-9)
    assert np.all(np.min(np.abs(np.abs(local) - half), axis=1) < 1e-9)  # on a face


def test_reader_without_f0_samples_the_object(tmp_path):
    import h5py

    from policy.synthetic import write_synthetic

    (p,) = write_synthetic(tmp_path, n=1, T=20, n_points=128)
    with h5py.File(p, "a") as f:
        del f["obs/f0"]
    ep = read_episode_arrays(p, 50)
    assert ep.f0.shape == (50, 3)
    assert np.all(np.abs(ep.f0 - ep.obj_pose[0, :3]).max(0) < 0.2)


def test_uint8_colours_are_scaled_to_unit_range(tmp_path):
    import h5py

    from policy.synthetic import write_synthetic

    (p,) = write_synthetic(tmp_path, n=1, T=10, n_points=128)
    with h5py.File(p, "a") as f:
        c = f["obs/colors"][()]
        del f["obs/colors"]
        f.create_dataset("obs/colors", data=np.round(c * 255).astype(np.uint8))
    cfg = get_config("tiny", n_points=128, sa1_points=64, sa2_points=32)
    s = EpisodeDataset([read_episode_arrays(p, 200)], cfg)[0]
    assert s["colors"].max() <= 1.0 and abs(s["colors"].max() - 0.8) < 0.01


def test_decision_steps_are_step_zero_and_the_keyposes(syn_episodes):
    cfg = get_config("tiny")
    ep = syn_episodes[0]  # T 60, keyposes [18, 45, 59]
    assert sample_steps(ep, "all") == list(range(59))
    assert sample_steps(ep, "decisions") == [0, 18, 45]  # the last step has no future to predict
    assert sample_steps(ep, "decisions", window=2) == [0, 1, 2, 16, 17, 18, 19, 20, 43, 44, 45, 46, 47]
    ds = EpisodeDataset(syn_episodes[:2], cfg, steps="decisions")
    assert len(ds) == 6 and ds.index[3] == (1, 0)
    full = EpisodeDataset(syn_episodes[:2], cfg)
    np.testing.assert_array_equal(ds[1]["kp_tcp"], full[18]["kp_tcp"])  # the same sample as in 'all'
    with pytest.raises(InvalidInput, match="steps"):
        EpisodeDataset(syn_episodes, cfg, steps="keyframes")


def test_no_steps_before_imitate_from(tmp_path, syn_episodes):
    """A recovery demonstration's deliberate miss (``gt/imitate_from``) is never a training step;
    the first state after it is a decision step."""
    import dataclasses

    import h5py

    from policy.synthetic import write_synthetic
    from rotri_exec.exceptions import EpisodeFormatError

    ep = dataclasses.replace(syn_episodes[0], imitate_from=30)  # T 60, keyposes [18, 45, 59]
    assert sample_steps(ep, "all") == list(range(30, 59))
    assert sample_steps(ep, "decisions") == [30, 45]
    assert sample_steps(ep, "decisions", window=2) == [30, 31, 32, 43, 44, 45, 46, 47]
    (p,) = write_synthetic(tmp_path, n=1, T=10, n_points=128)
    assert read_episode_arrays(p, 200).imitate_from == 0  # absent: every step
    with h5py.File(p, "a") as f:
        f.create_dataset("gt/imitate_from", data=np.int64(4))
    assert read_episode_arrays(p, 200).imitate_from == 4
    with h5py.File(p, "a") as f:
        f["gt/imitate_from"][()] = 9  # T = 10: nothing left to train on
    with pytest.raises(EpisodeFormatError, match="imitate_from"):
        read_episode_arrays(p, 200)
