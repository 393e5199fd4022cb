"""The rotri-episode/1 HDF5 format and its readers: round trips and every failure mode."""

import json

import h5py
import numpy as np
import pytest

from rotri_exec import episodes as E
from rotri_exec.exceptions import (
    EpisodeFormatError,
    FormatVersionError,
    InvalidInput,
    NonFiniteError,
    ShapeError,
)
from rotri_exec.spatial import normalize_quat


def _poses(rng, T):
    p = np.concatenate([rng.uniform(-0.5, 0.5, (T, 3)), normalize_quat(rng.normal(size=(T, 4)))], 1)
    return p


def make_episode(rng, T=12, tcp=True, obs=False):
    objects = {"tray": ({"type": "box", "size": [0.3, 0.2, 0.03]}, _poses(rng, T)),
               "ball": ({"type": "sphere", "radius": 0.04}, _poses(rng, T))}
    held = np.full((T, 2), -1)
    held[4:8] = [1, 1]  # sorted names: ball=0, tray=1
    return E.Episode.create(
        q=rng.uniform(-1, 1, (T, 12)), tcp=np.stack([_poses(rng, T), _poses(rng, T)], 1) if tcp else None,
        gripper=rng.uniform(0, 1, (T, 2)), rate_hz=20.0, objects=objects, held=held, keyposes=[3, 7, T - 1],
        rotri=rng.normal(size=(T, 21)), task="lift_tray", instruction="lift the tray", seed=7, success=True,
        object="tray", scene={"format": "rotri-scene/1", "note": "x"},
        obs={"front": {"rgb": rng.integers(0, 255, (T, 4, 4, 3), dtype=np.uint8),
                       "intrinsics": np.eye(3)}} if obs else None, name="ep")


def test_round_trip_every_field(tmp_path, rng):
    ep = make_episode(rng, obs=True)
    path = E.write_episode(tmp_path / "ep.h5", ep)
    got = E.read_episode(path, obs=True)
    for key in ("q", "tcp", "gripper", "held", "keyposes", "rotri"):
        np.testing.assert_array_equal(getattr(got, key), getattr(ep, key), err_msg=key)
    assert got.object_names == ("ball", "tray")
    for n in ep.objects:
        np.testing.assert_array_equal(got.objects[n].pose, ep.objects[n].pose)
        assert got.objects[n].shape == ep.objects[n].shape
    assert (got.rate_hz, got.task, got.instruction, got.seed, got.success, got.object) == \
        (20.0, "lift_tray", "lift the tray", 7, True, "tray")
    assert got.scene == ep.scene
    np.testing.assert_array_equal(got.obs["front"]["rgb"], ep.obs["front"]["rgb"])
    assert E.read_episode(path).obs is None  # observations only on request
    # the held indices map to sorted names, and scene_at gives the poses of that step
    assert got.held_names(5) == {"left": "tray", "right": "tray"}
    assert got.held_names(0) == {"left": None, "right": None}
    np.testing.assert_array_equal(got.scene_at(5).object("ball").pose, ep.objects["ball"].pose[5])
    assert got.dt == pytest.approx(0.05)


def test_layout_matches_design(tmp_path, rng):
    """The file uses the documented names and shapes (what other tools read directly)."""
    path = E.write_episode(tmp_path / "ep.h5", make_episode(rng, T=9))
    with h5py.File(path) as f:
        assert f.attrs["format"] == "rotri-episode/1"
        assert f["q"].shape == (9, 12) and f["gripper"].shape == (9, 2) and f["tcp"].shape == (9, 2, 7)
        assert f["objects/tray/pose"].shape == (9, 7) and f["held"].shape == (9, 2)
        assert json.loads(f["objects/tray"].attrs["shape"]) == {"type": "box", "size": [0.3, 0.2, 0.03]}
        assert f["held"].dtype.kind == "i" and f["keyposes"][()].tolist() == [3, 7, 8]


def test_tcp_only_episode(tmp_path, rng):
    ep = E.Episode.create(tcp=np.stack([_poses(rng, 5), _poses(rng, 5)], 1), gripper=np.ones((5, 2)),
                          rate_hz=10, q_start=np.zeros(12))
    got = E.read_episode(E.write_episode(tmp_path / "t.h5", ep))
    assert got.q is None and got.tcp.shape == (5, 2, 7)
    np.testing.assert_array_equal(got.q_start, np.zeros(12))


