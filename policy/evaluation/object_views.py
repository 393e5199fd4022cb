"""An object's points as seen now: the F0 rule applied to a later rendered frame.

F0 (the paper's initial object points) is drawn once, from the first frame's mask. A policy
whose arm anchors on an object that another arm moves (the handover's item, carried to a
handover point drawn per episode) needs that object's place *now*: :func:`view_points` draws
``n`` world points from the object's mask in the fused full-resolution cloud of one frame --
the rule of :func:`rotri_exec.tasks.observations.initial_object_points`, the closed loop's observer
and the recorder use -- and :func:`recorded_views` does it for every rendered frame of a recorded
demonstration (from its stored camera images), holding the last view where the object is hidden.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from policy.configs import ARM_VIEWS
from rotri_exec.exceptions import EpisodeFormatError, InvalidInput
from rotri_exec.tasks.observations import initial_object_points
from rotri_exec.tasks.recording import RecordConfig
from rotri_exec.tasks.registry import get_task
from rotri_exec.tasks.render import Frame

VIEWS = ARM_VIEWS  # an arm's anchor: the first view (F0) or the view at each decision


def view_points(cameras, frames, seg_ids: list[int], n: int, rng, workspace, previous=None) -> np.ndarray:
    """[n, 3] points of the masks ``seg_ids`` in ``frames``; ``previous`` where none is visible."""
    try:
        return initial_object_points(cameras, frames, seg_ids, n, rng, workspace)[0]
    except InvalidInput:
        if previous is None:
            raise
        return previous


def recorded_views(f, body: str, record: RecordConfig | None = None) -> np.ndarray:
    """[F, n, 3] the body's points at every rendered frame of an open ``rotri-episode/1`` file
    ``f`` (h5py), frame 0 being its stored F0 (``obs/f0/<body>``, n points)."""
    cfg = record or RecordConfig()
    where = Path(f.filename).name
    for key in ("task", "seed"):
        if key not in f.attrs:
            raise EpisodeFormatError(f"{where}:/{key}", "needed to rebuild the scene's part names")
    for key in ("obs/segmentation_labels", f"obs/f0/{body}", "obs/frames"):
        if key not in f:
            raise EpisodeFormatError(f"{where}:{key}", "needed to see the object in later frames")
    task = f.attrs["task"]
    inst = get_task(task.decode() if isinstance(task, bytes) else str(task)).sample(int(f.attrs["seed"]))
    if body not in inst.bodies:
        raise InvalidInput("arm object", f"{body!r} is not a body of this task ({sorted(inst.bodies)})")
    labels = {v: int(k) for k, v in json.loads(f["obs/segmentation_labels"][()]).items()}
    missing = [p.name for p in inst.bodies[body].parts if p.name not in labels]
    if missing:
        raise EpisodeFormatError(f"{where}:obs/segmentation_labels", f"no segmentation id for {missing}")
    ids = [labels[p.name] for p in inst.bodies[body].parts]
    cams = tuple(c for c in cfg.cameras if f"obs/{c.name}/depth" in f)
    if not cams:
        raise EpisodeFormatError(f"{where}:obs/<camera>/depth", "no camera images recorded: cannot see the object "
                                 "in later frames")
    for c in cams:
        if not np.allclose(f[f"obs/{c.name}/intrinsics"][()], c.K):
            raise EpisodeFormatError(f"{where}:obs/{c.name}/intrinsics", "differs from the default rig's camera")
    f0 = f[f"obs/f0/{body}"][()]
    F, n = len(f["obs/frames"]), len(f0)
    out = np.empty((F, n, 3))
    out[0] = f0
    rng = np.random.default_rng([int(f.attrs["seed"]), 13])
    for i in range(1, F):
        frames = {c.name: Frame(f[f"obs/{c.name}/rgb"][i], f[f"obs/{c.name}/depth"][i],
                                f[f"obs/{c.name}/segmentation"][i], f[f"obs/{c.name}/cam_to_world"][i])
                  for c in cams}
        out[i] = view_points(cams, frames, ids, n, rng, cfg.workspace, previous=out[i - 1])
    return out
