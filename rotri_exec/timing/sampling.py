"""Sample the timed segments at the controller rate.

A trajectory is a sequence of pieces: motions (a segment path and its constant-
acceleration profile, as toppra's ``ParametrizeConstAccel`` evaluates it, here
vectorised) and rests (a gripper event's dwell). Samples are at ``k / rate_hz``; the last
one is at or after the end, at rest on the final waypoint. A gripper command takes effect
at the second sample of its rest, so that the samples on both sides of every gripper
change are at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotri_exec.timing.path import SegmentPath
from rotri_exec.timing.toppra_solve import Profile
from rotri_exec.types import NQ, TimedTrajectory


@dataclass(frozen=True)
class Piece:
    """A motion (``path`` and ``profile`` set) or a rest at ``q`` for ``duration``."""

    t0: float  # [s] start
    duration: float  # [s]
    gripper: np.ndarray  # [2] openness during the piece (a rest's value before its event)
    q: np.ndarray | None = None  # [12] rest position
    gripper_after: np.ndarray | None = None  # [2] a rest's commanded openness
    path: SegmentPath | None = None
    profile: Profile | None = None

    @property
    def moves(self) -> bool:
        return self.path is not None


def sample(pieces: list[Piece], rate_hz: float) -> TimedTrajectory:
    """TimedTrajectory at ``rate_hz`` through the pieces (which must be contiguous in time)."""
    dt = 1.0 / rate_hz
    end = pieces[-1].t0 + pieces[-1].duration
    n = int(np.ceil(end / dt - 1e-9)) + 1
    t = np.arange(n) * dt
    q = np.empty((n, NQ))
    qd = np.zeros((n, NQ))
    qdd = np.zeros((n, NQ))
    grip = np.empty((n, 2))
    starts = np.array([p.t0 for p in pieces])
    which = np.clip(np.searchsorted(starts, t + 1e-12, side="right") - 1, 0, len(pieces) - 1)
    for i, p in enumerate(pieces):
        idx = np.nonzero(which == i)[0]
        if len(idx) == 0:
            continue
        grip[idx] = p.gripper
        if p.moves:
            s, sd, u = p.profile.eval(t[idx] - p.t0)
            d1 = p.path.d1(s)
            q[idx] = p.path(s)
            qd[idx] = d1 * sd[:, None]
            qdd[idx] = d1 * u[:, None] + p.path.d2(s) * (sd * sd)[:, None]
        else:
            q[idx] = p.q
            if p.gripper_after is not None:
                grip[idx[1:]] = p.gripper_after
    # samples past the end belong to the last piece; a motion's clamp puts them at rest
    last = pieces[-1]
    if last.moves:
        over = t > end
        qd[over] = 0.0
        qdd[over] = 0.0
    return TimedTrajectory(t, q, qd, qdd, grip, float(rate_hz))