def test_truncated_and_garbage_files(tmp_path, rng):
    path = E.write_episode(tmp_path / "ep.h5", make_episode(rng), compression=None)
    data = path.read_bytes()
    (tmp_path / "cut.h5").write_bytes(data[: len(data) // 3])
    (tmp_path / "junk.h5").write_bytes(b"not an hdf5 file at all")
    for name in ("cut.h5", "junk.h5"):
        with pytest.raises(EpisodeFormatError):
            E.read_episode(tmp_path / name)


def _rewrite(path, fn):
    with h5py.File(path, "a") as f:
        fn(f)


def test_missing_fields_and_wrong_format(tmp_path, rng):
    path = E.write_episode(tmp_path / "ep.h5", make_episode(rng))
    _rewrite(path, lambda f: f.__delitem__("gripper"))
    with pytest.raises(EpisodeFormatError, match="gripper"):
        E.read_episode(path)
    path = E.write_episode(tmp_path / "ep2.h5", make_episode(rng))
    _rewrite(path, lambda f: (f.__delitem__("q"), f.__delitem__("tcp")))
    with pytest.raises(EpisodeFormatError, match="`q` or TCP poses"):
        E.read_episode(path)
    path = E.write_episode(tmp_path / "ep3.h5", make_episode(rng))
    _rewrite(path, lambda f: f.attrs.__setitem__("format", "rotri-episode/9"))
    with pytest.raises(FormatVersionError):
        E.read_episode(path)
    path = E.write_episode(tmp_path / "ep4.h5", make_episode(rng))
    _rewrite(path, lambda f: f.attrs.__delitem__("rate_hz"))
    with pytest.raises(EpisodeFormatError, match="rate_hz"):
        E.read_episode(path)


def test_nan_reported_with_its_step(tmp_path, rng):
    ep = make_episode(rng)
    path = E.write_episode(tmp_path / "ep.h5", ep)

    def poke(f):
        q = f["q"][()]
        q[6, 3] = np.nan
        f["q"][...] = q
    _rewrite(path, poke)
    with pytest.raises(NonFiniteError) as exc:
        E.read_episode(path)
    assert exc.value.field == "q" and exc.value.index == (6, 3)


def test_validation_of_inconsistent_fields(rng):
    base = dict(q=np.zeros((4, 12)), gripper=np.ones((4, 2)), rate_hz=20)
    with pytest.raises(ShapeError):
        E.Episode.create(**{**base, "gripper": np.ones((5, 2))})
    with pytest.raises(InvalidInput, match=r"held\[2, 1\]"):
        E.Episode.create(**base, held=[[-1, -1], [-1, -1], [-1, 3], [-1, -1]])
    with pytest.raises(InvalidInput, match="rate_hz"):
        E.Episode.create(**{**base, "rate_hz": -1})
    with pytest.raises(InvalidInput, match="keyposes"):
        E.Episode.create(**base, keyposes=[0, 4])
    with pytest.raises(InvalidInput, match=r"gripper"):
        E.Episode.create(**{**base, "gripper": np.full((4, 2), 1.5)})


def test_directory_reader_lists_sorted_and_loads_lazily(tmp_path, rng):
    d = tmp_path / "data"
    (d / "sub").mkdir(parents=True)
    for name in ("b.h5", "a.hdf5", "sub/c.h5"):
        E.write_episode(d / name, make_episode(rng, T=5 + len(name)))
    (d / "notes.txt").write_text("ignored")
    refs = list(E.list_refs([d]))
    assert [r.id for r in refs] == ["data/a.hdf5", "data/b.h5", "data/sub/c.h5"]
    assert [E.load(r).T for r in refs] == [11, 9, 13]
    assert E.load(refs[0]).name == "data/a.hdf5"
    with pytest.raises(InvalidInput, match="does not exist"):
        list(E.list_refs([tmp_path / "nope"]))
    other = tmp_path / "elsewhere" / "data"
    other.mkdir(parents=True)
    with pytest.raises(InvalidInput, match="same name"):
        list(E.list_refs([d, other]))


def _proposal_dict(T=6, dt=0.1, scene=True):
    from rotri_exec.model import DualArmModel  # noqa: F401  (formats needs only types)
    pose = [[0.4, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0]] * T
    d = {"format": "rotri-proposal/1", "state": {"q": [0.1] * 12},
         "dense": {"left": {"pose": pose, "gripper": [1.0] * T}, "right": {"pose": pose, "gripper": [0.0] * T}},
         "dt": dt}
    if scene:
        d["scene"] = {"objects": [{"name": "box", "shape": {"type": "box", "size": [0.1, 0.1, 0.1]},
                                   "pose": [0.5, 0, 0.05, 0, 0, 0, 1]}], "held": {"left": None, "right": "box"}}
    return d


def test_proposal_lines_reader(tmp_path):
    pytest.importorskip("rotri_exec.formats")
    path = tmp_path / "p.jsonl"
    lines = [json.dumps(_proposal_dict(T=6)), "", json.dumps(_proposal_dict(T=4, scene=False)), "{broken"]
    path.write_text("\n".join(lines) + "\n")
    refs = list(E.list_refs([path]))
    assert [(r.id, r.line) for r in refs] == [("p.jsonl:1", 1), ("p.jsonl:3", 3), ("p.jsonl:4", 4)]
    ep = E.load(refs[0])
    assert ep.T == 6 and ep.rate_hz == pytest.approx(10.0) and ep.q is None
    assert ep.recorded_objects is False  # a proposal's scene is not a measurement
    np.testing.assert_allclose(ep.q_start, 0.1)
    assert ep.held_names(3) == {"left": None, "right": "box"}
    np.testing.assert_allclose(ep.objects["box"].pose[5], [0.5, 0, 0.05, 0, 0, 0, 1])
    np.testing.assert_allclose(ep.gripper[:, 1], 0.0)
    ep2 = E.load(refs[1])  # no scene: the robot's default scene objects
    assert ep2.T == 4 and "tray" in ep2.objects and ep2.held_names(0) == {"left": None, "right": None}
    with pytest.raises(InvalidInput, match="malformed JSON"):
        E.load(refs[2])
