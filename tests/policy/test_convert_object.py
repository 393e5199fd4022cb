"""``convert --object``: a demonstration converted for another of its recorded primary bodies,
and the closed loop observing the body a checkpoint was trained on."""

import json

import h5py
import numpy as np
import pytest

from policy.data import read_episode_arrays
from policy.evaluation.convert import convert_dir, convert_episode
from policy.evaluation.policies import trained_object
from rotri_exec.exceptions import EpisodeFormatError
from rotri_exec.rotri import rotri_vector


def test_convert_for_another_primary_body_carries_its_f0_and_rotri(drawer_demo, tmp_path):
    raw = next(drawer_demo.glob("*.hdf5"))
    own = convert_episode(raw, tmp_path / "own.hdf5")
    other = convert_episode(raw, tmp_path / "drawer.hdf5", "drawer")
    with h5py.File(raw, "r") as r, h5py.File(own, "r") as a, h5py.File(other, "r") as b:
        assert a.attrs["object"] == "item" and b.attrs["object"] == "drawer"
        np.testing.assert_array_equal(b["obs/f0"][()], r["obs/f0/drawer"][()])
        np.testing.assert_array_equal(a["obs/f0"][()], r["obs/f0/item"][()])
        np.testing.assert_array_equal(b["rotri"][()], r["gt/rotri/drawer"][()])
        np.testing.assert_array_equal(b["obs/points"][()], a["obs/points"][()])  # the same observations
        f0 = b["obs/f0"][()]
        drawer_pose = b["objects/drawer/pose"][()]
    # the F0 lies on the drawer (within its 18 x 18 x 10 cm box), not on the 4 cm item
    c = drawer_pose[0, :3]
    assert np.all(np.abs(f0[:, :2] - c[:2]) < 0.13) and np.ptp(f0[:, 1]) > 0.1
    ea = read_episode_arrays(other, 200)
    assert ea.object == "drawer"
    np.testing.assert_allclose(ea.obj_pose, drawer_pose)
    np.testing.assert_allclose(ea.rotri[0, :3], rotri_vector(ea.tcp[0, 0], ea.tcp[0, 1], drawer_pose[0])[:3], atol=1e-9)
    assert read_episode_arrays(own, 200).object == "item"
    with pytest.raises(EpisodeFormatError, match="recorded: \\['drawer', 'item'\\]"):
        convert_episode(raw, tmp_path / "bad.hdf5", "cabinet")


def test_convert_dir_records_the_object_in_the_card(drawer_demo, tmp_path):
    import shutil

    raw = shutil.copytree(drawer_demo, tmp_path / "raw")  # the shared folder stays as it was
    (raw / "dataset.json").write_text(json.dumps({"task": "put_item_in_drawer"}))
    out = convert_dir(raw, tmp_path / "conv", "drawer")
    assert len(out) == 1
    card = json.loads((tmp_path / "conv" / "dataset.json").read_text())
    assert card["converted_for_policy"]["object"] == "drawer"


def test_trained_object_comes_from_the_checkpoint_meta(tmp_path):
    assert trained_object(tmp_path) is None  # no meta.json
    (tmp_path / "meta.json").write_text(json.dumps({"step": 3}))
    assert trained_object(tmp_path) is None  # older checkpoints: the task's first primary body
    (tmp_path / "meta.json").write_text(json.dumps({"object": "drawer"}))
    assert trained_object(tmp_path) == "drawer"


def test_training_records_the_object_and_the_loop_policy_observes_it(drawer_demo, tmp_path, capsys):
    from policy.evaluation.policies import RoTriDiffLoopPolicy
    from rotri_exec.cli import main

    convert_dir(drawer_demo, tmp_path / "conv", "drawer")
    run = tmp_path / "run"
    assert main(["train", "--data", str(tmp_path / "conv"), "--config", "tiny", "--out", str(run), "--steps", "1",
                 "--batch-size", "2", "--val-every", "1", "--no-progress", "--threads", "1"]) == 0
    assert json.loads((run / "best" / "meta.json").read_text())["object"] == "drawer"
    assert RoTriDiffLoopPolicy.from_checkpoint(run / "best").body == "drawer"
    assert RoTriDiffLoopPolicy.from_checkpoint(run / "best", body="item").body == "item"  # an explicit body wins
