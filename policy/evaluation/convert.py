"""Demonstrations of ``rotri-exec demos`` -> the layout :mod:`policy.data` trains on.

The recorder (:mod:`rotri_exec.tasks.recording`) renders observations only at ``obs/frames``
(the first step and every keypose unless ``--obs-every``) and stores them as
``obs/pcd/xyz`` [F, N, 3] / ``obs/pcd/rgb`` [F, N, 3] uint8 and ``obs/f0/<body>`` [200, 3];
the policy's dataset reads ``obs/points`` [T, N, 3], ``obs/colors`` [T, N, 3] and
``obs/f0`` [n_q, 3]. :func:`convert_episode` copies the episode and adds those datasets:
step t gets the cloud of the latest rendered frame <= t (zero-order hold: between two
rendered frames the policy's input cloud is the last one it would have seen; at every
keypose, which is where the closed loop decides, it is exact). ``obs/f0`` is the F0 of the
episode's ``object`` attribute (the task's first primary body), or of ``object=`` (another
recorded primary body: the copy's ``object`` attribute and ``rotri`` then are that body's, so
the policy's anchor, pointflow and RoTri follow it). ``arm_objects=(LEFT, RIGHT)`` adds
``obs/arm_f0`` [2, 200, 3], the F0 of each arm's object (for ``arm_anchors``), and the attributes
``arm_objects`` / ``arm_views`` (JSON); an arm whose view is ``"current"`` anchors on its object as
seen at each rendered frame (``obs/arm_pts`` [F, 2, 200, 3], :mod:`.object_views`). The source file is not modified; the copy stays a valid
``rotri-episode/1`` file.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
from pathlib import Path

import h5py
import numpy as np

from policy.evaluation.object_views import VIEWS, recorded_views
from rotri_exec.exceptions import EpisodeFormatError, InvalidInput

log = logging.getLogger(__name__)


def hold_index(frames: np.ndarray, T: int) -> np.ndarray:
    """[T] index into ``frames`` of the latest frame <= t (frames sorted, frames[0] == 0)."""
    frames = np.asarray(frames, int)
    if len(frames) == 0 or frames[0] != 0 or np.any(np.diff(frames) <= 0):
        raise InvalidInput("obs/frames", f"must be increasing and start at 0. Got {frames.tolist()}")
    return np.searchsorted(frames, np.arange(T), side="right") - 1


def convert_episode(src: str | Path, dst: str | Path, object: str | None = None,
                    arm_objects: tuple[str, str] | None = None, arm_views: tuple[str, str] = ("first", "first")) -> Path:
    """Copy ``src`` to ``dst`` with ``obs/points``, ``obs/colors`` [T, N, 3] and ``obs/f0`` added
    (``object``: the body whose F0 / RoTri the copy carries; default the episode's own)."""
    src, dst = Path(src), Path(dst)
    check_arm_args(arm_objects, arm_views)
    tmp = dst.with_name(dst.name + ".tmp")  # a failed conversion leaves no half-written episode behind
    shutil.copyfile(src, tmp)
    try:
        _convert_in_place(tmp, src.name, object, arm_objects, arm_views)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(dst)
    return dst


def check_arm_args(arm_objects, arm_views) -> None:
    """Raise InvalidInput for arm objects / views that cannot be converted."""
    views = tuple(arm_views)
    if len(views) != 2 or any(v not in VIEWS for v in views):
        raise InvalidInput("arm_views", f"two of {VIEWS}, left first. Got {arm_views!r}")
    if arm_objects is None:
        if views != ("first", "first"):
            raise InvalidInput("arm_views", "needs --arm-objects LEFT RIGHT (the bodies whose views they are)")
    elif len(arm_objects) != 2:
        raise InvalidInput("arm_objects", f"two bodies, left first. Got {arm_objects!r}")


def _convert_in_place(dst: Path, name: str, object, arm_objects, arm_views) -> None:
    """Add the policy's datasets to ``dst`` (a copy of episode ``name``, which the errors name)."""
    with h5py.File(dst, "a") as f:
        for key in ("obs/frames", "obs/pcd/xyz", "obs/pcd/rgb", "q"):
            if key not in f:
                raise EpisodeFormatError(f"{name}:{key}", "needed to convert a demonstration")
        T = len(f["q"])
        idx = hold_index(f["obs/frames"][()], T)
        xyz = f["obs/pcd/xyz"][()]
        rgb = f["obs/pcd/rgb"][()]
        own = f.attrs.get("object")
        own = own.decode() if isinstance(own, bytes) else own
        obj = object or own
        f0 = f.get(f"obs/f0/{obj}") if obj else None
        if f0 is None:
            have = sorted(f["obs/f0"].keys()) if "obs/f0" in f else []
            raise EpisodeFormatError(f"{name}:obs/f0/{obj}", f"no F0 of that object (recorded: {have})")
        f0 = f0[()]
        if obj != own:
            if f"gt/rotri/{obj}" not in f:
                raise EpisodeFormatError(f"{name}:gt/rotri/{obj}", "no RoTri ground truth of that object")
            f["rotri"][...] = f[f"gt/rotri/{obj}"][()]
            f.attrs["object"] = obj
        arm_f0 = None
        if arm_objects is not None:
            missing = [b for b in arm_objects if f"obs/f0/{b}" not in f]
            if missing:
                raise EpisodeFormatError(f"{name}:obs/f0/{missing[0]}",
                                         f"no F0 of that object (recorded: {sorted(f['obs/f0'].keys())})")
            arm_f0 = np.stack([f[f"obs/f0/{b}"][()] for b in arm_objects])
            arm_pts = None
            if "current" in arm_views:  # each rendered frame's view of the arm's object
                arm_pts = np.stack([recorded_views(f, b) if v == "current" else
                                    np.repeat(arm_f0[a][None], len(f["obs/frames"]), 0)
                                    for a, (b, v) in enumerate(zip(arm_objects, arm_views))], 1)
        del f["obs/f0"]
        f.create_dataset("obs/f0", data=f0)
        if arm_f0 is not None:
            f.create_dataset("obs/arm_f0", data=arm_f0)
            f.attrs["arm_objects"] = json.dumps(list(arm_objects))
            f.attrs["arm_views"] = json.dumps(list(arm_views))
            if arm_pts is not None:
                f.create_dataset("obs/arm_pts", data=arm_pts.astype(np.float32))
        f.create_dataset("obs/points", data=xyz[idx], compression="gzip", chunks=(1, *xyz.shape[1:]))
        f.create_dataset("obs/colors", data=rgb[idx], compression="gzip", chunks=(1, *rgb.shape[1:]))


def convert_dir(src: str | Path, dst: str | Path, object: str | None = None,
                arm_objects: tuple[str, str] | None = None, arm_views: tuple[str, str] = ("first", "first")
                ) -> list[Path]:
    """Convert every ``*.hdf5`` / ``*.h5`` of a ``rotri-exec demos`` folder (and copy its card)."""
    src, dst = Path(src), Path(dst)
    paths = sorted(p for p in src.glob("*") if p.suffix in (".h5", ".hdf5"))
    if not paths:
        raise InvalidInput("data", f"no *.h5 / *.hdf5 episodes in {src}")
    check_arm_args(arm_objects, arm_views)
    dst.mkdir(parents=True, exist_ok=True)
    out = [convert_episode(p, dst / p.name, object, arm_objects, arm_views) for p in paths]
    card = src / "dataset.json"
    if card.exists():
        d = json.loads(card.read_text())
        d["converted_for_policy"] = {"from": str(src), "rule": "obs/points[t] = obs/pcd/xyz[latest frame <= t]",
                                     "object": object or "the episode's",
                                     "arm_objects": list(arm_objects) if arm_objects else None,
                                     "arm_views": list(arm_views) if arm_objects else None}
        (dst / "dataset.json").write_text(json.dumps(d, indent=2))
    log.info("converted %d episodes %s -> %s", len(out), src, dst)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="convert rotri-exec demos output for rotri-exec train")
    p.add_argument("src")
    p.add_argument("dst")
    p.add_argument("--object", default=None,
                   help="the recorded primary body whose F0 and RoTri the policy gets (default: the episode's)")
    p.add_argument("--arm-objects", nargs=2, default=None, metavar=("LEFT", "RIGHT"),
                   help="each arm's recorded primary body: adds obs/arm_f0 for a policy with arm_anchors")
    p.add_argument("--arm-views", nargs=2, default=("first", "first"), choices=VIEWS, metavar=("LEFT", "RIGHT"),
                   help="each arm's anchor: its object's first view (F0, default) or its view at every rendered "
                        "frame (obs/arm_pts; for an object another arm moves, e.g. a handover)")
    a = p.parse_args(argv)
    arms = tuple(a.arm_objects) if a.arm_objects else None
    print(f"{len(convert_dir(a.src, a.dst, a.object, arms, tuple(a.arm_views)))} episodes -> {a.dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
