"""Recorded episodes: the rotri-episode/1 layout, byte-identical for a seed, ground truth that
agrees with the object poses (1e-6), F0 on the object's surface, and the project's audit."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from rotri_exec import episodes
from rotri_exec.rotri import poses_from_rotri, rotri_vector
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.tasks.dataset import GenerateConfig, episode, generate

SMALL = GenerateConfig(image_size=48)


@pytest.fixture(scope="module")
def tray_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("tray")
    s = episode("lift_tray", 4, str(out), SMALL)
    assert s.success, s.reason
    return Path(s.path)


@pytest.fixture(scope="module")
def handover_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("handover")
    s = episode("handover_item", 2, str(out), SMALL)
    assert s.success, s.reason
    return Path(s.path)


def test_same_seed_gives_byte_identical_episodes(tmp_path, tray_file):
    s = episode("lift_tray", 4, str(tmp_path), SMALL)
    assert Path(s.path).read_bytes() == tray_file.read_bytes()
    s2 = episode("lift_tray", 5, str(tmp_path), SMALL)
    assert Path(s2.path).read_bytes() != tray_file.read_bytes()


def test_episode_layout_and_held_indices(tray_file):
    ep = episodes.read_episode(tray_file, obs=True)
    assert ep.task == "lift_tray" and ep.seed == 4 and ep.success and ep.rate_hz == 20.0
    assert ep.object == "tray" and ep.instruction
    names = ep.object_names
    assert names == ("item", "stand", "tray")
    # both grippers hold the tray at the end, nobody at the start
    assert ep.held[0].tolist() == [-1, -1] and ep.held[-1].tolist() == [names.index("tray")] * 2
    F = len(ep.obs["frames"])
    assert ep.obs["frames"][0] == 0 and set(ep.keyposes.tolist()) <= set(ep.obs["frames"].tolist())
    for cam in ("front", "wrist_left", "wrist_right"):
        o = ep.obs[cam]
        assert o["rgb"].shape == (F, 48, 48, 3) and o["rgb"].dtype == np.uint8
        assert o["depth"].shape == (F, 48, 48) and o["depth"].dtype == np.float32
        assert o["segmentation"].shape == (F, 48, 48) and o["cam_to_world"].shape == (F, 4, 4)
        assert o["intrinsics"].shape == (3, 3)
    assert ep.obs["pcd"]["xyz"].shape == (F, 4096, 3)
    labels = json.loads(ep.obs["segmentation_labels"])
    assert labels["1"] == "table" and set(names) <= set(labels.values())
    # the tray is visible in the front camera at the first frame
    tray_id = int(next(k for k, v in labels.items() if v == "tray"))
    assert (ep.obs["front"]["segmentation"][0] == tray_id).sum() > 20


def test_rotri_and_pointflow_ground_truth_agree_with_object_poses(tray_file):
    ep = episodes.read_episode(tray_file, obs=True)
    with h5py.File(tray_file) as f:
        gt_pf = f["gt/pointflow/tray"][()]
        gt_rotri_item = f["gt/rotri/item"][()]
        script = f["gt/script_keyposes"][()]
        qd = f["gt/qd"][()]
    tray = ep.objects["tray"].pose
    # RoTri: recover the right TCP and the tray from the left TCP and the stored vector
    right, obj = poses_from_rotri(ep.tcp[:, 0], ep.rotri)
    assert np.abs(right[:, :3] - ep.tcp[:, 1, :3]).max() < 1e-6
    assert np.abs(obj[:, :3] - tray[:, :3]).max() < 1e-6
    assert np.abs(np.abs(np.sum(obj[:, 3:] * tray[:, 3:], 1)) - 1).max() < 1e-6
    assert np.abs(gt_rotri_item - rotri_vector(ep.tcp[:, 0], ep.tcp[:, 1], ep.objects["item"].pose)).max() < 1e-6
    # pointflow: F0 moved by T_k T_0^-1 with 4x4 matrices (an independent computation)
    f0 = ep.obs["f0"]["tray"]
    assert f0.shape == (200, 3)
    M0inv = np.linalg.inv(pose_to_matrix(tray[0]))
    for k, t in enumerate(ep.keyposes):
        M = pose_to_matrix(tray[t]) @ M0inv
        assert np.abs(gt_pf[k] - (f0 @ M[:3, :3].T + M[:3, 3])).max() < 1e-6
    # the heuristic's keyposes are the script's own on this demo
    from rotri_exec.tasks.keyposes import discover_keyposes, match_keyposes

    assert np.array_equal(discover_keyposes(qd, ep.gripper), ep.keyposes)
    m = match_keyposes(ep.keyposes, script, tol=0)
    assert m.precision >= 0.9 and m.recall >= 0.9


def test_f0_points_lie_on_the_object_in_the_first_frame(tray_file):
    ep = episodes.read_episode(tray_file, obs=True)
    f0 = ep.obs["f0"]["tray"]
    sx, sy, sz = ep.objects["tray"].shape.size
    M = np.linalg.inv(pose_to_matrix(ep.objects["tray"].pose[0]))
    local = f0 @ M[:3, :3].T + M[:3, 3]
    q = np.abs(local) - 0.5 * np.array([sx, sy, sz])
    sdf = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0)
    assert np.abs(sdf).max() < 1e-4  # float32 depth
    assert len(np.unique(f0.round(6), axis=0)) >= 150  # sampled without replacement from a big mask


def _audit(path):
    pytest.importorskip("rotri_exec.checks")
    from rotri_exec.audit.episode import EpisodeAuditor

    ref = next(episodes.list_refs([path]))
    return EpisodeAuditor().audit(ref)


def test_recorded_handover_passes_the_audit_with_no_findings(handover_file):
    a = _audit(handover_file)
    bad = [f.message for f in a.findings if not f.passed]
    assert bad == [] and a.status.value == "passed"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["lift_ball", "lift_lid", "push_buttons", "put_item_in_drawer", "lift_tray"])
def test_recorded_episodes_pass_the_audit(name, tmp_path):
    for seed in (0, 1, 2):
        s = episode(name, seed, str(tmp_path), SMALL)
        assert s.success, s.reason
        a = _audit(Path(s.path))
        assert [f.message for f in a.findings if not f.passed] == []


def test_lift_tray_audit_passes_with_the_item_riding_on_the_tray(tray_file):
    """The item resting on the tray is carried by it in the checker: no tray/item collision, and
    the checker's item pose agrees with the recorded one (the world's rider) while lifted."""
    a = _audit(tray_file)
    assert [f.message for f in a.findings if not f.passed] == [] and a.status.value == "passed"
    from rotri_exec.checks import FeasibilityChecker
    from rotri_exec.model import DualArmModel
    from rotri_exec.types import JointTrajectory

    ep = episodes.read_episode(tray_file)
    sched = FeasibilityChecker(DualArmModel.load(), warmup=False).schedule(JointTrajectory(ep.q, ep.gripper, ep.dt),
                                                                          ep.scene_at(0))
    i_item, i_tray = sched.names.index("item"), sched.names.index("tray")
    ride = np.flatnonzero(sched.carrier[:, i_item] == i_tray)
    assert len(ride) and ride[-1] == len(ep.q) - 1  # from the grasp to the end
    rec = pose_to_matrix(ep.objects["item"].pose)
    assert np.abs(sched.object_poses[:, i_item] - rec).max() < 1e-6  # before, during and after the lift


def test_generate_writes_a_card_and_the_cli_runs(tmp_path):
    card = generate("lift_ball", 2, tmp_path / "balls", seed=10, cfg=SMALL)
    on_disk = json.loads((tmp_path / "balls" / "dataset.json").read_text())
    assert on_disk["task"] == "lift_ball" and on_disk["count"] == 2 and on_disk["seeds"] == [10, 11]
    assert on_disk["expert_success"]["rate"] == card["expert_success"]["rate"] == 1.0
    assert sorted(p.name for p in (tmp_path / "balls").glob("*.hdf5")) == ["episode_000010.hdf5", "episode_000011.hdf5"]
    assert on_disk["sizes"]["bytes_total"] == sum(p.stat().st_size for p in (tmp_path / "balls").glob("*.hdf5"))
    cli = [sys.executable, "-m", "rotri_exec.cli", "demos"]
    r = subprocess.run(cli + ["--task", "no_such_task", "--out", str(tmp_path / "x")], capture_output=True, text=True, check=False)
    assert r.returncode == 2 and "lift_tray" in r.stderr
    r = subprocess.run(cli + ["--task", "lift_ball", "--episodes", "1", "--seed", "10", "--image-size", "48",
                              "--no-progress", "--out", str(tmp_path / "cli")], capture_output=True, text=True,
                       check=False)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "cli" / "episode_000010.hdf5").read_bytes() == \
        (tmp_path / "balls" / "episode_000010.hdf5").read_bytes()


@pytest.mark.slow
def test_parallel_workers_write_the_same_bytes_as_one(tmp_path):
    generate("lift_tray", 3, tmp_path / "one", seed=20, cfg=SMALL)
    generate("lift_tray", 3, tmp_path / "two", seed=20, cfg=GenerateConfig(image_size=48, workers=2))
    for s in (20, 21, 22):
        name = f"episode_{s:06d}.hdf5"
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
